"""central_mpc's QP as OSQP holds it: built once, then per step new bounds, cost vector and,
when a convexified face changes, new obstacle coefficients (docs/methods/zhao2012_mpc_ch1-4.md
§3.6). gcs.planners.qp.SparseQp underneath; this adds the planner's working copies of l, u and
A's values, the timing of the updates that make OSQP refactor, and feasibility by construction:
every inequality row the candidate violates is relaxed to the candidate's own value, so the QP
always has a feasible point (the method note's implementation notes, item 4).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from gcs.planners.central_mpc.layout import ConstraintPattern, QpLayout
from gcs.planners.qp import QpResult, SparseQp

# OSQP settings for this problem (benchmarks/bench_central_mpc.py): 1e-3 residuals are 1 mm on
# positions; every convexified row carries constraint_margin_m to absorb them. adaptive_rho_interval
# is fixed, not OSQP's timing-based default, so runs are repeatable.
OSQP_SETTINGS = dict(
    eps_abs=1e-3,
    eps_rel=1e-3,
    polishing=False,
    check_termination=10,
    adaptive_rho=True,
    adaptive_rho_interval=25,
    max_iter=2000,
)
# A relaxed row gets l = -inf, u = inf. OSQP treats such "loose" rows with its smallest rho, so
# they cost no iterations; a row that changes class (loose <-> active) makes it refactor once.
FREE = np.inf
RELAX_SLACK = 1e-6  # a relaxed row leaves the reference this far inside it


class FleetQp:
    """The OSQP problem of one planner, with the bounds (l, u) and A's values it writes in place."""

    def __init__(
        self,
        layout: QpLayout,
        cost: sp.csc_matrix,
        constraints: ConstraintPattern,
        time_limit_s: float | None,
    ) -> None:
        a_mat = constraints.matrix
        self.layout = layout
        self.obstacle_data_index = constraints.obstacle_data_index
        self.a_values = a_mat.data.copy()
        self._a_indices, self._a_indptr = a_mat.indices.copy(), a_mat.indptr.copy()
        r = layout.rows
        # rows relax_to_reference may move: all inequalities but the obstacle rows on x_0
        self.relaxable = np.zeros(r, dtype=bool)
        self.relaxable[layout.equality_rows :] = True
        self.relaxable[layout.obstacle_x0_rows()] = False
        self.l = np.zeros(r)
        self.u = np.zeros(r)
        self.l[layout.equality_rows :] = -FREE
        self.u[layout.equality_rows :] = FREE
        self.q = np.zeros(layout.nz)
        self._qp = SparseQp(cost, self.q, a_mat, self.l, self.u, time_limit_s=time_limit_s, **OSQP_SETTINGS)
        if self._qp.P.nnz != cost.nnz:
            raise AssertionError("OSQP's P pattern differs from the planner's")
        self.update_ms = 0.0  # time in updates since reset_timer (refactors count as solver time)

    def reset_timer(self) -> None:
        self.update_ms = 0.0

    def update(self, **data: np.ndarray) -> None:
        """SparseQp.update, timed: a new matrix value makes OSQP refactor its KKT matrix there,
        which is solver time (counted in solve_ms)."""
        t0 = time.perf_counter()
        self._qp.update(**data)
        self.update_ms += (time.perf_counter() - t0) * 1e3

    def set_a_values(self, values: np.ndarray) -> bool:
        """New values of A (CSC data order); True (and OSQP refactors) only if they changed."""
        changed = not np.array_equal(values, self.a_values)
        if changed:
            self.a_values = values
            self.update(Ax=values)
        return changed

    def relax_to_reference(self, z_ref: np.ndarray) -> int:
        """Feasibility by construction: every inequality row the reference z_ref (the candidate,
        which meets the dynamics exactly) violates is relaxed to the reference's own value, so
        z_ref is a feasible point of the QP. The x_0 obstacle rows are kept: a vehicle inside an
        obstacle itself is a solver failure (contract). Returns the number of rows relaxed."""
        a_mat = sp.csc_matrix(
            (self.a_values, self._a_indices, self._a_indptr), shape=(self.layout.rows, self.layout.nz)
        )
        val = a_mat @ z_ref
        lo, hi = self.l, self.u
        low = self.relaxable & (val < lo)
        high = self.relaxable & (val > hi)
        lo[low] = val[low] - RELAX_SLACK
        hi[high] = val[high] + RELAX_SLACK
        return int(low.sum() + high.sum())

    def warm_start(self, z: np.ndarray) -> None:
        self._qp.warm_start(z)

    def solve(self) -> QpResult:
        return self._qp.solve()
