"""The shape every formation planner has: what it is built from, what it sees, what it returns.

A planner is a class with one plain constructor, `Planner(context, config)`:
- `config`: its own pydantic model (a `PlannerConfig` subclass in gcs/planners/<name>/config.py),
  the one declaration of its parameters, defaults (the paper's values) and checks; the mission
  schema builds its `planner:` union from these declarations (gcs/planners/__init__.py);
- `context`: a `PlannerContext`, what the mission says about the fleet (ids, kinds, airframe
  models, limits, obstacles, the formation/leader timeline).
`prepare()` does set-up that takes time (solvers per obstacle), called once on the ground;
`step(t_s, observations, reference)` returns one `SetpointCommand` per vehicle it flies.

Planners are pure computation: no sockets, no clocks, no MAVLink. The mission runner (over
MAVLink) and the batch simulator (in-process) both call `step` with the same types.
All vectors are in the mission's shared NED frame. The template: docs/architecture.md.
"""

from __future__ import annotations

import math
import typing
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field

from gcs.mission.fields import Loc, Problems, Strict, seq


@dataclass(frozen=True, slots=True)
class VehicleObservation:
    """What the GCS knows of one vehicle at planning time (its own estimate, not truth)."""

    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    yaw_rad: float
    # What its onboard controller reports (gcs/fleet.py): saturated axes and the PCH hedge.
    controller_saturated_axes: int = 0
    controller_hedge_radps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Its attitude estimate (roll, pitch) from ATTITUDE; NaN when not known (reach_mpc reads it).
    roll_pitch_rad: tuple[float, float] = (math.nan, math.nan)
    # nn_adaptive's largest NN weight norm (NN_WNORM); NaN when its controller has no NN.
    controller_nn_weight_norm: float = math.nan


@dataclass(frozen=True, slots=True)
class Group:
    """Vehicles flying one formation together: the whole fleet, or one part after a split.

    leader_id: the vehicle that leads the group (None: the mission's virtual leader leads it).
    target_ned_m: where the group leader goes (for a vehicle leader, its current target y_f).
    The desired relative position of two members i, j is slots_ned_m[i] - slots_ned_m[j].
    """

    leader_id: str | None
    member_ids: tuple[str, ...]
    target_ned_m: np.ndarray


@dataclass(frozen=True, slots=True)
class ActiveObstacle:
    """An obstacle that exists at this instant (a pop-up only from its time on).

    sensed: a small or pop-up obstacle the vehicles see only within their sensor range
    (Zhao 2012 (4.20)); otherwise known a priori. margin_m: how much planners inflate it.
    """

    id: str
    shape: Any  # gcs.obstacles.Prism | gcs.obstacles.Cylinder
    sensed: bool = False
    margin_m: float = 0.3


@dataclass(frozen=True, slots=True)
class FormationReference:
    """The mission's reference at one instant.

    slots_ned_m: each vehicle's slot p_fi, already rotated from the formation frame into NED.
    leader_slot_ned_m: the virtual leader's own slot p_fv, rotated likewise (zero when the leader
    is the formation origin or a vehicle).
    leader_position_ned_m: the virtual leader's position, or a vehicle leader's current target.
    leader_velocity_ned_mps: the virtual leader's velocity (zero between step waypoints), or the
    velocity of the leader's trajectory; leader_acceleration_ned_mps2 likewise (zero unless a
    trajectory turns).
    leader_speed_mps: the commanded speed of a vehicle leader (pair_mpc), NaN when not given.
    groups: one Group, or one per part after a split.
    """

    leader_position_ned_m: np.ndarray
    leader_yaw_rad: float
    slots_ned_m: dict[str, np.ndarray]
    leader_slot_ned_m: np.ndarray
    formation_name: str = ""
    leader_velocity_ned_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    leader_acceleration_ned_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    leader_speed_mps: float = math.nan
    groups: tuple[Group, ...] = ()
    obstacles: tuple[ActiveObstacle, ...] = ()


