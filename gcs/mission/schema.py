"""Schema of a mission file (YAML), as pydantic v2 models.

Every model forbids unknown keys, so a typo is an error instead of a silently ignored field.
Checks that need several sections at once (vehicle ids used in formations, event names, spacing)
live in `cross_field_problems`, which works on plain data so the loader can run it even when
other fields are broken and still report every problem, each with its own field path.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

import numpy as np
from pydantic import (
    Field,
    StringConstraints,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from gcs.mission.failsafe import Failsafe, failsafe_problems
from gcs.mission.fields import (
    MAX_ITEMS,
    NORTH_EAST,
    VEHICLE_ID_PATTERN,
    Altitude_m,
    Angle_rad,
    Distance_m,
    Duration_s,
    Height_m,
    Loc,
    NonNegDistance_m,
    NonNegSpeed_mps,
    Rate_hz,
    Rate_radps,
    SignedRate_radps,
    Speed_mps,
    Time_s,
    Vec3,
    VehicleId,
    VelocityNed,
    fixed_length,
)
from gcs.mission.fields import Strict as _Strict
from gcs.mission.fields import as_map as _map
from gcs.mission.fields import num as _num
from gcs.mission.fields import seq as _seq
from gcs.mission.fields import unknown_vehicle as _unknown
from gcs.mission.trajectories import Trajectory
from gcs.obstacles import Cylinder, Prism, convex_polygon
from gcs.planners import PLANNERS, planner_config, planner_configs
from gcs.planners.base import PlannerConfig
from vehicles.control.registry import CONTROLLERS
from vehicles.frames import GeoPoint
from vehicles.quad_airframes import AirframeError, available_quad_airframes, load_quad_airframe

AVAILABLE_CONTROLLERS = tuple(CONTROLLERS)
MAX_VEHICLES = 250  # sysids 1..250; 255 is the GCS
MIN_SPACING_M = 1.0  # closer spawns/slots are certainly a typo (and a collision)
CROSS_FIELD_ERROR = "mission_cross_field"
MAX_OBSTACLE_CHECKS = 200_000  # target-in-obstacle checks (a few s); the shipped missions need < 1k
# plane_start: airborne: the mission clock starts this long (simulated) after the planes boot in
# flight, in the batch simulator and over MAVLink alike (the GCS needs ~6 s to connect, get every
# home, set the streams and switch to OFFBOARD: the GPS's first fix alone takes 3 s).
AIRBORNE_START_S = 10.0


_fixed_length = fixed_length
# Names appear in dotted field paths, so no dots or spaces.
FormationName = Annotated[str, StringConstraints(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]


class Origin(_Strict):
    """Geodetic origin of the shared NED frame."""

    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: Altitude_m = Field(description="above mean sea level, m (within 10 km)")

    def geo_point(self) -> GeoPoint:
        return GeoPoint(self.lat_deg, self.lon_deg, self.alt_m)


class VehicleLimits(_Strict):
    """Per-vehicle dynamic limits; None means the vehicle model's default."""

    max_speed_mps: Speed_mps | None = None
    max_tilt_rad: float | None = Field(None, gt=0, le=1.2)
    max_tilt_rate_radps: Rate_radps | None = None
    max_yaw_rate_radps: Rate_radps | None = None


class Vehicle(_Strict):
    id: VehicleId
    type: Literal["quad", "plane"]
    dialect: Literal["px4", "ardupilot"] = "px4"
    controller: str = Field(
        "pid",
        json_schema_extra={"enum": list(AVAILABLE_CONTROLLERS)},
        description="onboard multicopter controller: "
        + "; ".join(f"{name}: {desc}" for name, (_, _, desc) in CONTROLLERS.items()),
    )
    airframe: str = Field(
        "hummingbird",
        description="multicopter airframe: "
        + ", ".join(available_quad_airframes())
        + " (vehicles/airframes/), or the path of your own airframe YAML (relative to the mission file)",
    )
    plane_model: Literal["low_order", "6dof"] | None = Field(
        None,
        description="a plane's model (type: plane only; omitted: low_order): low_order, Zhao 2012 ch. 3's "
        "speed/heading point mass (a 2 kg trainer, 10/15/20 m/s); 6dof, the rigid-body Aerosonde "
        "flown by NDI (Zhu 2017; 22/39/47 m/s)",
    )
    spawn_ned_m: Vec3 = Field(description="home position in the shared NED frame (d = 0: on the ground)")
    spawn_yaw_rad: Angle_rad = Field(
        0.0, description="heading at the start (a plane's course when it starts airborne)"
    )
    limits: VehicleLimits = VehicleLimits()

    @property
    def plane_model_name(self) -> str:
        """The plane model this vehicle flies (low_order unless it says 6dof); quads: ""."""
        return (self.plane_model or "low_order") if self.type == "plane" else ""

    @field_validator("airframe")
    @classmethod
    def _known_airframe(cls, value: str, info: ValidationInfo) -> str:
        if value.endswith((".yaml", ".yml")):
            base = (info.context or {}).get("base_dir")
            path = Path(value)
            if not path.is_absolute() and base is not None:
                path = Path(base) / path
            value = str(path.resolve())
        try:
            load_quad_airframe(value)
        except AirframeError as err:
            raise PydanticCustomError("airframe", "{problem}", {"problem": str(err)}) from None
        return value

    @field_validator("controller")
    @classmethod
    def _known_controller(cls, value: str) -> str:
        if value not in AVAILABLE_CONTROLLERS:
            raise PydanticCustomError(
                "not_implemented",
                "unknown onboard controller {name}; available: {available}",
                {"name": value, "available": ", ".join(AVAILABLE_CONTROLLERS)},
            )
        return value


