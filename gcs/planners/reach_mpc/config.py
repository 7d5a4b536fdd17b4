"""reach_mpc's parameters: the one declaration (docs/methods/zhao2012_ch6_reach.md).

The thesis gives none of the chapter-6 MPC's rates, horizon or weights (spec "Gaps"); every
default below is a project choice unless its description names a source.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gcs.mission.fields import Positive
from gcs.planners.base import PlannerConfig


class ReachMpcConfig(PlannerConfig):
    """Zhao 2012 ch. 6: MPC over the hover-linearised quad, outputs Euler angles + thrust."""

    type: Literal["reach_mpc"]
    rate_hz: Positive = Field(10.0, description="MPC rate (project choice; ch. 5 used 5 Hz)")
    step_s: Positive = Field(0.1, description="prediction step = 1 / rate_hz (project choice)")
    horizon_steps: int = Field(15, ge=2, le=60, description="prediction horizon (project choice)")
    reachability: bool = Field(
        True,
        description="tighten the angle bounds by the reachable safe envelope (thesis 6.4.5); "
        "false: the thesis's comparison run without it",
    )
    reach_steps: int = Field(3, ge=1, le=20, description="N of the N-step reachable sets (project choice)")
    max_tilt_rad: float = Field(
        0.75, gt=0, lt=1.2, description="nominal |roll|, |pitch| command bound (project choice)"
    )
    max_speed_mps: Positive = Field(
        6.0,
        description="horizontal speed bound of the safe set (choice; the leader flies > 3 m/s)",
    )
    tilt_sum_max_rad: float = Field(
        0.9,
        gt=0,
        lt=2.0,
        description="safe set: |roll| + |pitch| <= this (the dynamic envelope "
        "where the maximum thrust still holds height; project choice)",
    )
    thrust_min_fraction: float = Field(0.1, ge=0, lt=1, description="of the maximum thrust (choice)")
    thrust_max_fraction: float = Field(0.8, gt=0, le=1, description="of the maximum thrust (choice)")
    attitude_lag_s: Positive = Field(
        0.2,
        description="first-order lag of the attitude loop in the MPC model (the nn_adaptive "
        "reference model's 8 rad/s, zeta 1, as one lag; project choice)",
    )
    pch: bool = Field(True, description="reduce the output by the vehicle's hedge (6.17)-(6.18)")
    rm_omega_radps: Positive = Field(8.0, description="nn_adaptive's reference-model bandwidth (6.18)")
    q_position: Positive = 4.0
    q_velocity: Positive = 1.0
    q_angle: float = Field(0.1, ge=0)
    r_angle: Positive = 1.0
    r_thrust: Positive = 0.05
