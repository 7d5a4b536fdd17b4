"""Obstacle and separation constraints of the MPC planners, convexified per solve.

Zhao 2012 §4.5 keeps a predicted point out of a convex obstacle {x : a_j.x < b_j for all j}
with one binary per face (a_j.x >= b_j for at least one j), a mixed-integer problem, and only
at the sample points, so a narrow obstacle can slip between two samples (his Fig. 4.4). No
mixed-integer QP solver ships with this project (OSQP is a QP solver; HiGHS in SciPy does MILP,
not MIQP), so every MPC here fixes the binaries before the solve instead, from a reference path
(the previous plan shifted one step, first point = the current position):

- for each segment t (path[t] -> path[t+1]) we pick the face j that both end points are most
  clearly outside of (max over j of min(a_j.path[t] - b_j, a_j.path[t+1] - b_j)); for t = 0 only
  faces the current position is outside of are eligible, since that point cannot move;
- the QP then demands a_j.x_t >= b_j AND a_j.x_{t+1} >= b_j for the predicted points.

Both ends of the straight segment x_t -> x_{t+1} then lie in one closed half-space that misses
the obstacle's interior, and a half-space is convex, so the WHOLE segment misses it: unlike the
sample-point binaries, the guarantee holds between samples too (this answers Fig. 4.4 for large
obstacles as well; the thesis's step constraint (4.20) stays for sensed pop-ups). The price is
optimality, not safety: the QP cannot switch the face it passes on within one solve, only at the
next one (every step re-picks from the new plan), which is the usual sequential-convexification
trade. A current position already inside the obstacle has no eligible face: the least violated
one is returned and the QP is infeasible, which the planner must treat as a solver failure.

The same idea keeps two vehicles apart in Zhao's inf-norm (4.11): per step the axis and sign of
the largest relative coordinate, imposed at both ends of the step, so the relative segment
(linear when both move linearly) keeps |p_i - p_j|_inf >= d_safe throughout.
"""

from __future__ import annotations

import numpy as np


def segment_halfspaces(
    a: np.ndarray, b: np.ndarray, path: np.ndarray, active_within_m: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """One face per segment of `path` (T+1 points): rows G (T, d), h (T,) meaning G[t].x >= h[t]
    for both predicted points x_t and x_{t+1}. A row is NaN when that segment stays farther than
    `active_within_m` outside its face (no constraint needed there: switch the row off).

    a, b: the obstacle's H-form (already inflated), inside iff all(a @ x < b); rows are expected
    to be unit normals (gcs.obstacles gives them so), so margins are distances in metres.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != a.shape[1] or len(path) < 2:
        raise ValueError(f"path must be (T+1, {a.shape[1]}) with T >= 1, got {path.shape}")
    margins = path @ a.T - b  # (T+1, faces): > 0 outside that face
    both = np.minimum(margins[:-1], margins[1:])  # (T, faces)
    # The first point is the current position: only faces it is already outside of will do.
    first = both[0].copy()
    first[margins[0] < 0.0] = -np.inf
    both[0] = first if np.isfinite(first).any() else margins[0]
    best = np.argmax(both, axis=1)
    g = a[best].copy()
    h = b[best].copy()
    chosen = both[np.arange(len(best)), best]
    far = chosen > active_within_m
    g[far] = np.nan
    h[far] = np.nan
    return g, h


def pair_separation_rows(rel_path: np.ndarray, d_safe_m: float) -> tuple[np.ndarray, np.ndarray]:
    """For the relative path p_i - p_j (T+1 points): rows G (T, d), h (T,) meaning
    G[t].(p_i - p_j) >= h[t] at both ends of step t (h = d_safe_m). G[t] is +/- a unit axis:
    the axis and side on which the two are farthest apart over that step."""
    rel = np.asarray(rel_path, dtype=float)
    if rel.ndim != 2 or len(rel) < 2:
        raise ValueError(f"rel_path must be (T+1, d) with T >= 1, got {rel.shape}")
    d = rel.shape[1]
    signed = np.concatenate([rel, -rel], axis=1)  # columns: +axis..., -axis...
    both = np.minimum(signed[:-1], signed[1:])
    best = np.argmax(both, axis=1)
    g = np.zeros((len(best), d))
    g[np.arange(len(best)), best % d] = np.where(best < d, 1.0, -1.0)
    return g, np.full(len(best), float(d_safe_m))