class Formation(_Strict):
    slots_m: dict[str, Vec3] = Field(
        max_length=MAX_ITEMS,
        description="vehicle id -> slot [x_forward, y_right, z_down] in the formation frame",
    )


class Waypoint(_Strict):
    t_s: Time_s
    ned_m: Vec3


class YawSegment(_Strict):
    t_s: Time_s
    yaw_rad: Angle_rad
    rate_radps: SignedRate_radps = 0.0


class VirtualLeader(_Strict):
    """Virtual leader: waypoints (held, or flown through at constant speed per leg), piecewise-linear
    yaw (Liao 2014, Table II; Zhao 2012 ch. 5's hand-held wand)."""

    type: Literal["virtual"]
    slot_of: str | None = Field(
        None,
        description="vehicle whose slot is the leader's slot p_fv (Liao: p_fv = p_fr2); omitted: the "
        "leader itself is the formation origin, slots are offsets from it (Zhao 2012 ch. 5: L)",
    )
    motion: Literal["steps", "linear"] = Field(
        "steps",
        description="steps: each waypoint is held from its time on (Liao's Table II); linear: the leader "
        "moves in a straight line at constant speed from each waypoint to the next (a wand moved by hand)",
    )
    waypoints: list[Waypoint] = Field(
        default_factory=list, max_length=MAX_ITEMS, description="its path (or a trajectory)"
    )
    trajectory: Trajectory | None = Field(
        None, description="its path as a function of time instead of waypoints (gcs/mission/trajectories.py)"
    )
    yaw: list[YawSegment] = Field(
        default_factory=lambda: [YawSegment(t_s=0.0, yaw_rad=0.0)], min_length=1, max_length=MAX_ITEMS
    )

    @model_validator(mode="after")
    def _one_path(self) -> VirtualLeader:
        if bool(self.waypoints) == (self.trajectory is not None):
            raise PydanticCustomError(
                "leader_path", "the virtual leader needs its waypoints or a trajectory (exactly one of them)"
            )
        return self


class HeadingCommand(_Strict):
    t_s: Time_s
    yaw_rad: Angle_rad


class VehicleLeader(_Strict):
    """A real vehicle leads, commanded by the ground station (Zhao 2012: only the leader knows the
    manoeuvre): `waypoints` are its targets y_f (mmpc, central_mpc), `heading` and `speed_mps` its
    speed/heading commands (pair_mpc)."""

    type: Literal["vehicle"]
    vehicle: str = Field(description="id of the leading vehicle")
    waypoints: list[Waypoint] = Field(
        default_factory=list, max_length=MAX_ITEMS, description="targets, each from its time on"
    )
    trajectory: Trajectory | None = Field(
        None,
        description="the reference path it tracks, as a function of time (gcs/mission/trajectories.py); "
        "instead of waypoints",
    )
    heading: list[HeadingCommand] = Field(
        default_factory=list, max_length=MAX_ITEMS, description="heading commands, each from its time on"
    )
    speed_mps: Speed_mps | None = Field(None, description="commanded speed of the leader (pair_mpc)")
    formation_frame: Literal["heading", "course"] = Field(
        "heading",
        description="what the formation frame turns with: heading, the leader's heading commands; "
        "course, the leading vehicle's own course over the ground (a formation following a path, "
        "Zhu 2017: the report measures the slots in it; before a flight, the trajectory's course)",
    )

    @model_validator(mode="after")
    def _one_path(self) -> VehicleLeader:
        if self.waypoints and self.trajectory is not None:
            raise PydanticCustomError(
                "leader_path", "the leader follows its waypoints or a trajectory, not both"
            )
        return self


