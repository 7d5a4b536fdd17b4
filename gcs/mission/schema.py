"""Schema of a mission file (YAML), as pydantic v2 models.

Every model forbids unknown keys, so a typo is an error instead of a silently ignored field.
Checks that need several sections at once live in gcs/mission/checks.py (`cross_field_problems`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, Union

import numpy as np
from pydantic import (
    Field,
    StringConstraints,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from gcs.mission.checks import MAX_VEHICLES, cross_field_problems
from gcs.mission.failsafe import Failsafe
from gcs.mission.fields import (
    MAX_ITEMS,
    NORTH_EAST,
    Altitude_m,
    Angle_rad,
    Distance_m,
    Duration_s,
    Height_m,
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
from gcs.mission.trajectories import Trajectory
from gcs.obstacles import Cylinder, Prism, convex_polygon
from gcs.planners import planner_configs
from gcs.planners.base import PlannerConfig
from vehicles.control.registry import CONTROLLERS
from vehicles.frames import GeoPoint
from vehicles.quad_airframes import AirframeError, available_quad_airframes, load_quad_airframe

AVAILABLE_CONTROLLERS = tuple(CONTROLLERS)
CROSS_FIELD_ERROR = "mission_cross_field"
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
