"""The central_mpc planner's parameters: the one declaration.

The mission-facing fields (rate, horizon, weights, d_safe) default to Zhao 2012 §4.6's values;
the rest are this project's choices for the convexified QP and its robustness on the real quads
(docs/methods/zhao2012_mpc_ch1-4.md, "Implementation notes: how central_mpc got here").
"""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import NonNegative, Positive
from gcs.planners.base import PlannerConfig
from gcs.planners.obstacle_method import ObstacleMethodFields


class CentralMpcConfig(PlannerConfig, ObstacleMethodFields):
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
    max_obstacles: int = Field(
        4, ge=0, description="obstacles with rows in the QP (the nearest to the fleet; the rest are dropped)"
    )
    constraint_margin_m: NonNegative = Field(
        0.05, description="every convexified row is tightened by this much (chord error, solver tolerance)"
    )
    pair_range_m: NonNegative | None = Field(
        None,
        description="pairs farther apart than d_safe + this along the whole reference get no rows "
        "(checked after the solve); null: 2 max_speed_mps sample_time_s",
    )
    time_limit_s: Positive = Field(
        0.15,
        description="OSQP's time limit per solve (a step is 0.2 s); applied on the wall clock only: in "
        "lockstep and the batch simulator a solve stops on its iteration cap, so the run repeats",
    )
    terminal_rest: bool = Field(
        True, description="terminal constraint v_N = the reference velocity (rest for a fixed target)"
    )
    disturbance: tuple[NonNegative, NonNegative] = Field(
        (0.05, 0.12),
        description="bound of the one-step prediction error per axis (position m, velocity m/s) the "
        "rows are tightened for",
    )
    accel_rows: Literal["step", "instant"] = Field(
        "step",
        description="the acceleration bound as the velocity change per step ('step') or as the position "
        "loop's command at each step start ('instant')",
    )
    accel_fraction: float = Field(
        0.4,
        gt=0,
        le=1,
        description="horizontal acceleration bound per axis, as a fraction of g tan(max tilt)",
    )
    model_delay_s: tuple[NonNegative, NonNegative] = Field(
        (0.13, 0.03),
        description="effective input delay of the real position loop (horizontal, vertical), each "
        "less than sample_time_s",
    )

    @property
    def pair_range(self) -> float:
        """pair_range_m, or its default 2 max_speed sample_time (two vehicles closing head-on at
        full speed for one step)."""
        if self.pair_range_m is not None:
            return float(self.pair_range_m)
        return 2.0 * self.max_speed_mps * self.sample_time_s

    @model_validator(mode="after")
    def _obstacle_method(self) -> CentralMpcConfig:
        if self.obstacle_method == "miqp":
            raise PydanticCustomError(
                "obstacle_method",
                "obstacle_method 'miqp' is not implemented for central_mpc yet (mmpc and hold_mpc have it): "
                "use 'convexified'",
                {},
            )
        return self

    @model_validator(mode="after")
    def _delays_within_a_sample(self) -> CentralMpcConfig:
        if not all(delay < self.sample_time_s for delay in self.model_delay_s):
            raise PydanticCustomError(
                "delay",
                "model_delay_s must be 2 numbers in [0, sample_time_s), got {delays}",
                {"delays": list(self.model_delay_s)},
            )
        return self