Leader = Annotated[VirtualLeader | VehicleLeader, Field(discriminator="type")]


# The planners declare their own sections (gcs/planners/<name>/config.py); the registry lists them.
if TYPE_CHECKING:
    Planner = PlannerConfig
else:
    Planner = Annotated[Union[planner_configs()], Field(discriminator="type")]  # noqa: UP007 (built at run time)


# ---------------------------------------------------------------------------------------------
# Obstacles

AltRange = Annotated[
    tuple[Altitude_m, Altitude_m],
    _fixed_length(2, "a list of 2 numbers [alt_min, alt_max]"),
]
Vec2 = Annotated[
    tuple[NORTH_EAST, NORTH_EAST],
    _fixed_length(2, "a list of 2 numbers [north, east]"),
]


class _Obstacle(_Strict):
    id: FormationName
    alt_range_m: AltRange = Field(description="[bottom, top] altitude above the mission origin, m")
    appears_s: Time_s = Field(0.0, description="pop-up time on the mission clock (0: there from the start)")
    sensed: bool = Field(
        False, description="a small/pop-up obstacle the vehicles only see within the planner's sensor range"
    )
    margin_m: NonNegDistance_m = Field(
        0.3, description="planners inflate it by this (vehicle radius + safety)"
    )

    @field_validator("alt_range_m")
    @classmethod
    def _ordered(cls, value: tuple[float, float]) -> tuple[float, float]:
        if value[1] <= value[0]:
            raise PydanticCustomError("alt_range", "the top ({top}) must be above the bottom ({bottom})",
                                      {"top": value[1], "bottom": value[0]})  # fmt: skip
        return value

    def shape(self):
        raise NotImplementedError


class PrismObstacle(_Obstacle):
    """A convex polygon (north, east vertices, either winding) extruded over alt_range_m."""

    type: Literal["prism"]
    vertices_ne_m: list[Vec2] = Field(min_length=3, max_length=MAX_ITEMS)

    @field_validator("vertices_ne_m")
    @classmethod
    def _convex(cls, value: list[tuple[float, float]]) -> list[tuple[float, float]]:
        try:
            convex_polygon(value)
        except ValueError as err:
            raise PydanticCustomError("polygon", "{problem}", {"problem": str(err)}) from None
        return value

    def shape(self) -> Prism:
        return Prism(np.array(self.vertices_ne_m), *self.alt_range_m)


class CylinderObstacle(_Obstacle):
    type: Literal["cylinder"]
    center_ne_m: Vec2
    radius_m: Distance_m

    def shape(self) -> Cylinder:
        return Cylinder(np.array(self.center_ne_m), self.radius_m, *self.alt_range_m)


Obstacle = Annotated[PrismObstacle | CylinderObstacle, Field(discriminator="type")]


class FormationEvent(_Strict):
    type: Literal["formation"]
    t_s: Time_s
    formation: str


class SplitGroup(_Strict):
    leader: str = Field(description="the group's leader (the mission leader, or a new sub-leader)")
    target_ned_m: Vec3 = Field(description="where the group leader goes")
    slots_m: dict[str, Vec3] = Field(
        min_length=1, max_length=MAX_ITEMS, description="members -> slot, relative within the group"
    )


class SplitEvent(_Strict):
    """The fleet splits into groups with their own leaders and targets (Zhao 2012 §4.6 case 2)."""

    type: Literal["split"]
    t_s: Time_s
    groups: list[SplitGroup] = Field(min_length=2, max_length=MAX_ITEMS)


class RejoinEvent(_Strict):
    """The groups merge again into one formation behind the mission leader."""

    type: Literal["rejoin"]
    t_s: Time_s
    formation: str


Event = Annotated[FormationEvent | SplitEvent | RejoinEvent, Field(discriminator="type")]


class GpsNoise(_Strict):
    horizontal_sigma_m: NonNegDistance_m
    vertical_sigma_m: NonNegDistance_m
    velocity_sigma_mps: NonNegSpeed_mps = 0.1
    rate_hz: Rate_hz = 5.0


