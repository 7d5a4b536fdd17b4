"""hold_mpc's `obstacle_method: miqp`: each candidate horizon's QP solved again with Zhao 2012
§5.4's face binaries (one per obstacle face, big M; gcs.planners.miqp) in place of its convexified
obstacle rows, starting from the convexified plan (the previous plan's faces).

Per obstacle and fine segment t (x_t -> x_{t+1}) whose convexified row is on (the shifted plan
passes within OBSTACLE_ACTIVE_WITHIN_M: project choice, elsewhere neither method has a row) one
binary per face, imposed at both ends (the
position of an inner fine step is linear in its block's X_b and U_b: position_map);
x_0 is the measured state: only faces it is outside of are eligible for t = 0. Rows tightened by
the per-axis position margins like the convexified ones; position bounds (4.19) x_0 +/- twice the
speed limit times the time to the point, plus 1 m (project choice) give M; a segment whose
bounds cannot meet the obstacle gets no binaries. Method note: docs/methods/zhao2012_mpc_ch5-7.md
"Exact mixed-integer obstacles".
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.planners.hold_mpc.horizon_qp import HorizonQp, HorizonSolution
from gcs.planners.hold_mpc.model import NU, NX, POS
from gcs.planners.hold_mpc.references import DETOUR_CLEARANCE_M, Halfspaces
from gcs.planners.miqp import Disjunction, solve_miqp

BOX_SLACK_M = 1.0


def position_map(qp: HorizonQp, k: int) -> np.ndarray:
    """(3, nvar): the position of fine step k (1..T) as a linear map of the QP's variables."""
    m = np.zeros((3, qp.nvar))
    b, j = divmod(k - 1, qp.nb)
    j += 1
    if j == qp.nb:
        m[:, qp.xcol(b + 1) : qp.xcol(b + 1) + NX] = np.eye(NX)[POS]
    else:
        m[:, qp.xcol(b) : qp.xcol(b) + NX] = qp.apow[j][POS]
        m[:, NU * b : NU * b + NU] = qp.gsum[j][POS]
    return m


def disjunctions(
    qp: HorizonQp,
    x0: np.ndarray,
    obstacles: Sequence[Halfspaces],
    active: Sequence[np.ndarray],
    margins: np.ndarray,
    speed_mps: float,
    step_s: float,
) -> tuple[list[Disjunction], list[int]]:
    """The disjunctions of the segments whose convexified rows are on (active[o][t]), and the
    QP rows they replace."""
    p0 = x0[POS]
    t_steps = qp.t_steps
    maps = [np.zeros((3, qp.nvar))] + [position_map(qp, k) for k in range(1, t_steps + 1)]  # x_0: fixed
    reach = 2.0 * speed_mps * step_s * np.arange(t_steps + 1) + BOX_SLACK_M
    out, drop = [], []
    for o, (a, b) in enumerate(obstacles):
        depth = float(np.max(a @ p0 - b))
        if depth < 0.0:  # as obstacle_rows: shrink it so the current position is outside a face
            b = b + depth - DETOUR_CLEARANCE_M
        m0 = a @ p0 - b
        for t in range(t_steps):
            if not active[o][t]:
                continue
            points = [t, t + 1] if t >= 1 else [1]
            lower = np.array([b + np.abs(a) @ margins[k] for k in points])
            eligible = m0 >= 0.0 if t == 0 else np.ones(len(b), dtype=bool)
            lo = np.array([p0 - reach[k] for k in points])
            hi = np.array([p0 + reach[k] for k in points])
            box_min = np.array(
                [np.sum(np.where(a > 0, a * lo[i], a * hi[i]), axis=1) for i in range(len(points))]
            )
            if not eligible.any() or np.any(eligible & np.all(box_min >= lower, axis=0)):
                continue
            out.append(Disjunction(tuple(maps[k] for k in points), a, lower, eligible, lo, hi))
            drop += [qp.row_of[key] for k in (t, t + 1) if (key := ("obs", o, k, t)) in qp.row_of]
    return out, drop


def solve_with_binaries(
    qp: HorizonQp,
    x0: np.ndarray,
    obstacles: Sequence[Halfspaces],
    obs_rows: list,
    margins: np.ndarray,
    convexified: HorizonSolution,
    limits: tuple[float, float, int, float | None],
    counters: dict[str, int],
) -> HorizonSolution:
    """The MIQP's plan, or the convexified one it could not beat. limits: (speed_mps, step_s,
    max_nodes, time_limit_s or None). `counters` gains miqp_solves / miqp_improved / miqp_timeouts."""
    speed_mps, step_s, max_nodes, time_limit_s = limits
    active = [np.isfinite(h) for _g, h, _m in obs_rows]
    disj, drop = disjunctions(qp, x0, obstacles, active, margins, speed_mps, step_s)
    if not disj:
        return convexified
    p, q, a, l, u = qp.qp.data()
    incumbent = qp.last_x if convexified.states is not None else None
    res = solve_miqp(p, q, a, l, u, np.array(drop, dtype=int), disj, incumbent, max_nodes, time_limit_s)
    counters["miqp_solves"] = counters.get("miqp_solves", 0) + 1
    if res.timed_out:
        counters["miqp_timeouts"] = counters.get("miqp_timeouts", 0) + 1
    if not res.ok or res.x is None:
        return HorizonSolution(
            None, None, convexified.solve_ms + res.solve_ms, f"miqp {res.status}", res.nodes
        )
    if res.improved:
        counters["miqp_improved"] = counters.get("miqp_improved", 0) + 1
    xs, inputs = qp.trajectory(res.x, x0)
    qp.last_x = res.x
    return HorizonSolution(xs, inputs, convexified.solve_ms + res.solve_ms, "solved", res.nodes)
