"""central_mpc's constraint rows, rewritten every step: the velocity and acceleration box, the
terminal velocity, and the convexified pair-separation and obstacle rows
(docs/methods/zhao2012_mpc_ch1-4.md §3.2 (4.5), §3.5 (4.11), §3.8.2).

- Box (project choices, spec [RECON, low-medium]): per-axis speed at 98 % of the limit (the
  smooth response overshoots the sampled box by ~1 % between samples), acceleration as the
  velocity change per step (or the loop's command, accel_rows "instant"); terminal v_N = v^e
  (rest for a fixed target): a plan that ends at rest stays feasible when shifted.
- Convexification (gcs.planners.obstacle_constraints: a row at both ends of a straight step
  holds along the whole step), from the candidate path (gcs.planners.central_mpc.model):
  pairs: one FIXED row p_i[a] - p_j[a] in [l, u] per pair, point and axis, only the bounds
  change (never a refactor); a side at step 0 only if the current relative position keeps it;
  pairs farther than d_safe + pair_range along the whole path get none (checked after the solve).
  Obstacles: two rows per step (the face of step t on x_t and x_{t+1}) for the max_obstacles
  nearest, relaxed where the candidate is farther outside than the fleet can move in the
  horizon; a vehicle only inside the inflation is let out by x_2 (extra["recovering"]).
- Every row is tightened by constraint_margin_m and the robust error reach (model.margin; pairs
  twice that, faces |a|_1 times it); the measured point's own row is not.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs.obstacles import detour_direction, in_inflation_only, relative_steps_enter_box
from gcs.planners.base import FormationReference
from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.central_mpc.deadlocks import UNBLOCK_M
from gcs.planners.central_mpc.fleet_qp import FREE, FleetQp
from gcs.planners.central_mpc.layout import QpLayout
from gcs.planners.central_mpc.model import FleetModel
from gcs.planners.obstacle_constraints import pair_separation_rows, segment_halfspaces

# The box holds at the samples; the smooth response between them overshoots it by ~1 %, so the
# plan keeps 2 % below the limit.
VELOCITY_FRACTION = 0.98
# A candidate segment farther outside its face than this factor times the fleet's reach in the
# horizon (2 sqrt(d) max_speed N dt) gets no obstacle row.
OBSTACLE_REACH_FACTOR = 1.2

PairSides = dict[int, tuple[int, float]]  # pair index -> (axis, sign) of its last step


# ---------------------------------------------------------------------------------------------
# box and terminal rows


def set_initial_state(qp: FleetQp, x0: np.ndarray) -> None:
    nx = qp.layout.nx
    qp.l[:nx] = qp.u[:nx] = x0


def set_box_rows(
    qp: FleetQp, model: FleetModel, flown_mask: np.ndarray, v_ref: np.ndarray, terminal_rest: bool
) -> None:
    """The velocity box at t = 1..N, the acceleration rows, and v_N = v^e; none for a vehicle
    not flown this step."""
    layout, l, u = qp.layout, qp.l, qp.u
    m, d, n_h = layout.vehicles, layout.dims, layout.horizon
    fixed = np.repeat(flown_mask, d)
    v_lo = np.where(fixed, VELOCITY_FRACTION * model.v_lo.ravel(), -FREE)
    v_hi = np.where(fixed, VELOCITY_FRACTION * model.v_hi.ravel(), FREE)
    r_v = layout.velocity_row0
    l[r_v : r_v + n_h * m * d] = np.tile(v_lo, n_h)
    u[r_v : r_v + n_h * m * d] = np.tile(v_hi, n_h)
    r_a = layout.acceleration_row0
    a_box = np.where(fixed, np.tile(model.a_max, m), FREE)
    l[r_a : r_a + n_h * m * d] = -np.tile(a_box, n_h)
    u[r_a : r_a + n_h * m * d] = np.tile(a_box, n_h)
    if terminal_rest:  # x_N moves with the reference: v_N = v^e_N (rest for a fixed target)
        v_end = np.clip(v_ref.ravel(), v_lo, v_hi)
        r_end = r_v + (n_h - 1) * m * d
        l[r_end : r_end + m * d] = np.where(fixed, v_end, v_lo)
        u[r_end : r_end + m * d] = np.where(fixed, v_end, v_hi)


# ---------------------------------------------------------------------------------------------
# pair separation rows


def pair_indices(layout: QpLayout) -> tuple[np.ndarray, np.ndarray]:
    """The first and the second vehicle of every pair, as index arrays."""
    return (
        np.array([p[0] for p in layout.pairs], dtype=int),
        np.array([p[1] for p in layout.pairs], dtype=int),
    )


def pair_min_separation(pos: np.ndarray, pairs: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """min over the path pos (T+1, M, d) of |p_i - p_j|_inf, per pair."""
    i, j = pairs
    rel = pos[:, i, :] - pos[:, j, :]
    return np.abs(rel).max(axis=2).min(axis=0)


def pairs_violated(
    pos: np.ndarray, pairs: tuple[np.ndarray, np.ndarray], dist: float, from_step: int = 0
) -> np.ndarray:
    """Per pair: does a straight step (from from_step on) of the relative path enter the open
    box |r|_inf < dist?"""
    i, j = pairs
    return relative_steps_enter_box(pos[:, i, :] - pos[:, j, :], dist, from_step)


def free_pair_rows(qp: FleetQp) -> None:
    layout = qp.layout
    qp.l[layout.pair_row0 : layout.obstacle_row0] = -FREE
    qp.u[layout.pair_row0 : layout.obstacle_row0] = FREE


def set_pair_bounds(
    qp: FleetQp, config: CentralMpcConfig, margin: np.ndarray, pos: np.ndarray, near: np.ndarray
) -> PairSides:
    """Bounds of the fixed pair rows of the pairs `near` from the reference path pos (N+1, M, d);
    returns each one's (axis, sign) at the last step. At a point where the steps before and after
    it ask for opposite sides of one axis the earlier step's side is kept."""
    layout = qp.layout
    n_h, d = layout.horizon, layout.dims
    npairs = len(layout.pairs)
    r0 = layout.pair_row0
    lo = qp.l[r0 : r0 + npairs * n_h * d].reshape(npairs, n_h, d)  # views: written in place
    hi = qp.u[r0 : r0 + npairs * n_h * d].reshape(npairs, n_h, d)
    d_row = config.d_safe_m + config.constraint_margin_m
    d_tight = d_row + 2.0 * margin[1:]  # (N, d): row t is point t + 1; both vehicles err
    sides: PairSides = {}
    for k in np.nonzero(near)[0]:
        i, j = layout.pairs[k]
        rel = pos[:, i, :] - pos[:, j, :]
        g, _ = pair_separation_rows(rel, d_row)
        axis = np.argmax(np.abs(g), axis=1)
        sign = g[np.arange(n_h), axis]
        # step 0: only a side the current relative position already keeps (the shared helper
        # does not restrict step 0, so it is re-picked here)
        now = np.concatenate([rel[0], -rel[0]])
        ok = now >= config.d_safe_m
        if ok.any() and not ok[axis[0] + (0 if sign[0] > 0 else d)]:
            nxt = np.concatenate([rel[1], -rel[1]])
            score = np.where(ok, np.minimum(now, nxt), -np.inf)
            best = int(np.argmax(score))
            axis[0], sign[0] = best % d, (1.0 if best < d else -1.0)
        sides[int(k)] = (int(axis[-1]), float(sign[-1]))
        # end of step t -> point t+1 (row index t); start of step t >= 1 -> point t (row t-1)
        pts = [(np.arange(n_h), axis, sign)]
        if n_h > 1:
            a_s, s_s = axis[1:], sign[1:]
            clash = (a_s == axis[:-1]) & (s_s != sign[:-1])
            keep = ~clash
            pts.append((np.arange(n_h - 1)[keep], a_s[keep], s_s[keep]))
        for rows_t, ax, sg in pts:
            plus = sg > 0
            lo[k, rows_t[plus], ax[plus]] = d_tight[rows_t[plus], ax[plus]]
            hi[k, rows_t[~plus], ax[~plus]] = -d_tight[rows_t[~plus], ax[~plus]]
    return sides