class Gust(_Strict):
    """A 1-cosine gust (MIL-F-8785C): rises from 0 to `peak_ned_mps` and back over `duration_s`."""

    start_s: Time_s = Field(
        description="start on the vehicles' clock (simulated s since they boot; the formation phase "
        "begins after takeoff, some 20-40 s later): use period_s for gusts all through a mission"
    )
    duration_s: Duration_s
    peak_ned_mps: VelocityNed
    period_s: Duration_s | None = Field(None, description="repeat every period_s (>= duration_s)")

    @model_validator(mode="after")
    def _period_fits(self) -> Gust:
        if self.period_s is not None and self.period_s < self.duration_s:
            raise PydanticCustomError(
                "gust_period", "period_s ({p}) must be at least duration_s ({d})",
                {"p": self.period_s, "d": self.duration_s},
            )  # fmt: skip
        return self


class SensorNoise(_Strict):
    """IMU, barometer and attitude-estimate noise (vehicles/sensors.py). `typical`: an
    ICM-20602-class IMU, barometer 0.2 m noise / 1 m drift, 0.4 deg tilt AHRS error."""

    preset: Literal["none", "typical"] = "typical"
    baro_sigma_m: NonNegDistance_m | None = Field(None, description="override the barometer's white noise")
    baro_drift_sigma_m: NonNegDistance_m | None = Field(None, description="override the barometer's drift")


class Environment(_Strict):
    wind_ned_mps: VelocityNed = (0.0, 0.0, 0.0)
    turbulence: NonNegSpeed_mps | Literal["light", "moderate", "severe"] | None = Field(
        None,
        description="Dryden turbulence: the wind speed at 20 ft in m/s, or light/moderate/severe",
    )
    gusts: list[Gust] = Field([], max_length=MAX_ITEMS)
    gps_noise: GpsNoise | None = None
    sensor_noise: SensorNoise | None = None


class Criteria(_Strict):
    """Success criteria; a criterion left out is not checked."""

    min_separation_m: Distance_m | None = None
    steady_state_settle_s: Duration_s = 20.0
    steady_distance_error_max_m: Distance_m | None = None
    steady_horizontal_distance_error_max_m: Distance_m | None = None
    steady_vertical_distance_error_max_m: Distance_m | None = None
    leader_path_error_max_m: Distance_m | None = None
    waypoint_tolerance_m: Distance_m = Field(
        1.0,
        description="every waypoint (or group target) held for at least steady_state_settle_s must be "
        "reached this close by the vehicle that should reach it (on the leader's slot, or the leader)",
    )
    shape_reached_rms_m: Distance_m = Field(
        1.0, description="a formation counts as reached when its steady-state RMS shape error is below this"
    )
    slot_error_rms_max_m: Distance_m | None = Field(
        None,
        description="RMS distance of the followers from their slots (relative to their group leader) "
        "after steady_state_settle_s",
    )
    slot_error_max_m: Distance_m | None = Field(None, description="the same, largest")
    planner_fallbacks_max: int | None = Field(
        None, ge=0, le=10**9, description="at most this many planner fallbacks"
    )
    pair_distance_tolerance_m: Distance_m | None = Field(
        None,
        description="a same-group pair distance counts as settled within this of its desired distance "
        "(default: max(2 % of the desired distance, 0.5 m))",
    )
    pair_distance_settle_max_s: Duration_s | None = Field(
        None, description="every pair distance settled (pair_distance_settle_s) by this mission time"
    )
    formation_error_tolerance_m: Distance_m | None = Field(
        None,
        description="a follower's slot error counts as settled below this (default: max(2 % of its "
        "slot's distance from its leader's, 0.5 m))",
    )
    formation_error_settle_max_s: Duration_s | None = Field(
        None, description="every slot error settled (formation_error_settle_s) by this mission time"
    )
    max_speed_max_mps: Speed_mps | None = Field(
        None, description="no vehicle faster than this (true ground speed)"
    )


