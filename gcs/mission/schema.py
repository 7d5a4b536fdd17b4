"""Schema of a mission file (YAML), as pydantic v2 models.

Every model forbids unknown keys, so a typo is an error instead of a silently ignored field.
Checks that need several sections at once (vehicle ids used in formations, event names, spacing)
live in `cross_field_problems`, which works on plain data so the loader can run it even when
other fields are broken and still report every problem, each with its own field path.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    StringConstraints,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from gcs.obstacles import Cylinder, Prism, convex_polygon
from vehicles.control.registry import CONTROLLERS
from vehicles.frames import GeoPoint
from vehicles.quad_airframes import AirframeError, available_quad_airframes, load_quad_airframe

AVAILABLE_CONTROLLERS = tuple(CONTROLLERS)
MAX_VEHICLES = 250  # sysids 1..250; 255 is the GCS
MIN_SPACING_M = 1.0  # closer spawns/slots are certainly a typo (and a collision)
CROSS_FIELD_ERROR = "mission_cross_field"

Loc = tuple[str | int, ...]


def _fixed_length(n: int, what: str):
    """Turn pydantic's 'Field required' at index k of a short tuple into one clear message."""

    def check(value: Any) -> Any:
        if isinstance(value, (list, tuple)) and len(value) != n:
            raise PydanticCustomError(
                "wrong_length", "expected {what}, got {count} item(s)", {"what": what, "count": len(value)}
            )
        return value

    return BeforeValidator(check)


