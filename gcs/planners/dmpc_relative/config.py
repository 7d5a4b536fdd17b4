"""The dmpc_relative planner's parameters: the one declaration (the paper's values where it gives
them, section 5 of the seed; the note's project defaults where it does not).

Method note: docs/methods/dmpc_relative_sensing_2022.md section 5 (limits, units) and section 8
(the defaults chosen where the paper's values are lost: horizon, weights, gains, topology).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import Edge, NonNegative, Positive, Problems, seq
from gcs.planners.base import PlannerConfig


class DmpcRelativeConfig(PlannerConfig):
    """DMPC leader-follower formation from neighbour relative information (seed 001, 2022).

    Units (the paper prints the input bound as "12 m/s"; our reading, the method note section
    5): the input is the virtual input of the second-order error model, an acceleration, so
    |u| <= 12 m/s^2 per axis; |v| <= 20 m/s per axis; the "acceleration change" bound 10 m/s^2
    is the change of u between two successive samples (per 0.1 s step).
    """

    vehicle_types: ClassVar[tuple[Literal["plane", "quad"], ...]] = ("plane", "quad")
    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"

    type: Literal["dmpc_relative"]
    rate_hz: Positive = Field(10.0, description="1 / sampling time; the paper samples every 0.1 s")
    horizon_steps: int = Field(
        10, ge=2, le=60, description="prediction (= control) horizon N; lost in the paper, the note's Np = 10"
    )
    max_input_mps2: Positive = Field(
        12.0, description="per-axis |u| (paper: 12, printed m/s; read as m/s^2, the virtual input)"
    )
    max_velocity_mps: Positive = Field(20.0, description="per-axis |v| (paper: 20 m/s)")
    max_input_change_mps2: Positive = Field(
        10.0, description="per-axis |u(k) - u(k-1)| per step (paper: 'acceleration change' 10 m/s^2)"
    )
    position_weight: Positive = Field(
        10.0, description="Q on the position error (lost in the paper; the note's Q = diag(10, 1))"
    )
    velocity_weight: Positive = Field(4.0, description="Q on the velocity error (project choice, tuned)")
    input_weight: Positive = Field(2.0, description="R on the virtual input (project choice, tuned)")
    terminal_k1: Positive = Field(
        1.5, description="k1 of the backstepping terminal law (Theorem 1; any k1 > 0 is stable)"
    )
    terminal_k2: Positive = Field(1.5, description="k2 of the backstepping terminal law")
    sensing_graph: list[Edge] | None = Field(
        None,
        description="directed edges [from, to]: 'to' senses 'from' (paper Fig. 4, lost); null: the "
        "binary tree rooted at the leader in mission order (1 -> 2, 1 -> 3, 2 -> 4, ...)",
    )
    relative_position_noise_m: NonNegative = Field(
        0.0, description="sigma of the relative-position measurement (paper Assumption 2: none)"
    )
    relative_velocity_noise_mps: NonNegative = Field(
        0.0, description="sigma of the relative-velocity measurement (paper Assumption 2: none)"
    )
    noise_seed: int | None = Field(
        None, ge=0, description="seed of the sensing noise; null: the mission's seed"
    )
    acceleration_filter_s: NonNegative = Field(
        0.1, description="low-pass time constant of a neighbour's acceleration estimate (project choice)"
    )
    plane_min_speed_margin_mps: NonNegative = Field(
        0.5, description="a plane flies at least its minimum airspeed plus this (project choice)"
    )
    bound_recovery_mps2: Positive = Field(
        1.0, description="a velocity bound broken now must be met again at this rate (project choice)"
    )
    cost_check_rel_tol: NonNegative = Field(
        1e-3, description="the cost check counts J*(k) > J*(k-1) (1 + this) + 1e-6 as an increase"
    )

    @property
    def sample_time_s(self) -> float:
        return 1.0 / self.rate_hz

    @model_validator(mode="after")
    def _terminal_law_stable(self) -> DmpcRelativeConfig:
        from gcs.planners.dmpc_relative.model import sampled_spectral_radius

        radius = sampled_spectral_radius(self.terminal_k1, self.terminal_k2, self.sample_time_s)
        if radius >= 1.0:
            raise PydanticCustomError(
                "terminal_law",
                "terminal_k1 = {k1}, terminal_k2 = {k2}: the terminal law is unstable when sampled "
                "at rate_hz = {rate} (spectral radius {radius}); lower the gains or raise the rate",
                {"k1": self.terminal_k1, "k2": self.terminal_k2, "rate": self.rate_hz,
                 "radius": round(radius, 3)},
            )  # fmt: skip
        return self

    @classmethod
    def fleet_problems(cls, planner: Mapping, leader: Mapping, vehicle_ids: list[str] | None) -> Problems:
        """The sensing graph: known ids, no self-loops or repeats, nothing into the leader, and a
        path from the leader to every follower (naming the one without)."""
        from gcs.planners.dmpc_relative.graph import graph_problems

        edges = planner.get("sensing_graph")
        if vehicle_ids is None or not isinstance(edges, (list, tuple)):
            return
        leader_id = leader.get("vehicle") if isinstance(leader, Mapping) else None
        if not isinstance(leader_id, str) or leader_id not in vehicle_ids:
            leader_id = None  # an unknown leader is reported at leader.vehicle
        for path, message in graph_problems(seq(edges), vehicle_ids, leader_id):
            yield ("planner", "sensing_graph", *path), message
