"""The pair_mpc planner's parameters: the one declaration (defaults = Zhao 2012 section 3.2.5).

Method note: docs/methods/zhao2012_mpc_ch1-4.md section 2.9 (the numbers) and its implementation
notes (why lambda = 0.5, why the terminal constraint is off by default).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import Positive, Problems, seq
from gcs.planners.base import PlannerConfig


class PairMpcConfig(PlannerConfig):
    """Zhao 2012 ch. 3: each wingman's pair MPC on its leader (speed/heading of a fixed-wing).

    The defaults are the thesis's section 3.2.5 case: tau_v 5 s, tau_psi 0.75 s, Ts 0.2 s, Nu 3,
    N2 20, |dV_c| <= 0.2 m/s and |dpsi_c| <= 0.07 rad per sample, x_min = y_min = 1 m. lambda is
    not given by the thesis (spec 2.7 GAP): 0.5, inside the proposed 0.1-1 range.

    pair_mpc flies planes: the mission's multicopter `limits:` (speed, tilt, yaw rate) do not
    apply to it. The plane's speed envelope is min_speed_mps / max_speed_mps here (None: no
    bound, as in the thesis); the airframe model in the planner's context
    (vehicles.fixed_wing.FixedWingParams, with its own airspeed envelope and time constants) is
    not read, since the thesis's cases fly at 2 m/s, below any real plane's envelope, and a
    mission sets the time constants it measured on its plane (mission_files/zhao_ch3_heading_step.yaml).
    """

    vehicle_types: ClassVar[tuple[Literal["plane"], ...]] = ("plane",)
    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"

    @classmethod
    def leader_problems(cls, leader: Mapping) -> Problems:
        """The leader flies on heading and speed commands (its waypoints are not used)."""
        if not seq(leader.get("heading")):
            yield ("leader", "heading"), "pair_mpc needs the leader's heading commands"
        if leader.get("speed_mps") is None:
            yield ("leader", "speed_mps"), "pair_mpc needs the leader's commanded speed"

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
    max_speed_mps: Positive | None = Field(None, description="the plane's speed envelope: V_Wc <= this")
    min_speed_mps: Positive | None = Field(None, description="the plane's speed envelope: V_Wc >= this")

    @property
    def sample_time_s(self) -> float:
        """Ts = 1 / rate_hz: the MPC's sample time is the planner's step period."""
        return 1.0 / self.rate_hz

    @model_validator(mode="after")
    def _horizons(self) -> PairMpcConfig:
        if self.control_horizon_steps > self.horizon_steps:
            raise PydanticCustomError(
                "horizon", "control_horizon_steps ({nu}) must not exceed horizon_steps ({n})",
                {"nu": self.control_horizon_steps, "n": self.horizon_steps},
            )  # fmt: skip
        return self

    @model_validator(mode="after")
    def _speed_envelope(self) -> PairMpcConfig:
        lo, hi = self.min_speed_mps, self.max_speed_mps
        if lo is not None and hi is not None and lo > hi:
            raise PydanticCustomError(
                "speed_envelope", "min_speed_mps ({lo}) must not exceed max_speed_mps ({hi})",
                {"lo": lo, "hi": hi},
            )  # fmt: skip
        return self