class Mission(_Strict):
    name: Annotated[str, StringConstraints(strip_whitespace=True, min_length=1)]
    description: str = ""
    seed: int = Field(
        0, ge=0, le=2**32 - 1, description="seeds every random process of the run (sensor noise)"
    )
    origin: Origin
    duration_s: Duration_s = Field(description="length of the formation phase; t = 0 when formation starts")
    takeoff_alt_m: Height_m = 5.0
    plane_start: Literal["airborne", "runway"] = Field(
        "airborne",
        description="how planes start: airborne (default), in flight at takeoff_alt_m above their spawn, "
        "straight and level at cruise airspeed on spawn_yaw_rad, armed (a fleet of planes only: the "
        f"mission clock starts {AIRBORNE_START_S:g} s after they boot): the same start in the batch "
        "simulator and over MAVLink; "
        "runway: over MAVLink they take off from their spawn and loiter there until the formation "
        "starts (the batch simulator flies airborne starts only)",
    )
    vehicles: list[Vehicle] = Field(min_length=1, max_length=MAX_VEHICLES)
    formations: dict[FormationName, Formation] = Field(min_length=1, max_length=MAX_ITEMS)
    leader: Leader
    planner: Planner
    obstacles: list[Obstacle] = Field([], max_length=MAX_ITEMS)
    events: list[Event] = Field(max_length=MAX_ITEMS)
    environment: Environment = Environment()
    criteria: Criteria = Criteria()
    failsafe: Failsafe = Field(
        Failsafe(), description="what each vehicle does by itself on GCS loss or low battery"
    )
    on_vehicle_lost: Literal["continue", "abort"] = Field(
        "continue",
        description="a vehicle whose link is lost (or that drops out of the lockstep clock): the rest "
        "fly on without it (the report names it and the run is not ok), or the whole run aborts",
    )
    # Per-vehicle degradation (gcs/degradation.py); the defaults are our choices.
    vehicle_failsafe: Literal["hold", "land", "return"] = Field(
        "land",
        description="what a vehicle dropped from the formation (link lost, process dead, left OFFBOARD) is "
        "told to do, if it can still be reached: hold where it is, land where it is (default: it comes down "
        "out of the formation's way), or return to launch",
    )
    rejoin: bool = Field(
        True,
        description="a dropped vehicle whose link is healthy again and which still flies is put back in "
        "OFFBOARD and into the formation (false: it stays out)",
    )
    min_vehicles: int = Field(
        1,
        ge=1,
        le=MAX_VEHICLES,
        description="the mission goes on while at least this many vehicles fly in the formation; below "
        "that the fleet lands (default 1: fly on with whoever is left, as on_vehicle_lost: continue did)",
    )

    @property
    def vehicle_ids(self) -> list[str]:
        return [v.id for v in self.vehicles]

    @model_validator(mode="after")
    def _cross_fields(self) -> Mission:
        problems = cross_field_problems(self.model_dump())
        if problems:
            summary = "; ".join(f"{'.'.join(map(str, loc))}: {msg}" for loc, msg in problems)
            # The loader reads ctx["problems"] to report each one at its own path.
            raise PydanticCustomError(
                CROSS_FIELD_ERROR, "{summary}", {"summary": summary, "problems": problems}
            )
        return self


# ---------------------------------------------------------------------------------------------
# Cross-field checks on plain data. Lenient: a piece that is malformed is skipped here (pydantic
# reports it), so a broken section does not cascade into false problems elsewhere.


def _vec3(value: Any) -> np.ndarray | None:
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(_num(x) is not None for x in value):
        return np.array(value, dtype=float)
    return None


def _vehicle_ids(vehicles: Any) -> list[str] | None:
    """Ids of a well-formed vehicle list, else None (then id references are not checked)."""
    if not isinstance(vehicles, (list, tuple)) or not vehicles:
        return None
    ids = [_map(v).get("id") for v in vehicles]
    return [i for i in ids if isinstance(i, str)] if all(isinstance(i, str) for i in ids) else None


def _too_close(points: dict[Any, np.ndarray]) -> list[tuple[Any, Any, float]]:
    """(later key, earlier key, gap) for every pair closer than MIN_SPACING_M (vectorised:
    250 vehicles make 31k pairs)."""
    if not 2 <= len(points) <= MAX_VEHICLES:
        return []  # more than MAX_VEHICLES: refused elsewhere (and n^2 gaps would not fit in memory)
    keys = list(points)
    xyz = np.array([points[k] for k in keys])
    gaps = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=-1)
    later, earlier = np.nonzero(np.tril(gaps < MIN_SPACING_M, k=-1))
    return [(keys[i], keys[j], float(gaps[i, j])) for i, j in zip(later, earlier, strict=True)]


def _check_vehicles(vehicles: Any):
    seen: dict[str, int] = {}
    spawns: dict[int, np.ndarray] = {}
    for k, v in enumerate(_seq(vehicles)):
        vid, spawn = _map(v).get("id"), _vec3(_map(v).get("spawn_ned_m"))
        if isinstance(vid, str):
            if vid in seen:
                yield ("vehicles", k, "id"), f"duplicate vehicle id {vid!r} (also vehicles.{seen[vid]})"
            seen.setdefault(vid, k)
        if spawn is not None:
            spawns[k] = spawn
        if _map(v).get("type") == "quad" and _map(v).get("plane_model") is not None:
            yield (
                ("vehicles", k, "plane_model"),
                "plane_model is for planes (type: plane); a quad flies its airframe: and controller:",
            )
    names = [_map(v).get("id") for v in _seq(vehicles)]
    for k, j, gap_m in _too_close(spawns):
        yield (
            ("vehicles", k, "spawn_ned_m"),
            f"{gap_m:.2f} m from the spawn of {names[j]} (vehicles.{j}); spawns must be at least "
            f"{MIN_SPACING_M:g} m apart",
        )


