"""The hold_mpc planner's parameters: the one declaration (defaults = Zhao 2012 Table 5.1).

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2.7 (Table 5.1) and §10 (the project's choices:
Q_f, W, the uplink).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from gcs.mission.fields import NonNegative, Positive
from gcs.planners.base import PlannerConfig
from gcs.planners.obstacle_method import ObstacleMethodFields


class HoldMpcConfig(PlannerConfig, ObstacleMethodFields):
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

    @property
    def conventional(self) -> bool:
        """The conventional MPC of Table 5.4: no hold, a fixed horizon, a terminal cost."""
        return self.fixed_horizon_steps is not None

    @property
    def block_steps(self) -> int:
        """Fine steps per decision block: N, or 1 for the conventional MPC."""
        return 1 if self.conventional else int(self.hold_steps)

    @property
    def update_period_s(self) -> float:
        """Time between MPC updates: N Td (the conventional MPC re-plans every N Td too)."""
        return self.hold_steps * self.model_step_s

    @property
    def max_steps(self) -> int:
        """The longest horizon the search can ask for, in fine steps."""
        if self.fixed_horizon_steps is not None:
            return int(self.fixed_horizon_steps)
        return self.block_steps * self.max_horizon_blocks