# ---------------------------------------------------------------------------------------------
# obstacle rows

# (horizontal distance to the fleet, id, inflated shape, shape): an obstacle as the rows see it
ObstacleEntry = tuple[float, str, Any, Any]


def nearest_obstacles(
    reference: FormationReference, pos0: np.ndarray, flown: list[int], max_obstacles: int
) -> list[ObstacleEntry]:
    """The reference's obstacles, inflated by their margin_m, nearest to the fleet first
    (pos0 (M, d): where the vehicles are; only sorted when there are more than max_obstacles)."""
    shapes = []
    obstacles = tuple(getattr(reference, "obstacles", ()) or ())
    for ob in obstacles:
        try:
            shape = ob.shape.inflated(float(ob.margin_m))
        except (AttributeError, TypeError, ValueError):
            continue
        dist = 0.0
        if len(obstacles) > max_obstacles:  # only then is "nearest" needed
            dist = min(shape.horizontal_distance_m(np.r_[pos0[k, :2], 0.0]) for k in flown)
        shapes.append((dist, ob.id, shape, ob.shape))
    shapes.sort(key=lambda e: e[0])
    return shapes


def set_obstacle_rows(
    qp: FleetQp,
    config: CentralMpcConfig,
    model: FleetModel,
    vehicle_ids: list[str],
    reference: FormationReference,
    pos: np.ndarray,
    flown: list[int],
    goals: np.ndarray,
    origin: np.ndarray,
) -> tuple[dict, np.ndarray]:
    """Rows of the obstacles nearest the fleet from the reference path pos (N+1, M, d); pos and
    goals (M, d) are relative to origin. Returns the step's diagnostics and, per vehicle, the
    sum of the detour directions of the faces it is pressed against (M, d)."""
    layout = qp.layout
    m, d = layout.vehicles, layout.dims
    shapes = nearest_obstacles(reference, pos[0] + origin, flown, config.max_obstacles)
    used = shapes[: config.max_obstacles]
    r0 = layout.obstacle_row0
    nrow = layout.obstacle_rows_per_slot
    qp.l[r0 : r0 + config.max_obstacles * nrow] = -FREE
    qp.u[r0 : r0 + config.max_obstacles * nrow] = FREE
    ax_new = qp.a_values.copy()
    reach = OBSTACLE_REACH_FACTOR * 2.0 * math.sqrt(d) * float(model.vmax.max()) * layout.horizon
    reach *= config.sample_time_s
    detours = np.zeros((m, d))
    recovering = []
    for slot, (_, ob_id, shape, raw) in enumerate(used):
        a, b = shape.halfspaces() if d == 3 else shape.halfspaces_2d()
        b = b - a @ origin
        footprint = (shape if hasattr(shape, "vertices_ne_m") else shape.as_prism()).footprint_ne_m()
        footprint = footprint - origin[:2]
        for i in flown:
            g, h = segment_halfspaces(a, b, pos[:, i, :], active_within_m=reach)
            push = detour_direction(
                a,
                b,
                g,
                footprint,
                pos[:, i, :],
                goals[i],
                config.constraint_margin_m,
                model.margin[1:],
                UNBLOCK_M,
            )
            if push is not None:
                detours[i] += push
            inside_margin = in_inflation_only(shape, raw, pos[0, i] + origin)
            _write_face_rows(qp, ax_new, config, model, slot, i, g, h, inside_margin)
            if inside_margin:
                recovering.append(f"{vehicle_ids[i]}:{ob_id}")
    changed = qp.set_a_values(ax_new)
    info = {
        "recovering": recovering,
        "detours": int(np.count_nonzero(np.any(detours != 0.0, axis=1))),
        "obstacles_used": [e[1] for e in used],
        "obstacles_dropped": len(shapes) - len(used),
        "constraints_changed": changed,
    }
    return info, detours