@dataclass(frozen=True, slots=True)
class SetpointCommand:
    """One setpoint for one vehicle. None means "not commanded" for that quantity, a NaN
    component "not commanded" on that axis (a plane's altitude hold beside a horizontal velocity:
    position (NaN, NaN, d), velocity (v_n, v_e, NaN)).

    The link layer turns this into SET_POSITION_TARGET_LOCAL_NED with the matching type_mask.
    A fixed-wing's attitude orders (Zhu 2017's formation orders) are pitch_rad, yaw_rad (the
    heading to turn to) and airspeed_mps, with no position or velocity: the link sends them as
    SET_ATTITUDE_TARGET with the speed/heading commands of the vehicle's dialect
    (gcs/link/attitude_orders.py).
    """

    position_ned_m: np.ndarray | None = None
    velocity_ned_mps: np.ndarray | None = None
    acceleration_ned_mps2: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None
    pitch_rad: float | None = None
    airspeed_mps: float | None = None
    # A quad's attitude target (Zhao 2012 ch. 6, reach_mpc): roll_rad with pitch_rad, yaw_rad and
    # the collective thrust as a fraction of the maximum, thrust_fraction in [0, 1] (MAVLink's
    # normalised thrust); the link sends it as SET_ATTITUDE_TARGET (gcs/link/attitude_orders.py).
    roll_rad: float | None = None
    thrust_fraction: float | None = None

    @property
    def is_attitude_target(self) -> bool:
        return self.roll_rad is not None and self.pitch_rad is not None

    @property
    def is_attitude_order(self) -> bool:
        return (self.pitch_rad is not None or self.airspeed_mps is not None) and (
            self.position_ned_m is None and self.velocity_ned_mps is None
        )


@dataclass(slots=True)
class PlannerStepInfo:
    """Diagnostics of one planner step (for the report and the dashboard)."""

    solve_ms: float = 0.0
    extra: dict = field(default_factory=dict)
    # The plan each vehicle flies, (T, 3) in the shared NED frame (drawn on the dashboard).
    predicted_ned_m: dict[str, np.ndarray] = field(default_factory=dict)
    # This step's fallbacks: vehicle -> "previous_plan" | "terminal_law" | "hold" | "reach_failed"
    # (reach_mpc's envelope failed: nominal bounds flown) (counted in the report).
    fallbacks: dict[str, str] = field(default_factory=dict)


FALLBACK_KINDS = ("previous_plan", "terminal_law", "hold", "reach_failed")


# ---------------------------------------------------------------------------------------------
# What a planner is built from

DEFAULT_PLANNER_LATENCY_S = 0.02


class PlannerConfig(Strict):
    """What every planner's configuration has, and what it declares about the missions it flies.

    A subclass adds `type: Literal["<name>"]` (the mission's `planner.type`), its parameters with
    the paper's defaults and checks, and `rate_hz` (a field or a property). The class variables
    say which missions it can fly; `mission_problems` adds checks that need the rest of the
    mission (vehicle ids), on plain data as gcs.mission.schema.cross_field_problems runs them.
    """

    vehicle_types: ClassVar[tuple[Literal["quad", "plane"], ...]] = ("quad",)  # what it flies
    leader_type: ClassVar[Literal["virtual", "vehicle"]] = "virtual"  # how it is led
    can_split: ClassVar[bool] = False  # split / rejoin events

    type: str  # each subclass: Literal["<name>"], the mission's planner.type
    latency_s: Annotated[float, Field(ge=0, le=1.0)] | Literal["measured"] = Field(
        DEFAULT_PLANNER_LATENCY_S,
        description="lockstep: simulated seconds from a planner step to its setpoints taking effect "
        "(a link and solve delay, the same in every run); 'measured': the step's real solve time, "
        "which makes the run depend on the machine. Wall clock: the real delay, whatever this says",
    )

    @classmethod
    def leader_problems(cls, leader: Mapping) -> Problems:
        """Problems of the mission's `leader:` section (raw mapping, of this planner's
        leader_type) for this planner: by default a vehicle leader needs a target (waypoints or
        a trajectory)."""
        if cls.leader_type == "vehicle" and not seq(leader.get("waypoints")) and not leader.get("trajectory"):
            kind = typing.get_args(cls.model_fields["type"].annotation)
            yield (
                ("leader", "waypoints"),
                f"{kind[0] if kind else cls.__name__} needs a target for the leader (or a trajectory)",
            )

    @classmethod
    def mission_problems(cls, planner: Mapping, vehicle_ids: list[str] | None) -> Problems:
        """Problems of this planner's section that need the vehicle ids: (path, message) pairs,
        paths from the mission root. `planner` is the raw mapping (it may be malformed)."""
        return iter(())

    @classmethod
    def fleet_problems(cls, planner: Mapping, leader: Mapping, vehicle_ids: list[str] | None) -> Problems:
        """Problems that need the planner section, the mission's `leader:` and the vehicle ids
        together (e.g. a directed graph every follower must be reachable in from the leader).
        Raw mappings, as for mission_problems."""
        return iter(())


@dataclass(frozen=True, slots=True)
class Limits:
    """Dynamic limits as the mission sets them; None: the vehicle model's default."""

    max_speed_mps: float | None = None
    max_tilt_rad: float | None = None
    max_yaw_rate_radps: float | None = None


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """One vehicle as the mission describes it to a planner.

    model: the parameters of the airframe it flies (vehicles.quadcopter.QuadParams of the
    mission's `airframe:` for a quad; for a plane the vehicles.fixed_wing.FixedWingParams
    envelope of its `plane_model`, vehicles.simulated_plane.plane_envelope): mass, inertia,
    thrust and speed envelope. airframe: a quad's airframe (name or file); a plane's model,
    "low_order" or "aerosonde" (the 6-DOF). home_ned_m: its home (spawn) in the shared frame.
    """

    id: str
    kind: Literal["quad", "plane"]
    airframe: str
    model: Any
    limits: Limits = Limits()
    home_ned_m: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True, slots=True)