def _check_formations(formations: Any, ids: list[str] | None):
    for name, formation in _map(formations).items():
        slots = _map(formation).get("slots_m")
        if not isinstance(slots, Mapping):
            continue  # missing or malformed: pydantic reports it
        loc = ("formations", name, "slots_m")
        if ids is not None:
            for vid in slots:
                if vid not in ids:
                    yield (*loc, vid), _unknown(vid, ids)
            for vid in ids:
                # an invalid id is reported once, at the vehicle, not again in every formation
                if vid not in slots and re.fullmatch(VEHICLE_ID_PATTERN, vid):
                    yield (*loc, vid), "missing slot: every vehicle needs a slot in every formation"
        placed = {vid: p for vid, p in ((vid, _vec3(slot)) for vid, slot in slots.items()) if p is not None}
        for vid, other_id, gap_m in _too_close(placed):
            yield (
                (*loc, vid),
                f"{gap_m:.2f} m from the slot of {other_id}; slots must be at least "
                f"{MIN_SPACING_M:g} m apart",
            )


def _check_times(items: Any, loc: Loc):
    """Schedule times: the first at 0, then strictly increasing."""
    previous = None
    for k, item in enumerate(_seq(items)):
        t_s = _num(_map(item).get("t_s"))
        if t_s is None:
            continue
        if k == 0 and t_s != 0.0:
            yield (*loc, 0, "t_s"), f"the first entry must be at t_s = 0, got {t_s:g}"
        if previous is not None and t_s <= previous:
            yield (*loc, k, "t_s"), f"times must strictly increase: {t_s:g} after {previous:g}"
        previous = t_s


def _check_leader(leader: Any, ids: list[str] | None):
    leader = _map(leader)
    key = "vehicle" if leader.get("type") == "vehicle" else "slot_of"
    who = leader.get(key)
    if ids is not None and isinstance(who, str) and who not in ids:
        yield ("leader", key), _unknown(who, ids)
    yield from _check_times(leader.get("waypoints"), ("leader", "waypoints"))
    yield from _check_times(leader.get("yaw"), ("leader", "yaw"))
    yield from _check_times(leader.get("heading"), ("leader", "heading"))


def _check_planner_fleet(planner: Any, leader: Any, vehicles: Any, events: Any):
    """The planner, the leader kind, the vehicle types and the events must go together (each
    planner's config declares what it flies and how it is led)."""
    kind = _map(planner).get("type")
    if not isinstance(kind, str) or kind not in PLANNERS:
        return
    config = planner_config(kind)
    leader = _map(leader)
    wanted = config.leader_type
    if leader.get("type") in ("vehicle", "virtual") and leader.get("type") != wanted:
        yield ("leader", "type"), f"planner {kind} needs a {wanted} leader (leader.type: {wanted})"
    elif leader.get("type") == wanted:
        yield from config.leader_problems(leader)
    flies = " and ".join(f"{t}s" for t in config.vehicle_types)
    for k, v in enumerate(_seq(vehicles)):
        t = _map(v).get("type")
        if t in ("quad", "plane") and t not in config.vehicle_types:
            yield ("vehicles", k, "type"), f"planner {kind} flies {flies}, not {t}s"
    if not config.can_split:
        splitters = ", ".join(name for name in PLANNERS if planner_config(name).can_split)
        for k, e in enumerate(_seq(events)):
            if _map(e).get("type") in ("split", "rejoin"):
                yield (
                    ("events", k, "type"),
                    f"planner {kind} cannot split a formation ({splitters} can)",
                )


def _check_planner(planner: Any, ids: list[str] | None, leader: Any = None):
    planner = _map(planner)
    kind = planner.get("type")
    if isinstance(kind, str) and kind in PLANNERS:
        yield from planner_config(kind).mission_problems(planner, ids)
        yield from planner_config(kind).fleet_problems(planner, _map(leader), ids)