def _write_face_rows(
    qp: FleetQp,
    ax_new: np.ndarray,
    config: CentralMpcConfig,
    model: FleetModel,
    slot: int,
    i: int,
    g: np.ndarray,
    h: np.ndarray,
    inside_margin: bool,
) -> None:
    """Vehicle i's rows of one obstacle slot: coefficients g (N, d) into ax_new, bounds h (N,)
    tightened. Inside the inflation but not the obstacle (a tracking error): out by x_2 instead
    of failing (x_0 and x_1 rows off); inside the obstacle itself the x_0 row stays and the QP
    is infeasible (contract)."""
    n_h = qp.layout.horizon
    on = np.isfinite(h)
    idx = qp.obstacle_data_index[slot, i]  # (N, 2, d)
    ax_new[idx[on]] = np.repeat(g[on][:, None, :], 2, axis=1)
    lrow = np.repeat(h + config.constraint_margin_m, 2).reshape(n_h, 2)
    ga = np.abs(np.nan_to_num(g))  # |a|_1-weighted reach of the error at each point
    margin = model.margin
    lrow += np.stack([(ga * margin[:-1]).sum(1), (ga * margin[1:]).sum(1)], axis=1)
    lrow[0, 0] = h[0]  # the measured point: the face itself, untightened
    rows = qp.layout.obstacle_rows(slot, i)
    if inside_margin:
        on[0] = False
        lrow[1, :] = -FREE
    qp.l[rows[on]] = lrow[on]
