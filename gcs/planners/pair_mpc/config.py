"""The pair_mpc planner's parameters: the one declaration (defaults = Zhao 2012 section 3.2.5)."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import Positive
from gcs.planners.base import PlannerConfig


class PairMpcConfig(PlannerConfig):
    """Zhao 2012 ch. 3: each wingman's pair MPC on its leader (speed/heading of a fixed-wing)."""

    vehicle_type: ClassVar[Literal["plane"]] = "plane"
    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"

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
    def _horizons(self) -> PairMpcConfig:
        if self.control_horizon_steps > self.horizon_steps:
            raise PydanticCustomError(
                "horizon", "control_horizon_steps ({nu}) must not exceed horizon_steps ({n})",
                {"nu": self.control_horizon_steps, "n": self.horizon_steps},
            )  # fmt: skip
        return self
