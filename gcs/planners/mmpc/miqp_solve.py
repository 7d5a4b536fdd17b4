"""mmpc's `obstacle_method: miqp`: the solve again with the thesis's face binaries (4.x, §4.5)
in place of the convexified obstacle slots (gcs.planners.miqp), from the convexified plan.

Per obstacle slot and segment t (x_t -> x_{t+1}) one binary per face, imposed at both ends
(x_0 is the measured state: only faces it is outside of are eligible for t = 0), each row
tightened like its convexified twin (Role.face_margin); position bounds (4.19) x_0 +/- the
reach of the convexified rows give M. A segment whose box cannot meet the obstacle gets none.
Method note: docs/methods/zhao2012_mpc_ch1-4.md "Exact mixed-integer obstacles".
"""

from __future__ import annotations

import numpy as np

from gcs.planners.miqp import Disjunction, solve_miqp
from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.constraints import ObstacleRows
from gcs.planners.mmpc.qp_layout import VehicleQp
from gcs.planners.mmpc.snapshot import VehicleSolve
from gcs.planners.qp import QpResult


def disjunctions(
    qp: VehicleQp, config: MmpcConfig, solve: VehicleSolve, rows: ObstacleRows
) -> list[Disjunction]:
    d, n = config.dims, config.horizon_steps
    reach = 2.0 * solve.max_speed_mps * n * config.sample_time_s
    p0 = solve.x0[:d]
    box_lo, box_hi = p0 - reach, p0 + reach
    nv = qp.nv
    out = []
    for a_h, b_h in rows.active:
        m0 = p0 @ a_h.T - b_h
        for t in range(n):
            points = [t, t + 1] if t >= 1 else [1]
            lower = np.array(
                [[b_h[j] + solve.face_margin(a_h[j], s) for j in range(len(b_h))] for s in points]
            )
            eligible = m0 >= 0.0 if t == 0 else np.ones(len(b_h), dtype=bool)
            if not eligible.any():
                continue  # inside: (4.16) at t = 0 has already called the problem infeasible
            box_min = np.sum(np.where(a_h > 0, a_h * box_lo, a_h * box_hi), axis=1)
            if np.any(eligible & np.all(box_min[None, :] >= lower, axis=0)):
                continue  # no position in the box can meet the obstacle on this segment
            maps = []
            for s in points:
                m = np.zeros((d, nv))
                m[np.arange(d), [qp.ix(s, k) for k in range(d)]] = 1.0
                maps.append(m)
            lo, hi = np.tile(box_lo, (len(points), 1)), np.tile(box_hi, (len(points), 1))
            out.append(Disjunction(tuple(maps), a_h, lower, eligible, lo, hi))
    return out


def solve_with_binaries(
    qp: VehicleQp,
    config: MmpcConfig,
    solve: VehicleSolve,
    rows: ObstacleRows,
    convexified: QpResult,
    real_time: bool,
    counters: dict[str, int],
) -> QpResult:
    """The MIQP's plan (or the convexified one it could not beat); `counters` gains
    miqp_solves, miqp_improved and miqp_timeouts (reported as planner counters)."""
    disj = disjunctions(qp, config, solve, rows)
    if not disj:
        return convexified
    p, q, a, l, u = qp.solver.data()
    drop = np.array([r for slot in range(config.max_obstacles) for r in qp.face_rows[slot]], dtype=int)
    res = solve_miqp(
        p, q, a, l, u, drop, disj,
        convexified.x if convexified.ok else None,
        config.miqp_max_nodes,
        config.miqp_time_limit_s if real_time else None,
    )  # fmt: skip
    counters["miqp_solves"] = counters.get("miqp_solves", 0) + 1
    if res.timed_out:
        counters["miqp_timeouts"] = counters.get("miqp_timeouts", 0) + 1
    if not res.ok:
        return QpResult(
            False, None, f"miqp {res.status}", convexified.solve_ms + res.solve_ms, res.nodes, np.nan
        )
    if res.improved:
        counters["miqp_improved"] = counters.get("miqp_improved", 0) + 1
    return QpResult(True, res.x, f"miqp {res.status}", res.solve_ms, res.nodes, res.objective)
