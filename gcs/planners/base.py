"""What every formation planner sees and returns.

Planners are pure computation: no sockets, no clocks, no MAVLink. The mission runner (over
MAVLink) and the batch simulator (in-process) both call `step` with the same types.
All vectors are in the mission's shared NED frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class VehicleObservation:
    """What the GCS knows of one vehicle at planning time (its own estimate, not truth)."""

    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    yaw_rad: float
    # What its onboard controller reports (gcs/fleet.py): saturated axes and the PCH hedge.
    controller_saturated_axes: int = 0
    controller_hedge_radps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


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
    leader_velocity_ned_mps: the virtual leader's velocity (zero between step waypoints).
    leader_speed_mps: the commanded speed of a vehicle leader (pair_mpc), NaN when not given.
    groups: one Group, or one per part after a split.
    """

    leader_position_ned_m: np.ndarray
    leader_yaw_rad: float
    slots_ned_m: dict[str, np.ndarray]
    leader_slot_ned_m: np.ndarray
    formation_name: str = ""
    leader_velocity_ned_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    leader_speed_mps: float = math.nan
    groups: tuple[Group, ...] = ()
    obstacles: tuple[ActiveObstacle, ...] = ()


@dataclass(frozen=True, slots=True)
class SetpointCommand:
    """One setpoint for one vehicle. None means "not commanded" for that quantity.

    The link layer turns this into SET_POSITION_TARGET_LOCAL_NED with the matching type_mask.
    """

    position_ned_m: np.ndarray | None = None
    velocity_ned_mps: np.ndarray | None = None
    acceleration_ned_mps2: np.ndarray | None = None
    yaw_rad: float | None = None
    yaw_rate_radps: float | None = None


@dataclass(slots=True)
class PlannerStepInfo:
    """Diagnostics of one planner step (for the report and the dashboard)."""

    solve_ms: float = 0.0
    extra: dict = field(default_factory=dict)
    # The plan each vehicle flies, (T, 3) in the shared NED frame (drawn on the dashboard).
    predicted_ned_m: dict[str, np.ndarray] = field(default_factory=dict)
    # This step's fallbacks: vehicle -> "previous_plan" | "terminal_law" | "hold" (counted in the report).
    fallbacks: dict[str, str] = field(default_factory=dict)


FALLBACK_KINDS = ("previous_plan", "terminal_law", "hold")


class Planner(Protocol):
    """rate_hz: how often step() is called; last_info: the last step's PlannerStepInfo.
    Optional: prepare(max_obstacles) sets up solvers before the flight (the runner calls it on
    the ground, so no set-up stalls the setpoint stream)."""

    rate_hz: float

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]: ...