def _check_split(event: Mapping, k: int, ids: list[str] | None):
    owner: dict[str, int] = {}
    for g, group in enumerate(_seq(event.get("groups"))):
        group = _map(group)
        loc = ("events", k, "groups", g)
        slots = _map(group.get("slots_m"))
        leader = group.get("leader")
        if isinstance(leader, str) and slots and leader not in slots:
            yield (*loc, "leader"), f"the group leader {leader!r} must be one of the group's slots_m"
        for vid in slots:
            if ids is not None and vid not in ids:
                yield (*loc, "slots_m", vid), _unknown(vid, ids)
            elif vid in owner:
                yield (*loc, "slots_m", vid), f"{vid} is already in group {owner[vid]}"
            owner.setdefault(vid, g)
        placed = {vid: p for vid, p in ((vid, _vec3(slot)) for vid, slot in slots.items()) if p is not None}
        for vid, other_id, gap_m in _too_close(placed):
            yield (
                (*loc, "slots_m", vid),
                f"{gap_m:.2f} m from the slot of {other_id}; slots must be at least "
                f"{MIN_SPACING_M:g} m apart",
            )
    if ids is not None and owner:
        left = [vid for vid in ids if vid not in owner]
        if left:
            yield ("events", k, "groups"), f"every vehicle must be in a group: {', '.join(left)} is in none"


def _check_events(
    events: Any, formation_names: list[str] | None, duration_s: float | None, ids: list[str] | None = None
):
    previous, initial, split = None, False, False
    for k, event in enumerate(_seq(events)):
        event = _map(event)
        t_s = _num(event.get("t_s"))
        if t_s is not None:
            if duration_s is not None and t_s > duration_s:
                yield ("events", k, "t_s"), f"after the end of the mission (duration_s = {duration_s:g})"
            if previous is not None and t_s < previous:
                yield ("events", k, "t_s"), f"events must be in time order: {t_s:g} after {previous:g}"
            previous = t_s
        if event.get("type") == "split":
            yield from _check_split(event, k, ids)
            split = True
        if event.get("type") == "rejoin":
            if not split:
                yield ("events", k, "type"), "a rejoin needs an earlier split"
            split = False
        if event.get("type") not in ("formation", "rejoin"):
            continue
        initial = initial or t_s == 0.0
        name = event.get("formation")
        if formation_names is not None and isinstance(name, str) and name not in formation_names:
            yield (
                ("events", k, "formation"),
                f"unknown formation {name!r}; formations: {', '.join(formation_names)}",
            )
    if isinstance(events, (list, tuple)) and not initial:
        yield ("events",), "no formation event at t_s = 0: the initial shape must be set at t_s = 0"


def _obstacle_shapes(obstacles: Any) -> list[tuple[int, str, Any]]:
    """(index, id, inflated shape) of every well-formed obstacle (malformed ones: pydantic reports them)."""
    shapes = []
    for k, o in enumerate(_seq(obstacles)):
        o = _map(o)
        alt = o.get("alt_range_m")
        margin = _num(o.get("margin_m", 0.3))
        if not (isinstance(alt, (list, tuple)) and len(alt) == 2) or margin is None or margin < 0:
            continue
        shape: Prism | Cylinder
        try:
            if o.get("type") == "prism":
                shape = Prism(np.array(o.get("vertices_ne_m"), dtype=float), float(alt[0]), float(alt[1]))
            elif o.get("type") == "cylinder":
                radius_m = float(o.get("radius_m"))  # type: ignore[arg-type]  # None: TypeError, skipped
                shape = Cylinder(np.array(o.get("center_ne_m"), dtype=float), radius_m, *map(float, alt))
            else:
                continue
            # Inside the try: a huge margin (refused by its range) can make the grown polygon degenerate.
            shapes.append((k, str(o.get("id")), shape.inflated(margin)))
        except (TypeError, ValueError, np.linalg.LinAlgError):
            continue
    return shapes