Vec3 = Annotated[tuple[float, float, float], _fixed_length(3, "a list of 3 numbers [x, y, z]")]
Edge = Annotated[tuple[str, str], _fixed_length(2, "a pair of vehicle ids [id, id]")]
VEHICLE_ID_PATTERN = r"^[a-z][a-z0-9_]*$"
VehicleId = Annotated[str, StringConstraints(pattern=VEHICLE_ID_PATTERN)]
# Names appear in dotted field paths, so no dots or spaces.
FormationName = Annotated[str, StringConstraints(pattern=r"^[A-Za-z][A-Za-z0-9_-]*$")]
Positive = Annotated[float, Field(gt=0)]
Negative = Annotated[float, Field(lt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Origin(_Strict):
    """Geodetic origin of the shared NED frame."""

    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float

    def geo_point(self) -> GeoPoint:
        return GeoPoint(self.lat_deg, self.lon_deg, self.alt_m)


class VehicleLimits(_Strict):
    """Per-vehicle dynamic limits; None means the vehicle model's default."""

    max_speed_mps: Positive | None = None
    max_tilt_rad: float | None = Field(None, gt=0, le=1.2)
    max_tilt_rate_radps: Positive | None = None
    max_yaw_rate_radps: Positive | None = None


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
    spawn_ned_m: Vec3 = Field(description="home position in the shared NED frame (d = 0: on the ground)")
    spawn_yaw_rad: float = 0.0
    limits: VehicleLimits = VehicleLimits()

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
        description="vehicle id -> slot [x_forward, y_right, z_down] in the formation frame"
    )


class Waypoint(_Strict):
    t_s: NonNegative
    ned_m: Vec3


class YawSegment(_Strict):
    t_s: NonNegative
    yaw_rad: float
    rate_radps: float = 0.0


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
    waypoints: list[Waypoint] = Field(min_length=1)
    yaw: list[YawSegment] = Field(default_factory=lambda: [YawSegment(t_s=0.0, yaw_rad=0.0)], min_length=1)


class HeadingCommand(_Strict):
    t_s: NonNegative
    yaw_rad: float


class VehicleLeader(_Strict):
    """A real vehicle leads, commanded by the ground station (Zhao 2012: only the leader knows the
    manoeuvre): `waypoints` are its targets y_f (mmpc, central_mpc), `heading` and `speed_mps` its
    speed/heading commands (pair_mpc)."""

    type: Literal["vehicle"]
    vehicle: str = Field(description="id of the leading vehicle")
    waypoints: list[Waypoint] = Field(default_factory=list, description="targets, each from its time on")
    heading: list[HeadingCommand] = Field(
        default_factory=list, description="heading commands, each from its time on"
    )
    speed_mps: Positive | None = Field(None, description="commanded speed of the leader (pair_mpc)")


Leader = Annotated[VirtualLeader | VehicleLeader, Field(discriminator="type")]


class EdgeList(_Strict):
    edges: list[Edge]


# Union tags show up in error locs; names no mission key can have, so the loader can drop them.
GRAPH_TAGS = ("graph:complete", "graph:edges")


def _graph_tag(value: Any) -> str | None:
    if isinstance(value, str):
        return GRAPH_TAGS[0]
    if isinstance(value, (Mapping, EdgeList)):
        return GRAPH_TAGS[1]
    return None


Graph = Annotated[
    Annotated[Literal["complete"], Tag(GRAPH_TAGS[0])] | Annotated[EdgeList, Tag(GRAPH_TAGS[1])],
    Discriminator(
        _graph_tag,
        custom_error_type="graph_type",
        custom_error_message='graph must be "complete" or {edges: [[id, id], ...]}',
    ),
]


DEFAULT_PLANNER_LATENCY_S = 0.02


class _PlannerBase(_Strict):
    """What every planner has: when, in lockstep, its setpoints take effect after its step."""

    latency_s: Annotated[float, Field(ge=0, le=1.0)] | Literal["measured"] = Field(
        DEFAULT_PLANNER_LATENCY_S,
        description="lockstep: simulated seconds from a planner step to its setpoints taking effect "
        "(a link and solve delay, the same in every run); 'measured': the step's real solve time, "
        "which makes the run depend on the machine. Wall clock: the real delay, whatever this says",
    )


class PotentialFieldPlanner(_PlannerBase):
    """Liao 2014 potential field + consensus; defaults are the paper's gains (25)."""

    type: Literal["potential_field"]
    rate_hz: Positive = 10.0
    k_f: Negative = -0.1
    k_v: Negative = -0.35
    k_psi: Negative = -0.5
    eps_a: float = Field(0.1, gt=0, lt=1)
    rho_a_m: Positive = 4.5
    r_a_m: Positive = 5.0
    graph: Graph = "complete"
    leader_access: dict[str, NonNegative] | None = Field(
        None, description="c_i per vehicle; omitted: all 1.0; vehicles not listed get 0"
    )

    def edge_list(self, vehicle_ids: list[str]) -> list[tuple[str, str]]:
        """Undirected edges, with "complete" expanded over `vehicle_ids`."""
        if self.graph == "complete":
            return [(a, b) for k, a in enumerate(vehicle_ids) for b in vehicle_ids[k + 1 :]]
        return list(self.graph.edges)

    def leader_weights(self, vehicle_ids: list[str]) -> dict[str, float]:
        if self.leader_access is None:
            return dict.fromkeys(vehicle_ids, 1.0)
        return {vid: float(self.leader_access.get(vid, 0.0)) for vid in vehicle_ids}


class PairMpcPlanner(_PlannerBase):
    """Zhao 2012 ch. 3: each wingman's pair MPC on its leader (speed/heading of a fixed-wing)."""

    type: Literal["pair_mpc"]
    rate_hz: Positive = Field(5.0, description="1 / Ts (thesis Ts = 0.2 s)")
    tau_v_s: Positive = Field(5.0, description="speed autopilot time constant (3.13)")
    tau_psi_s: Positive = Field(0.75, description="heading autopilot time constant (3.14)")
    horizon_steps: int = Field(20, ge=1, le=200, description="N2, prediction horizon in samples")
    control_horizon_steps: int = Field(3, ge=1, le=50, description="Nu")
    effort_weight: Positive = Field(0.5, description="lambda of (3.21) (not given in the thesis)")
    max_delta_speed_mps: Positive = Field(0.2, description="|dV_c| per sample")
    max_delta_heading_rad: Positive = Field(0.07, description="|dpsi_c| per sample")
    min_separation_x_m: float = Field(1.0, description="x >= x_min: the leader at least this far ahead")
    min_separation_y_m: float = Field(
        1.0, description="y >= y_min: the leader at least this far to the right"
    )
    terminal_constraint: bool = Field(False, description="terminal equality constraint (§3.2.4)")
    max_speed_mps: Positive | None = None
    min_speed_mps: Positive | None = None

    @model_validator(mode="after")
    def _horizons(self) -> PairMpcPlanner:
        if self.control_horizon_steps > self.horizon_steps:
            raise PydanticCustomError(
                "horizon", "control_horizon_steps ({nu}) must not exceed horizon_steps ({n})",
                {"nu": self.control_horizon_steps, "n": self.horizon_steps},
            )  # fmt: skip
        return self


class MmpcPlanner(_PlannerBase):
    """Zhao 2012 ch. 4: multiplexed robust decentralized MPC with obstacles and splits."""

    type: Literal["mmpc"]
    slot_s: Positive = Field(0.1, description="MMPC update slot: one vehicle (or all, synchronous) per slot")
    sample_time_s: Positive = Field(0.3, description="model sample time Ts")
    horizon_steps: int = Field(3, ge=1, le=50, description="N")
    schedule: list[str] | None = Field(
        None, description="update sequence of vehicle ids, e.g. [uav1, uav2, uav1, uav3]; null = round robin"
    )
    synchronous: bool = Field(False, description="Scheme 1 baseline: every vehicle updates together every Ts")
    robust: bool = Field(True, description="constraint tightening and the stabilising terminal law")
    disturbance_m: NonNegative = Field(
        0.1, description="inf-norm bound of the position disturbance per sample"
    )
    uncertainty: float = Field(0.1, ge=0, lt=1, description="model uncertainty epsilon (4.4)")
    target_weight: Positive = Field(1.0, description="Q_f")
    formation_weight: Positive = Field(1.0, description="Q_l")
    input_weight: Positive = Field(0.1, description="R")
    max_speed_mps: Positive = 5.0
    d_safe_m: Positive = Field(0.5, description="inf-norm separation between neighbours (4.11)")
    d_com_m: Positive = Field(10.0, description="inf-norm communication range (4.12)")
    neighbours: int = Field(2, ge=1, le=6, description="closest neighbours each vehicle considers")
    sensor_range_m: Positive = Field(3.0, description="spatial horizon H_i for sensed obstacles")
    step_constraint: bool = Field(True, description="the spatial-horizon step constraint (4.20)")
    dims: Literal[2, 3] = 2
    model_omega_xy_radps: Positive | None = None
    model_zeta_xy: Positive | None = None
    model_omega_z_radps: Positive | None = None
    model_zeta_z: Positive | None = None

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.slot_s

    @model_validator(mode="after")
    def _timing(self) -> MmpcPlanner:
        ratio = self.sample_time_s / self.slot_s
        if self.d_com_m <= self.d_safe_m:
            raise PydanticCustomError("range", "d_com_m must exceed d_safe_m", {})
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise PydanticCustomError(
                "slot", "sample_time_s ({ts}) must be a whole number of slots ({slot})",
                {"ts": self.sample_time_s, "slot": self.slot_s},
            )  # fmt: skip
        return self


class HoldMpcPlanner(_PlannerBase):
    """Zhao 2012 ch. 5: input-hold, variable-horizon MPC over a fast onboard loop."""

    type: Literal["hold_mpc"]
    rate_hz: Positive = Field(50.0, description="setpoint stream (position + velocity)")
    hold_steps: int = Field(5, ge=1, le=20, description="N: the input is held over N model steps")
    model_step_s: Positive = Field(0.04, description="Td")
    max_horizon_blocks: int = Field(20, ge=1, le=100, description="largest H (in hold blocks)")
    fixed_horizon_steps: int | None = Field(
        None, ge=1, le=200, description="conventional MPC: no hold, this fixed horizon (Table 5.4)"
    )
    max_horizontal_speed_mps: Positive = 2.0
    max_vertical_speed_mps: Positive = 1.2
    target_position_m: Positive = Field(0.1, description="formation target set Q_f: position box half-width")
    target_velocity_mps: Positive = Field(0.2, description="Q_f: velocity box half-width")
    disturbance_mps2: NonNegative = Field(
        0.5, description="disturbance acceleration bound for the tightening"
    )
    time_weight: Positive = Field(1.0, description="cost per hold block (the +H term)")
    acceleration_feedforward: bool = Field(
        True,
        description="stream the plan's acceleration with x_m as the feed-forward of the onboard position "
        "law (5.37); false: the thesis's literal position + velocity uplink",
    )


class CentralMpcPlanner(_PlannerBase):
    """A centralized formation MPC over the stacked fleet (the baseline Zhao decentralizes)."""

    type: Literal["central_mpc"]
    rate_hz: Positive = 5.0
    sample_time_s: Positive = 0.2
    horizon_steps: int = Field(
        8, ge=1, le=50, description="N (1.6 s at 0.2 s: 10 quads solve within 5 ms median / 20 ms p95)"
    )
    target_weight: Positive = 1.0
    formation_weight: Positive = 1.0
    input_weight: Positive = 0.1
    max_speed_mps: Positive = 5.0
    d_safe_m: Positive = 0.5
    dims: Literal[2, 3] = 3


Planner = Annotated[
    PotentialFieldPlanner | PairMpcPlanner | MmpcPlanner | HoldMpcPlanner | CentralMpcPlanner,
    Field(discriminator="type"),
]
VEHICLE_LEADER_PLANNERS = ("pair_mpc", "mmpc", "central_mpc")


# ---------------------------------------------------------------------------------------------
# Obstacles

AltRange = Annotated[tuple[float, float], _fixed_length(2, "a list of 2 numbers [alt_min, alt_max]")]
Vec2 = Annotated[tuple[float, float], _fixed_length(2, "a list of 2 numbers [north, east]")]


class _Obstacle(_Strict):
    id: FormationName
    alt_range_m: AltRange = Field(description="[bottom, top] altitude above the mission origin, m")
    appears_s: NonNegative = Field(
        0.0, description="pop-up time on the mission clock (0: there from the start)"
    )
    sensed: bool = Field(
        False, description="a small/pop-up obstacle the vehicles only see within the planner's sensor range"
    )
    margin_m: NonNegative = Field(0.3, description="planners inflate it by this (vehicle radius + safety)")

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
    vertices_ne_m: list[Vec2] = Field(min_length=3)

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
    radius_m: Positive

    def shape(self) -> Cylinder:
        return Cylinder(np.array(self.center_ne_m), self.radius_m, *self.alt_range_m)


Obstacle = Annotated[PrismObstacle | CylinderObstacle, Field(discriminator="type")]


class FormationEvent(_Strict):
    type: Literal["formation"]
    t_s: NonNegative
    formation: str


class SplitGroup(_Strict):
    leader: str = Field(description="the group's leader (the mission leader, or a new sub-leader)")
    target_ned_m: Vec3 = Field(description="where the group leader goes")
    slots_m: dict[str, Vec3] = Field(min_length=1, description="members -> slot, relative within the group")


class SplitEvent(_Strict):
    """The fleet splits into groups with their own leaders and targets (Zhao 2012 §4.6 case 2)."""

    type: Literal["split"]
    t_s: NonNegative
    groups: list[SplitGroup] = Field(min_length=2)


class RejoinEvent(_Strict):
    """The groups merge again into one formation behind the mission leader."""

    type: Literal["rejoin"]
    t_s: NonNegative
    formation: str


Event = Annotated[FormationEvent | SplitEvent | RejoinEvent, Field(discriminator="type")]


class GpsNoise(_Strict):
    horizontal_sigma_m: NonNegative
    vertical_sigma_m: NonNegative
    velocity_sigma_mps: NonNegative = 0.1
    rate_hz: Positive = 5.0


class Gust(_Strict):
    """A 1-cosine gust (MIL-F-8785C): rises from 0 to `peak_ned_mps` and back over `duration_s`."""

    start_s: NonNegative = Field(
        description="start on the vehicles' clock (simulated s since they boot; the formation phase "
        "begins after takeoff, some 20-40 s later): use period_s for gusts all through a mission"
    )
    duration_s: Positive
    peak_ned_mps: Vec3
    period_s: Positive | None = Field(None, description="repeat every period_s (>= duration_s)")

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
    baro_sigma_m: NonNegative | None = Field(None, description="override the barometer's white noise")
    baro_drift_sigma_m: NonNegative | None = Field(None, description="override the barometer's drift")


class Environment(_Strict):
    wind_ned_mps: Vec3 = (0.0, 0.0, 0.0)
    turbulence: NonNegative | Literal["light", "moderate", "severe"] | None = Field(
        None,
        description="Dryden turbulence: the wind speed at 20 ft in m/s, or light/moderate/severe",
    )
    gusts: list[Gust] = []
    gps_noise: GpsNoise | None = None
    sensor_noise: SensorNoise | None = None


class Criteria(_Strict):
    """Success criteria; a criterion left out is not checked."""

    min_separation_m: Positive | None = None
    steady_state_settle_s: Positive = 20.0
    steady_distance_error_max_m: Positive | None = None
    steady_horizontal_distance_error_max_m: Positive | None = None
    steady_vertical_distance_error_max_m: Positive | None = None
    leader_path_error_max_m: Positive | None = None
    waypoint_tolerance_m: Positive = Field(
        1.0,
        description="every waypoint (or group target) held for at least steady_state_settle_s must be "
        "reached this close by the vehicle that should reach it (on the leader's slot, or the leader)",
    )
    shape_reached_rms_m: Positive = Field(
        1.0, description="a formation counts as reached when its steady-state RMS shape error is below this"
    )
    slot_error_rms_max_m: Positive | None = Field(
        None,
        description="RMS distance of the followers from their slots (relative to their group leader) "
        "after steady_state_settle_s",
    )
    slot_error_max_m: Positive | None = Field(None, description="the same, largest")
    planner_fallbacks_max: int | None = Field(None, ge=0, description="at most this many planner fallbacks")


class Mission(_Strict):
    name: Annotated[str, StringConstraints(strip_whitespace=True, min_length=1)]
    description: str = ""
    seed: int = Field(0, ge=0, description="seeds every random process of the run (sensor noise)")
    origin: Origin
    duration_s: Positive = Field(description="length of the formation phase; t = 0 when formation starts")
    takeoff_alt_m: Positive = 5.0
    vehicles: list[Vehicle] = Field(min_length=1, max_length=MAX_VEHICLES)
    formations: dict[FormationName, Formation] = Field(min_length=1)
    leader: Leader
    planner: Planner
    obstacles: list[Obstacle] = []
    events: list[Event]
    environment: Environment = Environment()
    criteria: Criteria = Criteria()
    on_vehicle_lost: Literal["continue", "abort"] = Field(
        "continue",
        description="a vehicle whose link is lost (or that drops out of the lockstep clock): the rest "
        "fly on without it (the report names it and the run is not ok), or the whole run aborts",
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


def _num(value: Any) -> float | None:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def _vec3(value: Any) -> np.ndarray | None:
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(_num(x) is not None for x in value):
        return np.array(value, dtype=float)
    return None


def _seq(value: Any) -> list:
    return list(value) if isinstance(value, (list, tuple)) else []


def _map(value: Any) -> Mapping:
    return value if isinstance(value, Mapping) else {}


def _vehicle_ids(vehicles: Any) -> list[str] | None:
    """Ids of a well-formed vehicle list, else None (then id references are not checked)."""
    if not isinstance(vehicles, (list, tuple)) or not vehicles:
        return None
    ids = [_map(v).get("id") for v in vehicles]
    return ids if all(isinstance(i, str) for i in ids) else None


def _unknown(vid: Any, ids: list[str]) -> str:
    return f"unknown vehicle {vid!r}; vehicles: {', '.join(dict.fromkeys(ids))}"


def _too_close(points: dict[Any, np.ndarray]) -> list[tuple[Any, Any, float]]:
    """(later key, earlier key, gap) for every pair closer than MIN_SPACING_M (vectorised:
    250 vehicles make 31k pairs)."""
    if len(points) < 2:
        return []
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


def _disconnected_part(ids: list[str], edges: list[tuple[str, str]]) -> list[str]:
    """Vehicles not reachable from the first one (empty when the graph is connected)."""
    reached, frontier = {ids[0]}, [ids[0]]
    while frontier:
        here = frontier.pop()
        for a, b in edges:
            for u, w in ((a, b), (b, a)):
                if u == here and w not in reached:
                    reached.add(w)
                    frontier.append(w)
    return [vid for vid in ids if vid not in reached]


# What each planner flies and how it is led.
PLANNER_VEHICLE_TYPE = {
    "potential_field": "quad", "pair_mpc": "plane", "mmpc": "quad", "hold_mpc": "quad", "central_mpc": "quad",
}  # fmt: skip
SPLIT_PLANNERS = ("mmpc", "central_mpc")


def _check_planner_fleet(planner: Any, leader: Any, vehicles: Any, events: Any):
    """The planner, the leader kind, the vehicle types and the events must go together."""
    kind = _map(planner).get("type")
    if kind not in PLANNER_VEHICLE_TYPE:
        return
    leader = _map(leader)
    wanted = "vehicle" if kind in VEHICLE_LEADER_PLANNERS else "virtual"
    if leader.get("type") in ("vehicle", "virtual") and leader.get("type") != wanted:
        yield ("leader", "type"), f"planner {kind} needs a {wanted} leader (leader.type: {wanted})"
    elif wanted == "vehicle":
        if kind == "pair_mpc":
            if not _seq(leader.get("heading")):
                yield ("leader", "heading"), "pair_mpc needs the leader's heading commands"
            if leader.get("speed_mps") is None:
                yield ("leader", "speed_mps"), "pair_mpc needs the leader's commanded speed"
        elif not _seq(leader.get("waypoints")):
            yield ("leader", "waypoints"), f"{kind} needs at least one target for the leader"
    vehicle_type = PLANNER_VEHICLE_TYPE[kind]
    for k, v in enumerate(_seq(vehicles)):
        t = _map(v).get("type")
        if t in ("quad", "plane") and t != vehicle_type:
            yield ("vehicles", k, "type"), f"planner {kind} flies {vehicle_type}s, not {t}s"
    if kind not in SPLIT_PLANNERS:
        for k, e in enumerate(_seq(events)):
            if _map(e).get("type") in ("split", "rejoin"):
                yield (
                    ("events", k, "type"),
                    f"planner {kind} cannot split a formation (mmpc, central_mpc can)",
                )


def _check_schedule(planner: Any, ids: list[str] | None):
    schedule = _map(planner).get("schedule")
    if ids is None or not isinstance(schedule, (list, tuple)):
        return
    if not schedule:
        yield ("planner", "schedule"), "an empty schedule updates nobody (omit it for round robin)"
        return
    for k, vid in enumerate(schedule):
        if isinstance(vid, str) and vid not in ids:
            yield ("planner", "schedule", k), _unknown(vid, ids)
    missing = [vid for vid in ids if vid not in schedule]
    if missing:
        yield ("planner", "schedule"), f"never updates {', '.join(missing)}: every vehicle needs a slot"


def _check_planner(planner: Any, ids: list[str] | None):
    planner = _map(planner)
    yield from _check_schedule(planner, ids)
    if planner.get("type") != "potential_field":
        return
    defaults = PotentialFieldPlanner.model_fields
    rho_a_m = _num(planner.get("rho_a_m", defaults["rho_a_m"].default))
    r_a_m = _num(planner.get("r_a_m", defaults["r_a_m"].default))
    if rho_a_m is not None and r_a_m is not None and r_a_m <= rho_a_m:
        yield ("planner", "r_a_m"), f"must be greater than rho_a_m ({r_a_m:g} <= {rho_a_m:g}; Liao (11))"
    graph = planner.get("graph", "complete")
    if ids is not None and isinstance(graph, Mapping) and isinstance(graph.get("edges"), (list, tuple)):
        edges, usable = [], True
        for k, edge in enumerate(graph["edges"]):
            if not (
                isinstance(edge, (list, tuple)) and len(edge) == 2 and all(isinstance(v, str) for v in edge)
            ):
                usable = False  # malformed: pydantic reports it
                continue
            for end, vid in enumerate(edge):
                if vid not in ids:
                    usable = False
                    yield ("planner", "graph", "edges", k, end), _unknown(vid, ids)
            if edge[0] == edge[1]:
                yield ("planner", "graph", "edges", k), "an edge must join two different vehicles"
            edges.append(tuple(edge))
        cut = _disconnected_part(ids, edges) if usable else []
        if cut:
            yield (
                ("planner", "graph", "edges"),
                f"the communication graph is not connected: {', '.join(cut)} cannot reach {ids[0]} "
                "(Liao Assumption 1)",
            )
    access = planner.get("leader_access")
    if isinstance(access, Mapping):
        if ids is not None:
            for vid in access:
                if vid not in ids:
                    yield ("planner", "leader_access", vid), _unknown(vid, ids)
        weights = [_num(c) for c in access.values()]
        if all(c is not None for c in weights) and sum(weights) <= 0:
            yield (
                ("planner", "leader_access"),
                "nobody hears the leader: the sum of c_i must be > 0 (Liao (13))",
            )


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
        try:
            if o.get("type") == "prism":
                shape = Prism(np.array(o.get("vertices_ne_m"), dtype=float), float(alt[0]), float(alt[1]))
            elif o.get("type") == "cylinder":
                shape = Cylinder(
                    np.array(o.get("center_ne_m"), dtype=float), float(o.get("radius_m")), *map(float, alt)
                )
            else:
                continue
        except (TypeError, ValueError):
            continue
        shapes.append((k, str(o.get("id")), shape.inflated(margin)))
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
            base = slots.get(group.get("leader"), np.zeros(3))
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
    for loc, what, p0, p1 in _mission_points(data):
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
        *_check_planner(data.get("planner"), ids),
        *_check_planner_fleet(
            data.get("planner"), data.get("leader"), data.get("vehicles"), data.get("events")
        ),
        *_check_events(data.get("events"), names, duration_s, ids),
        *_check_obstacles(data),
    ]
