"""The mmpc planner's parameters: the one declaration (defaults = Zhao 2012 section 4.6)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import NonNegative, Positive, Problems
from gcs.mission.fields import unknown_vehicle as _unknown
from gcs.planners.base import PlannerConfig


class MmpcConfig(PlannerConfig):
    """Zhao 2012 ch. 4: multiplexed robust decentralized MPC with obstacles and splits."""

    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"
    can_split: ClassVar[bool] = True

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
    def _timing(self) -> MmpcConfig:
        ratio = self.sample_time_s / self.slot_s
        if self.d_com_m <= self.d_safe_m:
            raise PydanticCustomError("range", "d_com_m must exceed d_safe_m", {})
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise PydanticCustomError(
                "slot", "sample_time_s ({ts}) must be a whole number of slots ({slot})",
                {"ts": self.sample_time_s, "slot": self.slot_s},
            )  # fmt: skip
        return self

    @classmethod
    def mission_problems(cls, planner: Mapping, vehicle_ids: list[str] | None) -> Problems:
        ids = vehicle_ids
        schedule = planner.get("schedule")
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
