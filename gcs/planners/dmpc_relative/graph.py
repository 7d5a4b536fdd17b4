"""The directed sensing graph of dmpc_relative: who measures whom (the paper's Figure 4 arrows).

Method note: docs/methods/dmpc_relative_sensing_2022.md section 3 (Assumption 1: followers obtain
relative information of the UAVs in their neighbourhood "according to the information flow
topology"). An edge [a, b] says that information flows from a to b: b senses a, so a is one of
b's in-neighbours. The leader follows the reference only and senses nobody. Every follower
needs a directed path from the leader (else nothing ties it to the formation).

The paper's Figure 4 is lost; the default (project choice, the note's section 8) is the binary
tree in mission order rooted at the leader: the k-th vehicle after the leader (k = 1, 2, ...)
senses vehicle (k - 1) // 2 of that order. For four UAVs: 1 -> 2, 1 -> 3, 2 -> 4.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from gcs.planners.graphs import edge_problems, reached_from

Edge = tuple[str, str]


def default_graph(vehicle_ids: Sequence[str], leader_id: str) -> list[Edge]:
    """The binary tree rooted at the leader, the other vehicles in mission order."""
    order = [leader_id, *(vid for vid in vehicle_ids if vid != leader_id)]
    return [(order[(k - 1) // 2], order[k]) for k in range(1, len(order))]


def in_neighbours(edges: Iterable[Edge], vehicle_ids: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """vehicle -> the vehicles it senses, in edge order."""
    out: dict[str, list[str]] = {vid: [] for vid in vehicle_ids}
    for a, b in edges:
        if b in out and a not in out[b]:
            out[b].append(a)
    return {vid: tuple(v) for vid, v in out.items()}


def unreachable(edges: Iterable[Edge], vehicle_ids: Sequence[str], leader_id: str) -> list[str]:
    """Vehicles with no directed path from the leader, in mission order (empty: all reached)."""
    reached = reached_from(leader_id, edges)
    return [vid for vid in vehicle_ids if vid not in reached]


def graph_problems(
    edges: Sequence, vehicle_ids: Sequence[str], leader_id: str | None
) -> list[tuple[tuple[int | str, ...], str]]:
    """(path below `sensing_graph`, message) of every problem of a raw edge list: unknown ids,
    self-loops, repeated edges, edges into the leader, followers the leader cannot reach."""
    ids = list(vehicle_ids)
    found, usable, _ = edge_problems(edges, ids)
    problems: list[tuple[tuple[int | str, ...], str]] = list(found)
    for k, edge in enumerate(edges):
        pair = isinstance(edge, (list, tuple)) and len(edge) == 2
        if pair and leader_id is not None and edge[1] == leader_id and edge[0] != leader_id:
            problems.append(
                ((k,), f"{edge[0]} -> {edge[1]}: the leader {edge[1]} follows the reference only and "
                 "senses nobody")
            )  # fmt: skip
    if leader_id is not None and leader_id in ids and not problems:
        for vid in unreachable(usable, ids, leader_id):
            problems.append(
                ((), f"no sensing path from the leader {leader_id} to {vid}: {vid} would not know "
                 "where the formation is (every follower needs one)")
            )  # fmt: skip
    return problems
