"""Directed information graphs shared by the planners that have one (dmpc_relative's sensing
graph, consensus's communication graph): an edge (a, b) says b receives a's information."""

from __future__ import annotations

from collections.abc import Iterable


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
