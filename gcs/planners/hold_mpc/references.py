"""What hold_mpc's QP tracks and keeps out of: the slot's path and the obstacle rows of an update.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2.5 (the leader's prediction), §10.6 (the
obstacles): the slot moves with the leader at constant velocity; where it passes through an
obstacle it is pushed out through one face (the follower waits beside it); the obstacle rows
are the faces of gcs.planners.obstacle_constraints.segment_halfspaces along a reference path
that goes round each obstacle (gcs.obstacles.route_around, detour).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.obstacles import Prism, detour, resample_polyline, route_around
from gcs.planners.hold_mpc.model import NX, POS, VEL
from gcs.planners.hold_mpc.plan import Plan
from gcs.planners.obstacle_constraints import segment_halfspaces

Halfspaces = tuple[np.ndarray, np.ndarray]  # (a, b): inside iff all(a x < b)
# (G (T, 3), h (T,), per-axis position margins (T+1, 3)): one obstacle's rows of a QP.
ObstacleFaces = tuple[np.ndarray, np.ndarray, np.ndarray]

OBSTACLE_ACTIVE_WITHIN_M = 2.0  # rows of segments farther outside their face are switched off
DETOUR_CLEARANCE_M = 0.05


def slot_references(t_steps: int, step_s: float, leader_pos, leader_vel, offset) -> np.ndarray:
    """(T+1, 12): x_l + D at every fine step, constant leader velocity, zero attitude."""
    ts = np.arange(t_steps + 1) * step_s
    refs = np.zeros((t_steps + 1, NX))
    refs[:, POS] = np.asarray(leader_pos) + np.asarray(offset) + ts[:, None] * np.asarray(leader_vel)
    refs[:, VEL] = leader_vel
    return refs


def safe_references(
    refs: np.ndarray, obstacles: Sequence[Halfspaces], target_position_m: float, step_s: float
) -> np.ndarray:
    """The slot path pushed out of every (inflated) obstacle through one face, far enough that
    the whole target box Q_f around it is outside: where the slot itself passes through an
    obstacle, the follower waits beside it instead of facing an unreachable target set."""
    if not obstacles:
        return refs
    clearance = target_position_m + DETOUR_CLEARANCE_M
    out = refs.copy()
    for a, b in obstacles:
        out[:, POS] = detour(out[:, POS], a, b, clearance)
    if len(out) > 1 and not np.array_equal(out[:, POS], refs[:, POS]):
        # The detoured path's own velocity (zero into the face where it waits): a target
        # set that still asked for the leader's velocity there could not be stopped from.
        out[:, VEL] = np.gradient(out[:, POS], step_s, axis=0)
    return out


def reference_path(
    plan: Plan | None, x0: np.ndarray, refs: np.ndarray, t0_s: float, step_s: float, prisms: Sequence[Prism]
) -> np.ndarray:
    """The previous plan shifted to start now (first point = current position); after its end
    (or without one) the slot's own (obstacle-safe) path, offset by where the previous plan
    ended and the offset fading out linearly by the end of the horizon; where that goes through
    an obstacle, the shortest way round it."""
    t_steps = len(refs) - 1
    path = np.empty((t_steps + 1, 3))
    ts = t0_s + np.arange(t_steps + 1) * step_s
    if plan is not None and plan.end_s > t0_s:
        for k, t in enumerate(ts):
            path[k] = plan.state_at(t)[POS] if t <= plan.end_s else np.nan
    else:
        path[:] = np.nan
    path[0] = x0[POS]
    known = np.nonzero(np.all(np.isfinite(path), axis=1))[0]
    last = int(known[-1])
    if last < t_steps:
        f = (np.arange(last, t_steps + 1) - last) / max(t_steps - last, 1)
        gap = path[last] - refs[last, POS]
        path[last:] = refs[last:, POS] + (1.0 - f)[:, None] * gap
        for prism in prisms:
            grown = prism.inflated(DETOUR_CLEARANCE_M)
            if any(
                grown.segment_intersects(p, q) for p, q in zip(path[last:-1], path[last + 1 :], strict=True)
            ):
                # Through the obstacle: go round it instead, on the shorter side.
                route = route_around(path[last], refs[-1, POS], prism, DETOUR_CLEARANCE_M)
                path[last:] = resample_polyline(route, f)
    return path


def obstacle_rows(
    x0: np.ndarray, path: np.ndarray, obstacles: Sequence[Halfspaces], position_margins: np.ndarray
) -> list[ObstacleFaces]:
    """One face per segment of `path` for every obstacle, imposed on both predicted end points so
    the whole straight segment between fine steps misses it."""
    out = []
    for a, b in obstacles:
        # Inside the margin zone (the tracking error pushed it in): shrink the obstacle for this
        # solve just enough that the current position is outside its nearest face again.
        depth = float(np.max(a @ x0[POS] - b))
        if depth < 0.0:
            b = b + depth - DETOUR_CLEARANCE_M
        path = detour(path, a, b, DETOUR_CLEARANCE_M)
        g, h = segment_halfspaces(a, b, path, active_within_m=OBSTACLE_ACTIVE_WITHIN_M)
        out.append((g, h, position_margins))
    return out
