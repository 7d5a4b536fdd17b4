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

from gcs.planners.graphs import reached_from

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
    problems: list[tuple[tuple[int | str, ...], str]] = []
    usable: list[Edge] = []
    seen: dict[Edge, int] = {}
    ids = list(vehicle_ids)
    for k, edge in enumerate(edges):
        if not (isinstance(edge, (list, tuple)) and len(edge) == 2 and all(isinstance(v, str) for v in edge)):
            continue  # malformed: pydantic reports it
        a, b = edge
        known = True
        for end, vid in enumerate(edge):
            if vid not in ids:
                known = False
                problems.append(((k, end), f"unknown vehicle {vid!r}; vehicles: {', '.join(ids)}"))
        if a == b:
            problems.append(((k,), f"a self-loop: {a} cannot sense itself"))
            continue
        if (a, b) in seen:
            problems.append(((k,), f"repeats edge {seen[(a, b)]} ({a} -> {b})"))
            continue
        seen[(a, b)] = k
        if leader_id is not None and b == leader_id:
            problems.append(
                ((k,), f"{a} -> {b}: the leader {b} follows the reference only and senses nobody")
            )
        if known:
            usable.append((a, b))
    if leader_id is not None and leader_id in ids and not problems:
        for vid in unreachable(usable, ids, leader_id):
            problems.append(
                ((), f"no sensing path from the leader {leader_id} to {vid}: {vid} would not know "
                 "where the formation is (every follower needs one)")
            )  # fmt: skip
    return problems
