"""One vehicle's RDMPC QP (Zhao 2012 (4.13)-(4.18)): the layout, built once, and its updates.

Variables [u_0..u_{N-1}, x_1..x_N, slack_1..slack_S]; rows: the dynamics (4.15), the velocity box,
the face rows (obstacle faces, then separation, one row per (segment, predicted point) pair),
the slacks' bounds, the range rows (4.12) and the step polygon (4.20). Every row a solve can
ever need is allocated at construction and switched on and off through its bounds, so OSQP
(gcs.planners.qp.SparseQp) keeps one sparsity pattern and warm-starts every solve.
Method note: docs/methods/zhao2012_mpc_ch1-4.md section 3.6.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from gcs.planners.mmpc.model import Role
from gcs.planners.qp import QpResult, SparseQp, csc_pattern_index

_INF = np.inf
STEP_POLYGON_SIDES = 16  # (4.20) as an inscribed 16-gon (spec: 8-16 sides)
# Separation rows are soft with an exact (L1) penalty (project choice): any violation costs far
# more than any formation/target term, so d_safe holds whenever it can, and a neighbour that moved
# differently from its prediction does not make the whole problem infeasible (which would drop the
# vehicle to a fallback that respects no separation at all). Obstacle rows stay hard.
SLACK_L1 = 1.0e4
# ... plus SLACK_L2/2 slack^2 on each separation slack (project choice: strictly convex in the slack).
SLACK_L2 = 1.0e2


def segment_pairs(n: int) -> list[tuple[int, int]]:
    """(segment t, predicted point s) pairs getting one face row each: s = t (t >= 1) and s = t + 1."""
    return [(t, t) for t in range(1, n)] + [(t, t + 1) for t in range(n)]


class VehicleQp:
    """One vehicle's RDMPC QP, fixed pattern. Face slots 0..n_obs-1 are obstacles, the next
    n_sep separations (soft), range slots one per cost neighbour."""

    def __init__(
        self,
        a: np.ndarray,
        b: np.ndarray,
        n: int,
        n_obs: int,
        n_sep: int,
        n_com: int,
        role: Role,
        r_weight: float,
    ) -> None:
        nx, d = b.shape
        self.n, self.nx, self.d = n, nx, d
        self.n_sep = n_sep
        self.n_obs = n_obs
        self.nv = n * d + n * nx + n_sep  # + one separation slack per separation slot
        self._rows: list[int] = []
        self._cols: list[int] = []
        self._vals: list[float] = []
        r = self._dynamics_rows(a, b, 0)
        r = self._velocity_rows(r)
        r, face_entries = self._face_rows(r)
        r = self._slack_rows(r)
        r = self._range_rows(r, n_com)
        r = self._step_rows(r)
        self.m = r
        amat = sp.csc_matrix((self._vals, (self._rows, self._cols)), shape=(r, self.nv))
        self.l = np.full(r, -_INF)
        self.u = np.full(r, _INF)
        self.l[self.dyn] = 0.0
        self.u[self.dyn] = 0.0
        self.l[self.slack] = 0.0
        self._hessian_pattern()
        pvals = self._p_values(role.stage_weight, role.p_term, r_weight)
        pmat = sp.csc_matrix((pvals, (self.p_rows, self.p_cols)), shape=(self.nv, self.nv))
        self.q = np.zeros(self.nv)
        self.q[n * d + n * nx :] = SLACK_L1
        self.solver = SparseQp(pmat, self.q, amat, self.l, self.u)
        self.a_data = self.solver.A.data.copy()
        # first-step input matrix entries (the first step lasts until the vehicle's next slot)
        b_rows, b_cols = np.nonzero(b)
        self.b0_idx = csc_pattern_index(self.solver.A, b_rows, np.array([self.iu(0, int(j)) for j in b_cols]))
        self.b0_pos = (b_rows, b_cols)
        fr = np.array([e[0] for e in face_entries], dtype=int)
        fc = np.array([e[1] for e in face_entries], dtype=int)
        self.face_idx = csc_pattern_index(self.solver.A, fr, fc).reshape(n_obs + n_sep, len(self.pairs), d)
        self.p_idx = csc_pattern_index(self.solver.P, self.p_rows, self.p_cols)
        self.current_role: int | None = None

    # -- layout -----------------------------------------------------------------------------------
    def iu(self, t: int, k: int) -> int:
        return t * self.d + k

    def ix(self, s: int, k: int) -> int:
        return self.n * self.d + (s - 1) * self.nx + k

    def isl(self, k: int) -> int:
        return self.n * self.d + self.n * self.nx + k

    def _add(self, row: int, col: int, val: float) -> None:
        self._rows.append(row)
        self._cols.append(col)
        self._vals.append(val)

    def _dynamics_rows(self, a: np.ndarray, b: np.ndarray, r: int) -> int:
        """(4.15): x_{t+1} - A x_t - B u_t = (A x0 for t = 0)."""
        n, nx, d = self.n, self.nx, self.d
        self.dyn = slice(0, n * nx)
        for t in range(n):
            for i in range(nx):
                self._add(r + i, self.ix(t + 1, i), 1.0)
                for j in range(d):
                    if b[i, j] != 0.0:
                        self._add(r + i, self.iu(t, j), -b[i, j])
                if t >= 1:
                    for j in range(nx):
                        if a[i, j] != 0.0:
                            self._add(r + i, self.ix(t, j), -a[i, j])
            r += nx
        return r

    def _velocity_rows(self, r: int) -> int:
        """The velocity box at x_1..x_N."""
        self.vel = slice(r, r + self.n * self.d)
        for s in range(1, self.n + 1):
            for k in range(self.d):
                self._add(r, self.ix(s, self.d + k), 1.0)
                r += 1
        return r

    def _face_rows(self, r: int) -> tuple[int, list[tuple[int, int]]]:
        """Obstacle, then separation faces: one row per (segment, point) pair, d coefficients;
        separation rows soft (G.p + slack >= h). Returns the (row, col) of every coefficient."""
        self.pairs = segment_pairs(self.n)
        self.face_rows: list[list[int]] = []  # [slot][pair] -> row
        face_entries = []  # (row, col) of every face coefficient, in slot/pair/axis order
        for slot in range(self.n_obs + self.n_sep):
            slot_rows = []
            for _t, s in self.pairs:
                for k in range(self.d):
                    self._add(r, self.ix(s, k), 1.0)
                    face_entries.append((r, self.ix(s, k)))
                if slot >= self.n_obs:
                    self._add(r, self.isl(slot - self.n_obs), 1.0)
                slot_rows.append(r)
                r += 1
            self.face_rows.append(slot_rows)
        return r, face_entries

    def _slack_rows(self, r: int) -> int:
        """slack >= 0."""
        self.slack = slice(r, r + self.n_sep)
        for k in range(self.n_sep):
            self._add(r, self.isl(k), 1.0)
            r += 1
        return r

    def _range_rows(self, r: int, n_com: int) -> int:
        """(4.12): identity on positions, per neighbour slot, per point, per axis."""
        self.com = slice(r, r + n_com * self.n * self.d)
        for _c in range(n_com):
            for s in range(1, self.n + 1):
                for k in range(self.d):
                    self._add(r, self.ix(s, k), 1.0)
                    r += 1
        return r

    def _step_rows(self, r: int) -> int:
        """(4.20) on the horizontal position of x_1."""
        ang = (np.arange(STEP_POLYGON_SIDES) + 0.5) * 2.0 * np.pi / STEP_POLYGON_SIDES
        self.step_normals = np.column_stack([np.cos(ang), np.sin(ang)])
        self.step = slice(r, r + STEP_POLYGON_SIDES)
        for m in range(STEP_POLYGON_SIDES):
            self._add(r, self.ix(1, 0), self.step_normals[m, 0])
            self._add(r, self.ix(1, 1), self.step_normals[m, 1])
            r += 1
        return r

    def _hessian_pattern(self) -> None:
        """u blocks and x_1..x_{N-1} diagonal, x_N block coupling p_k with v_k, slacks diagonal."""
        n, nx, d = self.n, self.nx, self.d
        rows, cols = [], []
        for i in range(n * d):
            rows.append(i)
            cols.append(i)
        for s in range(1, n):
            for i in range(nx):
                rows.append(self.ix(s, i))
                cols.append(self.ix(s, i))
        for i in range(nx):
            for j in range(i, nx):
                if i % d == j % d:
                    rows.append(self.ix(n, i))
                    cols.append(self.ix(n, j))
        for k in range(self.n_sep):
            rows.append(self.isl(k))
            cols.append(self.isl(k))
        self.p_rows, self.p_cols = np.array(rows), np.array(cols)

    def _p_values(self, stage_weight: float, p_term: np.ndarray, r_weight: float) -> np.ndarray:
        full = np.zeros((self.nv, self.nv))
        nd = self.n * self.d
        full[:nd, :nd] = np.eye(nd) * r_weight
        for s in range(1, self.n):
            i0 = self.ix(s, 0)
            full[i0 : i0 + self.nx, i0 : i0 + self.nx] = np.eye(self.nx) * stage_weight
        i0 = self.ix(self.n, 0)
        full[i0 : i0 + self.nx, i0 : i0 + self.nx] = p_term
        for k in range(self.n_sep):
            full[self.isl(k), self.isl(k)] = 0.5 * SLACK_L2
        # OSQP minimises 1/2 z'Pz + q'z: the cost's quadratic form doubled
        return 2.0 * full[self.p_rows, self.p_cols]

    # -- updates ----------------------------------------------------------------------------------
    def set_role(self, key: int, role: Role, r_weight: float) -> None:
        """The quadratic cost of a role (changed only when the role does)."""
        if key != self.current_role:
            vals = self._p_values(role.stage_weight, role.p_term, r_weight)
            px = self.solver.P.data.copy()
            px[self.p_idx] = vals
            self.solver.update(Px=px)
            self.current_role = key

    def set_cost(self, role: Role, r_weight: float, x_ref: np.ndarray, u_e: np.ndarray) -> None:
        """The linear cost terms (the quadratic form is doubled in _p_values: q = -2 W ref)."""
        n, d, q = self.n, self.d, self.q
        for t in range(n):
            q[self.iu(t, 0) : self.iu(t, 0) + d] = -2.0 * r_weight * u_e[t]
        for k in range(1, n):
            q[self.ix(k, 0) : self.ix(k, 0) + self.nx] = -2.0 * role.stage_weight * x_ref[k]
        q[self.ix(n, 0) : self.ix(n, 0) + self.nx] = -2.0 * role.p_term @ x_ref[n]

    def reset_rows(self) -> None:
        """Every row but the dynamics off (slacks >= 0 kept)."""
        s = slice(self.vel.start, self.m)
        self.l[s] = -_INF
        self.u[s] = _INF
        self.l[self.slack] = 0.0

    def set_first_step(self, a0: np.ndarray, b0: np.ndarray, x0: np.ndarray) -> None:
        """The first step's model (it lasts until the vehicle's next slot) from the state x0."""
        ax0 = a0 @ x0
        self.a_data[self.b0_idx] = -b0[self.b0_pos]
        dyn, nx = self.dyn, self.nx
        self.l[dyn.start : dyn.start + nx] = ax0
        self.u[dyn.start : dyn.start + nx] = ax0
        self.l[dyn.start + nx : dyn.stop] = 0.0
        self.u[dyn.start + nx : dyn.stop] = 0.0

    def set_speed_box(self, vmax: np.ndarray) -> None:
        """|v_k| <= vmax[k - 1] on every axis at x_1..x_N."""
        self.u[self.vel] = np.repeat(vmax, self.d)
        self.l[self.vel] = -np.repeat(vmax, self.d)

    def set_face(self, slot: int, pair: int, normal: np.ndarray, lower: float) -> None:
        """Face row normal . p >= lower on the (segment, point) pair `pair` of face slot `slot`."""
        self.a_data[self.face_idx[slot, pair]] = normal
        row = self.face_rows[slot][pair]
        self.l[row] = lower
        self.u[row] = _INF

    def clear_faces(self, slots: range) -> None:
        for slot in slots:
            for row in self.face_rows[slot]:
                self.l[row], self.u[row] = -_INF, _INF

    def set_range(self, neighbour: int, point: int, lower: np.ndarray, upper: np.ndarray) -> None:
        """lower <= p_point <= upper per axis, for the cost neighbour number `neighbour`."""
        base = self.com.start + (neighbour * self.n + (point - 1)) * self.d
        self.l[base : base + self.d] = lower
        self.u[base : base + self.d] = upper

    def set_step_radius(self, p0_ne: np.ndarray, radius_m: float) -> None:
        """(4.20) |p_1 - p_0| <= radius, as the 16-gon inscribed in that disc."""
        self.u[self.step] = self.step_normals @ p0_ne + radius_m * math.cos(math.pi / STEP_POLYGON_SIDES)

    def load(self, cost: bool = True) -> None:
        """Hand the updated vectors (and the cost, unless cost=False) to the solver."""
        if cost:
            self.solver.update(q=self.q, l=self.l, u=self.u, Ax=self.a_data)
        else:
            self.solver.update(l=self.l, u=self.u, Ax=self.a_data)

    def solve(self) -> QpResult:
        return self.solver.solve()

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inputs (N, d), states x_1..x_N (N, nx), separation slacks) of a solution."""
        n, d, nx = self.n, self.d, self.nx
        return z[: n * d].reshape(n, d), z[n * d : n * d + n * nx].reshape(n, nx), z[n * d + n * nx :]