class PlannerContext:
    """What the mission says about the fleet, handed to every planner's constructor.

    vehicles: in mission order. obstacles: every obstacle of the mission (gcs.mission.timeline.
    MissionObstacle, pop-ups included, with `appears_s`). timeline: the formation/leader
    reference as a function of mission time (gcs.mission.timeline.MissionTimeline), or None
    when a planner is driven by hand (tests). real_time: the planner races the wall clock (a
    wall-clock run): a solver may stop on a wall-time limit. Otherwise (lockstep, the batch
    simulator) the outcome must be a function of the mission and its seed, so solvers stop
    only on deterministic limits (iterations), however busy the machine.
    """

    vehicles: tuple[VehicleSpec, ...]
    obstacles: tuple[Any, ...] = ()
    timeline: Any = None
    real_time: bool = False

    @property
    def vehicle_ids(self) -> list[str]:
        return [v.id for v in self.vehicles]

    def vehicle(self, vehicle_id: str) -> VehicleSpec:
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise KeyError(f"no vehicle {vehicle_id!r} in the planner's context")

    def fleet_limits(self) -> Limits:
        """The tightest limits of the fleet, for a planner that plans for all vehicles at once."""

        def tightest(attr: str) -> float | None:
            values = [getattr(v.limits, attr) for v in self.vehicles if getattr(v.limits, attr) is not None]
            return min(values) if values else None

        return Limits(tightest("max_speed_mps"), tightest("max_tilt_rad"), tightest("max_yaw_rate_radps"))

    @classmethod
    def for_vehicles(
        cls,
        vehicle_ids,
        kind: Literal["quad", "plane"] = "quad",
        limits: Limits = Limits(),
        plane_model: Literal["low_order", "6dof"] = "low_order",
        **kw,
    ) -> PlannerContext:
        """A context of default vehicles (Hummingbird quads, or planes of `plane_model`), for a
        planner driven without a mission file (tests, benchmarks)."""
        return cls(tuple(default_vehicle(vid, kind, limits, plane_model) for vid in vehicle_ids), **kw)


def default_vehicle(
    vehicle_id: str,
    kind: Literal["quad", "plane"] = "quad",
    limits: Limits = Limits(),
    plane_model: Literal["low_order", "6dof"] = "low_order",
):
    if kind == "quad":
        from vehicles.quad_airframes import load_quad_airframe

        params = load_quad_airframe("hummingbird").params
        return VehicleSpec(vehicle_id, "quad", "hummingbird", params, limits)
    from vehicles.simulated_plane import PLANE_AIRFRAMES, plane_envelope

    return VehicleSpec(vehicle_id, "plane", PLANE_AIRFRAMES[plane_model], plane_envelope(plane_model), limits)


# ---------------------------------------------------------------------------------------------
# The planner


class Planner(ABC):
    """The interface every planner implements (template: docs/architecture.md).

    Class attributes: `Config` (its PlannerConfig subclass), `FALLBACKS` (the fallback kinds its
    steps may report, a subset of FALLBACK_KINDS). Instance attributes: `rate_hz` (how often
    step() is called), `last_info` (the last step's PlannerStepInfo).
    """

    Config: ClassVar[type[PlannerConfig]]
    FALLBACKS: ClassVar[tuple[str, ...]] = ()
    rate_hz: float
    last_info: PlannerStepInfo

    @abstractmethod
    def __init__(self, context: PlannerContext, config: PlannerConfig) -> None: ...

    def prepare(self) -> None:  # noqa: B027 (optional, with a default)
        """Set-up that takes time (solvers for every obstacle of the context), called once on the
        ground before the flight so that no set-up stalls the setpoint stream. Default: none."""

    @abstractmethod
    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        """Setpoints (shared frame) for the vehicles it flies at mission time t_s, one for every
        vehicle in `observations`. A vehicle missing from them (link lost) is left out of the
        plan; it gets no setpoint, its last one again (held), or one from its last plan
        reported as a fallback."""


__all__ = [
    "ActiveObstacle", "DEFAULT_PLANNER_LATENCY_S", "FALLBACK_KINDS", "FormationReference", "Group",
    "Limits", "Loc", "Planner", "PlannerConfig", "PlannerContext", "PlannerStepInfo",
    "SetpointCommand", "VehicleObservation", "VehicleSpec", "default_vehicle",
]  # fmt: skip
