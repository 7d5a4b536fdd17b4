"""The consensus planner's parameters: the one declaration (Zhu 2017, where the paper gives them).

Method note: docs/methods/zhu2017_consensus.md (section 2: the laws; section 4: every value
with its source). The paper's simulation gives V_ref = 39 m/s, V_max = 47 m/s, the 0.2 s step,
gamma > 1 and c = 0.2; every gain it lost (Fig. 4's graph, a_ij, the PID gains) is our choice,
marked so in its description.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar, Literal

from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import Edge, NonNegative, Positive, Problems, Strict, num, seq
from gcs.planners.base import PlannerConfig
from gcs.planners.consensus.graph import adjacency, complete_edges, converges, spanning_tree_root
from gcs.planners.graphs import edge_problems


class DirectedGraph(Strict):
    edges: list[Edge] = Field(
        min_length=1,
        description="[from, to]: `to` receives `from`'s position and velocity (Zhu's edge e_ij from "
        "U_j to U_i); the graph must contain a directed spanning tree",
    )


class ConsensusConfig(PlannerConfig):
    """Zhu 2017: second-order consensus on the formation coordinates, path guidance as reference
    states; pitch, heading and airspeed orders for each plane's flight control."""

    vehicle_types: ClassVar[tuple[Literal["plane"], ...]] = ("plane",)
    # The report measures the formation against a vehicle (the graph's root in the shipped
    # mission); every plane is commanded by this planner, the leader as any other.
    leader_type: ClassVar[Literal["vehicle"]] = "vehicle"

    @classmethod
    def leader_problems(cls, leader: Mapping) -> Problems:
        """The predefined flight path is the leader's `trajectory: {type: route}`."""
        traj = leader.get("trajectory")
        if not isinstance(traj, Mapping) or traj.get("type") != "route":
            yield (
                ("leader", "trajectory"),
                "consensus follows a predefined flight path: give it as the leader's trajectory "
                "{type: route, ...} (gcs/mission/route.py)",
            )

    type: Literal["consensus"]
    rate_hz: Positive = Field(5.0, description="1 / the paper's operation step, 0.2 s (Zhu 2017 section 5)")
    reference_speed_mps: Positive = Field(39.0, description="V_ref (Zhu 2017 section 5)")
    graph: Literal["complete"] | DirectedGraph = Field(
        "complete",
        description='"complete" (everyone hears everyone) or {edges: [[from, to], ...]}; the paper\'s '
        "Fig. 4 is lost (ours)",
    )
    adjacency_weight_per_s2: Positive = Field(
        0.02, description="a_ij of every edge in (9) (value lost in the paper; ours)"
    )
    gamma_s: float = Field(2.0, gt=1.0, description="gamma of (9), > 1 (paper); 2 (the note's proposal)")
    # Vertical guidance (13): theta_ref = gamma_path - (kp dz + ki int dz + kd dz'), dz > 0 above.
    vertical_kp_rad_per_m: NonNegative = Field(0.004, description="k_P of (13) (ours)")
    vertical_ki_rad_per_m_s: NonNegative = Field(0.0002, description="k_I of (13) (ours)")
    vertical_kd_rad_per_mps: NonNegative = Field(0.01, description="k_D of (13) (ours)")
    # Flat guidance (15): psi_ref = psi_path - (kp dd + ki int dd + kd dd'), dd > 0 right of the path.
    lateral_kp_rad_per_m: NonNegative = Field(0.004, description="k_P of (15) (ours)")
    lateral_ki_rad_per_m_s: NonNegative = Field(0.0002, description="k_I of (15) (ours)")
    lateral_kd_rad_per_mps: NonNegative = Field(0.01, description="k_D of (15) (ours)")
    integral_zone_m: Positive = Field(
        5.0, description="the PIDs integrate only this close to the path (anti-windup, ours)"
    )
    max_intercept_rad: float = Field(
        math.radians(60.0), gt=0.0, le=math.pi / 2, description="limit of the PID's correction (ours)"
    )
    # Orders = reference state + lead x formation-keeping rate of (10)-(12) (method note 3.3).
    speed_lead_s: Positive = Field(2.0, description="1 / omega_V of the NDI speed loop (ours)")
    heading_lead_s: Positive = Field(
        0.85,
        description="the NDI's course lag, between 1 / omega_psi = 0.75 s and that + 1 / omega_phi "
        "= 0.95 s (ours: the smallest cross-track error on the 500 m turns)",
    )
    pitch_lead_s: Positive = Field(0.5, description="pitch -> flight path lag at cruise (ours)")
    min_airspeed_mps: Positive = Field(25.0, description="airspeed order floor (ours)")
    max_airspeed_mps: Positive = Field(47.0, description="airspeed order ceiling: V_max (Zhu 2017 section 5)")
    max_pitch_rad: Positive = Field(0.2, le=0.5, description="|pitch order| limit (ours)")
    error_weight_c: float = Field(0.2, gt=0.0, lt=1.0, description="c of the error measure (8) (paper)")

    @model_validator(mode="after")
    def _airspeeds(self) -> ConsensusConfig:
        if not self.min_airspeed_mps < self.reference_speed_mps < self.max_airspeed_mps:
            raise PydanticCustomError(
                "airspeeds",
                "need min_airspeed_mps < reference_speed_mps < max_airspeed_mps, got {a} / {b} / {c}",
                {"a": self.min_airspeed_mps, "b": self.reference_speed_mps, "c": self.max_airspeed_mps},
            )  # fmt: skip
        return self

    def edge_list(self, vehicle_ids: list[str]) -> list[tuple[str, str]]:
        if self.graph == "complete":
            return complete_edges(vehicle_ids)
        return [(a, b) for a, b in self.graph.edges]

    @classmethod
    def mission_problems(cls, planner: Mapping, vehicle_ids: list[str] | None) -> Problems:
        graph = planner.get("graph", "complete")
        if vehicle_ids is None or not isinstance(graph, Mapping):
            return
        problems, edges, usable = edge_problems(seq(graph.get("edges")), vehicle_ids)
        for path, message in problems:
            yield ("planner", "graph", "edges", *path), message
        if not usable or not edges:
            return
        root, missing = spanning_tree_root(vehicle_ids, edges)
        for vid in missing:
            yield (
                ("planner", "graph", "edges"),
                f"{vid} hears nothing of {root}, directly or through others: no directed path "
                f"{root} -> {vid} (Zhu 2017's consensus needs a directed spanning tree)",
            )
        if missing:
            return
        defaults = cls.model_fields
        weight = num(planner.get("adjacency_weight_per_s2", defaults["adjacency_weight_per_s2"].default))
        gamma = num(planner.get("gamma_s", defaults["gamma_s"].default))
        if weight is None or gamma is None or weight <= 0 or gamma <= 1:
            return  # pydantic reports it
        ok, worst = converges(adjacency(vehicle_ids, edges, weight), gamma)
        if not ok:
            yield (
                ("planner", "gamma_s"),
                f"the consensus (9) does not converge on this graph with gamma_s = {gamma:g}: its matrix "
                f"[[0, I], [-L, -gamma L]] has an eigenvalue with real part {worst:.3g} >= 0",
            )
