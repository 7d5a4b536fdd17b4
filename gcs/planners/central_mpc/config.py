"""The central_mpc planner's parameters: the one declaration."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

from gcs.mission.fields import Positive
from gcs.planners.base import PlannerConfig


class CentralMpcConfig(PlannerConfig):
    """A centralized formation MPC over the stacked fleet (the baseline Zhao decentralizes)."""

    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"
    can_split: ClassVar[bool] = True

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
