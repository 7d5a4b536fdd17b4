"""The potential_field planner's parameters: the one declaration (defaults = Liao 2014 (25))."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag

from gcs.mission.fields import Edge, Negative, NonNegative, Positive, Problems, Strict, num, union_tag
from gcs.mission.fields import unknown_vehicle as _unknown
from gcs.planners.base import PlannerConfig
from gcs.planners.graphs import edge_problems


class EdgeList(Strict):
    edges: list[Edge]


GRAPH_TAGS = (union_tag("graph:complete"), union_tag("graph:edges"))


def _graph_tag(value: Any) -> str | None:
    if isinstance(value, str):
        return GRAPH_TAGS[0]
    if isinstance(value, (Mapping, EdgeList)):
        return GRAPH_TAGS[1]
    return None


Graph = Annotated[
    Annotated[Literal["complete"], Tag(GRAPH_TAGS[0])] | Annotated[EdgeList, Tag(GRAPH_TAGS[1])],
    Discriminator(
        _graph_tag,
        custom_error_type="graph_type",
        custom_error_message='graph must be "complete" or {edges: [[id, id], ...]}',
    ),
]


class PotentialFieldConfig(PlannerConfig):
    """Liao 2014 potential field + consensus; defaults are the paper's gains (25)."""

    type: Literal["potential_field"]
    rate_hz: Positive = 10.0
    k_f: Negative = -0.1
    k_v: Negative = -0.35
    k_psi: Negative = -0.5
    eps_a: float = Field(0.1, gt=0, lt=1)
    rho_a_m: Positive = 4.5
    r_a_m: Positive = 5.0
    graph: Graph = "complete"
    leader_access: dict[str, NonNegative] | None = Field(
        None, description="c_i per vehicle; omitted: all 1.0; vehicles not listed get 0"
    )

    def edge_list(self, vehicle_ids: list[str]) -> list[tuple[str, str]]:
        """Undirected edges, with "complete" expanded over `vehicle_ids`."""
        if self.graph == "complete":
            return [(a, b) for k, a in enumerate(vehicle_ids) for b in vehicle_ids[k + 1 :]]
        return list(self.graph.edges)

    def leader_weights(self, vehicle_ids: list[str]) -> dict[str, float]:
        if self.leader_access is None:
            return dict.fromkeys(vehicle_ids, 1.0)
        return {vid: float(self.leader_access.get(vid, 0.0)) for vid in vehicle_ids}

    @classmethod
    def mission_problems(cls, planner: Mapping, vehicle_ids: list[str] | None) -> Problems:
        ids = vehicle_ids
        defaults = cls.model_fields
        rho_a_m = num(planner.get("rho_a_m", defaults["rho_a_m"].default))
        r_a_m = num(planner.get("r_a_m", defaults["r_a_m"].default))
        if rho_a_m is not None and r_a_m is not None and r_a_m <= rho_a_m:
            yield ("planner", "r_a_m"), f"must be greater than rho_a_m ({r_a_m:g} <= {rho_a_m:g}; Liao (11))"
        graph = planner.get("graph", "complete")
        if ids is not None and isinstance(graph, Mapping) and isinstance(graph.get("edges"), (list, tuple)):
            problems, edges, usable = edge_problems(graph["edges"], ids)
            for path, message in problems:
                yield ("planner", "graph", "edges", *path), message
            cut = _disconnected_part(ids, edges) if usable else []
            if cut:
                yield (
                    ("planner", "graph", "edges"),
                    f"the communication graph is not connected: {', '.join(cut)} cannot reach {ids[0]} "
                    "(Liao Assumption 1)",
                )
        access = planner.get("leader_access")
        if isinstance(access, Mapping):
            if ids is not None:
                for vid in access:
                    if vid not in ids:
                        yield ("planner", "leader_access", vid), _unknown(vid, ids)
            weights = [num(c) for c in access.values()]
            known = [c for c in weights if c is not None]
            if len(known) == len(weights) and sum(known) <= 0:
                yield (
                    ("planner", "leader_access"),
                    "nobody hears the leader: the sum of c_i must be > 0 (Liao (13))",
                )


def _disconnected_part(ids: list[str], edges: list[tuple[str, str]]) -> list[str]:
    """Vehicles not reachable from the first one (empty when the graph is connected)."""
    reached, frontier = {ids[0]}, [ids[0]]
    while frontier:
        here = frontier.pop()
        for a, b in edges:
            for u, w in ((a, b), (b, a)):
                if u == here and w not in reached:
                    reached.add(w)
                    frontier.append(w)
    return [vid for vid in ids if vid not in reached]