def _mission_points(data: Mapping) -> list[tuple[Loc, str, np.ndarray, np.ndarray | None]]:
    """(field path, what, point, end of segment or None) of every start and target of the mission."""
    points: list = []
    takeoff = _num(data.get("takeoff_alt_m", 5.0)) or 5.0
    for k, v in enumerate(_seq(data.get("vehicles"))):
        spawn = _vec3(_map(v).get("spawn_ned_m"))
        if spawn is not None:
            top = spawn + np.array([0.0, 0.0, -takeoff])
            points.append(
                (
                    ("vehicles", k, "spawn_ned_m"),
                    f"the start (and takeoff column) of {_map(v).get('id')}",
                    spawn,
                    top,
                )
            )
    leader = _map(data.get("leader"))
    formations = _map(data.get("formations"))
    slots_by_formation = {
        name: {
            vid: p
            for vid, p in ((vid, _vec3(x)) for vid, x in _map(_map(f).get("slots_m")).items())
            if p is not None
        }
        for name, f in formations.items()
    }
    origin_id = leader.get("vehicle") if leader.get("type") == "vehicle" else leader.get("slot_of")
    for k, w in enumerate(_seq(leader.get("waypoints"))):
        target = _vec3(_map(w).get("ned_m"))
        if target is None:
            continue
        if len(points) > MAX_OBSTACLE_CHECKS:
            break  # the caller refuses this many (building them all could take minutes)
        points.append((("leader", "waypoints", k, "ned_m"), "a leader waypoint", target, None))
        for name, slots in slots_by_formation.items():
            base = slots.get(origin_id, np.zeros(3)) if isinstance(origin_id, str) else np.zeros(3)
            for vid, slot in slots.items():
                if vid != origin_id:
                    # Unrotated slots: the formations of the target-led planners do not turn.
                    points.append(
                        (
                            ("leader", "waypoints", k, "ned_m"),
                            f"{vid}'s target in formation {name}",
                            target + slot - base,
                            None,
                        )
                    )
    for k, e in enumerate(_seq(data.get("events"))):
        for g, group in enumerate(_seq(_map(e).get("groups"))):
            group = _map(group)
            target = _vec3(group.get("target_ned_m"))
            slots = {
                vid: p
                for vid, p in ((vid, _vec3(x)) for vid, x in _map(group.get("slots_m")).items())
                if p is not None
            }
            if target is None:
                continue
            leader_id = group.get("leader")
            base = slots.get(leader_id, np.zeros(3)) if isinstance(leader_id, str) else np.zeros(3)
            for vid, slot in slots.items():
                points.append(
                    (
                        ("events", k, "groups", g, "target_ned_m"),
                        f"{vid}'s target in this group",
                        target + slot - base,
                        None,
                    )
                )
    return points


def _check_obstacles(data: Mapping):
    seen: dict[str, int] = {}
    for k, o in enumerate(_seq(data.get("obstacles"))):
        oid = _map(o).get("id")
        if isinstance(oid, str):
            if oid in seen:
                yield ("obstacles", k, "id"), f"duplicate obstacle id {oid!r} (also obstacles.{seen[oid]})"
            seen.setdefault(oid, k)
    shapes = _obstacle_shapes(data.get("obstacles"))
    if not shapes:
        return
    points = _mission_points(data)
    if len(points) * len(shapes) > MAX_OBSTACLE_CHECKS:
        yield (
            ("obstacles",),
            f"too many targets to check against the obstacles (over {len(points)} waypoint/slot targets "
            f"x {len(shapes)} obstacles; at most {MAX_OBSTACLE_CHECKS}): fewer waypoints or formations",
        )
        return
    for loc, what, p0, p1 in points:
        for k, oid, shape in shapes:
            hit = shape.segment_intersects(p0, p1) if p1 is not None else shape.contains(p0)
            if hit:
                yield loc, f"{what} lies inside obstacle {oid!r} (obstacles.{k}, grown by its margin_m)"


def cross_field_problems(data: Mapping) -> list[tuple[Loc, str]]:
    """Problems that involve several fields, each as (field path, message)."""
    data = _map(data)
    ids = _vehicle_ids(data.get("vehicles"))
    formations = data.get("formations")
    names = [n for n in formations if isinstance(n, str)] if isinstance(formations, Mapping) else None
    duration_s = _num(data.get("duration_s"))
    duration_s = duration_s if duration_s is not None and duration_s > 0 else None
    return [
        *_check_vehicles(data.get("vehicles")),
        *_check_formations(formations, ids),
        *_check_leader(data.get("leader"), ids),
        *_check_planner(data.get("planner"), ids, data.get("leader")),
        *_check_planner_fleet(
            data.get("planner"), data.get("leader"), data.get("vehicles"), data.get("events")
        ),
        *_check_events(data.get("events"), names, duration_s, ids),
        *_check_obstacles(data),
        *failsafe_problems(data),
        *_check_min_vehicles(data.get("min_vehicles"), ids),
    ]


def _check_min_vehicles(value, ids) -> list[tuple[Loc, str]]:
    n = _num(value)
    if n is None or ids is None or n <= len(ids):
        return []
    return [(("min_vehicles",), f"min_vehicles ({n:g}) is more than the mission's {len(ids)} vehicles")]
