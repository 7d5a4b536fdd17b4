"""The mmpc planner's parameters: the one declaration (defaults = Zhao 2012 section 4.6, or the
spec's proposals; docs/methods/zhao2012_mpc_ch1-4.md section 3.10 and section 8)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import NonNegative, Positive, Problems
from gcs.mission.fields import unknown_vehicle as _unknown
from gcs.planners.base import PlannerConfig
from gcs.planners.obstacle_method import ObstacleMethodFields

if TYPE_CHECKING:
    from gcs.planners.quad_model import AxisLoop


class MmpcConfig(PlannerConfig, ObstacleMethodFields):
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
    disturbance_channel: Literal["position", "command"] = Field(
        "position",
        description="where the bounded disturbance enters the tightening: 'position' (D = [I; 0]) or "
        "'command' (D = B: Zhao's bounded input disturbances, his Case 3)",
    )
    uncertainty: float = Field(0.1, ge=0, lt=1, description="model uncertainty epsilon (4.4)")
    target_weight: Positive = Field(1.0, description="Q_f")
    formation_weight: Positive = Field(1.0, description="Q_l")
    input_weight: Positive = Field(0.1, description="R")
    max_speed_mps: Positive = Field(
        5.0,
        description="per-axis speed box (section 4.6 item 8); a tighter mission limit caps it per vehicle",
    )
    d_safe_m: Positive = Field(0.5, description="inf-norm separation between neighbours (4.11)")
    d_com_m: Positive = Field(10.0, description="inf-norm communication range (4.12)")
    neighbours: int = Field(2, ge=1, le=6, description="closest neighbours each vehicle considers")
    sensor_range_m: Positive = Field(3.0, description="spatial horizon H_i for sensed obstacles")
    step_constraint: bool = Field(True, description="the spatial-horizon step constraint (4.20)")
    dims: Literal[2, 3] = 2
    model_omega_xy_radps: Positive | None = Field(
        None, description="horizontal position loop's natural frequency; null = PX4's cascade (1.31)"
    )
    model_zeta_xy: Positive | None = Field(None, description="its damping; null = PX4's (0.69)")
    model_omega_z_radps: Positive | None = Field(
        None, description="vertical position loop's natural frequency; null = PX4's cascade (2.0)"
    )
    model_zeta_z: Positive | None = Field(None, description="its damping; null = PX4's (1.0)")
    sample_point_obstacles: bool = Field(
        False, description="the thesis's sample-point-only obstacle rows (no segment guarantee; comparison)"
    )
    max_obstacles: int = Field(6, ge=0, description="obstacle polytope slots per vehicle (project choice)")
    max_avoid: int = Field(4, ge=0, description="separation slots per vehicle (project choice)")
    share_sightings: bool = Field(
        True, description="a sensed obstacle one group member has seen is known to every member"
    )
    initial_speed_tolerance_mps: float = Field(
        math.inf,
        ge=0,
        allow_inf_nan=True,
        description="how far over max_speed_mps a measured speed may be before (4.16) at t = 0 calls "
        "the solve infeasible: .inf = never (project default), 0 = the thesis's X exactly",
    )

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.slot_s

    @property
    def horizontal(self) -> AxisLoop:
        """The planner's model of the horizontal position loop (gcs.planners.quad_model)."""
        from gcs.planners.quad_model import PX4_HORIZONTAL, AxisLoop

        return AxisLoop(
            self.model_omega_xy_radps or PX4_HORIZONTAL.omega_radps, self.model_zeta_xy or PX4_HORIZONTAL.zeta
        )

    @property
    def vertical(self) -> AxisLoop:
        """The planner's model of the vertical position loop."""
        from gcs.planners.quad_model import PX4_VERTICAL, AxisLoop

        return AxisLoop(
            self.model_omega_z_radps or PX4_VERTICAL.omega_radps, self.model_zeta_z or PX4_VERTICAL.zeta
        )

    @model_validator(mode="after")
    def _timing(self) -> MmpcConfig:
        ratio = self.sample_time_s / self.slot_s
        if self.d_com_m <= self.d_safe_m:
            raise PydanticCustomError("range", "d_com_m must exceed d_safe_m", {})
        if self.obstacle_method == "miqp" and self.sample_point_obstacles:
            raise PydanticCustomError(
                "obstacle_method",
                "obstacle_method 'miqp' imposes its binaries per segment; sample_point_obstacles "
                "is a convexified variant: choose one",
                {},
            )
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
