"""Directed information graphs shared by the planners that have one (dmpc_relative's sensing
graph, consensus's communication graph): an edge (a, b) says b receives a's information."""

from __future__ import annotations

from collections.abc import Iterable

from gcs.mission.fields import unknown_vehicle


def reached_from(root: str, edges: Iterable[tuple[str, str]]) -> set[str]:
    """The vehicles `root`'s information reaches along the directed edges [from, to] (root included)."""
    out: dict[str, list[str]] = {}
    for src, dst in edges:
        out.setdefault(src, []).append(dst)
    seen, frontier = {root}, [root]
    while frontier:
        for nxt in out.get(frontier.pop(), ()):
            if nxt not in seen:
                seen.add(nxt)
                frontier.append(nxt)
    return seen


Edge = tuple[str, str]


def edge_problems(raw_edges, vehicle_ids) -> tuple[list[tuple[tuple[int, ...], str]], list[Edge], bool]:
    """Check a mission's raw edge list [[a, b], ...] against the fleet: unknown ids, self-loops
    and repeated edges, each as (path below the list, message). Returns (problems, the usable
    edges in order, whether every edge was usable). Malformed entries (not a pair of strings)
    are left to pydantic and only make the list unusable for the graph checks that follow."""
    ids = list(vehicle_ids)
    problems: list[tuple[tuple[int, ...], str]] = []
    usable: list[Edge] = []
    seen: dict[Edge, int] = {}
    all_usable = True
    for k, edge in enumerate(raw_edges):
        if not (isinstance(edge, (list, tuple)) and len(edge) == 2 and all(isinstance(v, str) for v in edge)):
            all_usable = False
            continue
        a, b = edge
        known = True
        for end, vid in enumerate(edge):
            if vid not in ids:
                known = False
                problems.append(((k, end), unknown_vehicle(vid, ids)))
        if a == b:
            problems.append(((k,), f"a self-loop: an edge joins two vehicles, not {a} to itself"))
            all_usable = False
            continue
        if (a, b) in seen:
            problems.append(((k,), f"repeats edge {seen[(a, b)]} ({a} -> {b})"))
            continue
        seen[(a, b)] = k
        if known:
            usable.append((a, b))
        else:
            all_usable = False
    return problems, usable, all_usable
