"""The layout of central_mpc's sparse QP: where every variable and constraint row sits, and the
fixed sparsity patterns of P and A (docs/methods/zhao2012_mpc_ch1-4.md §3.3, (4.6)).

Sparse form: states and inputs are both variables, z = [x_0 .. x_N, u_0 .. u_{N-1}] with
x_t = [p_1 v_1 .. p_M v_M] and u_t = [u_1 .. u_M]; the dynamics are equality rows. The rows, in
order: x_0 = the measured state; x_{t+1} - A x_t - B u_t = 0; the velocity box at t = 1..N;
the acceleration rows t = 0..N-1; one row per pair, point t = 1..N and axis (p_i[a] - p_j[a]);
two rows per obstacle slot, vehicle and step (the face of step t on x_t and on x_{t+1}). Every
entry that can ever be nonzero is in the pattern, so per step only values change and OSQP keeps
its factorisation pattern.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gcs.planners.central_mpc.model import AXIS_LOOPS, FleetModel, StackedSizes


@dataclass(frozen=True)
class QpLayout(StackedSizes):
    """Index arithmetic of z and of the constraint rows."""

    vehicles: int  # M
    dims: int  # d
    horizon: int  # N
    max_obstacles: int
    pairs: tuple[tuple[int, int], ...]  # every vehicle pair (i < j), in this order

    @classmethod
    def of(cls, vehicles: int, dims: int, horizon: int, max_obstacles: int) -> QpLayout:
        pairs = tuple((i, j) for i in range(vehicles) for j in range(i + 1, vehicles))
        return cls(vehicles, dims, horizon, max_obstacles, pairs)

    @property
    def nz(self) -> int:
        return (self.horizon + 1) * self.nx + self.horizon * self.nu

    @property
    def states_end(self) -> int:
        """z[:states_end] are the states x_0 .. x_N; the inputs follow."""
        return (self.horizon + 1) * self.nx

    def x_index(self, t: int, i: int, component: int) -> int:
        """Where component (p then v, d each) of vehicle i's state at point t is in z."""
        return t * self.nx + i * self.state_size + component

    def u_index(self, t: int, i: int, axis: int) -> int:
        return self.states_end + t * self.nu + i * self.dims + axis

    # rows
    @property
    def equality_rows(self) -> int:
        """Rows [0, equality_rows): x_0 and the dynamics; the inequalities follow."""
        return (self.horizon + 1) * self.nx

    @property
    def velocity_row0(self) -> int:
        return self.equality_rows

    @property
    def acceleration_row0(self) -> int:
        return self.velocity_row0 + self.horizon * self.nu

    @property
    def pair_row0(self) -> int:
        return self.acceleration_row0 + self.horizon * self.nu

    @property
    def obstacle_row0(self) -> int:
        return self.pair_row0 + len(self.pairs) * self.horizon * self.dims

    @property
    def obstacle_rows_per_slot(self) -> int:
        return self.vehicles * self.horizon * 2

    @property
    def rows(self) -> int:
        return self.obstacle_row0 + self.max_obstacles * self.obstacle_rows_per_slot

    def obstacle_rows(self, slot: int, vehicle: int) -> np.ndarray:
        """(N, 2): the rows of one obstacle slot and vehicle, step t, end e (point t + e)."""
        base = self.obstacle_row0 + (slot * self.vehicles + vehicle) * self.horizon * 2
        return base + np.arange(self.horizon * 2).reshape(self.horizon, 2)

    def obstacle_x0_rows(self) -> np.ndarray:
        """The obstacle rows on x_0 (step 0, end 0) of every slot and vehicle."""
        return self.obstacle_row0 + np.arange(self.max_obstacles * self.vehicles) * self.horizon * 2


@dataclass(frozen=True, eq=False)
class CostPattern:
    """The upper triangle of P: entries (rows, cols) and their order in CSC data."""

    rows: np.ndarray
    cols: np.ndarray
    csc_order: np.ndarray


def cost_pattern(layout: QpLayout) -> CostPattern:
    """Every vehicle pair per state component for stages 1..N-1; per axis every (p, v) x (p, v)
    pair for the terminal weight; the diagonal R on the inputs."""
    m, d, n_h = layout.vehicles, layout.dims, layout.horizon
    xi = layout.x_index
    rows, cols = [], []
    comp_pairs = [(i, j) for i in range(m) for j in range(m)]
    for t in range(1, n_h):
        for c in range(layout.state_size):
            for i, j in comp_pairs:
                rows.append(xi(t, i, c))
                cols.append(xi(t, j, c))
    for a in range(d):
        comps = (a, d + a)
        for i, j in comp_pairs:
            for ci in comps:
                for cj in comps:
                    rows.append(xi(n_h, i, ci))
                    cols.append(xi(n_h, j, cj))
    for t in range(n_h):
        for k in range(layout.nu):
            rows.append(layout.u_index(t, k // d, k % d))
            cols.append(rows[-1])
    rows_a, cols_a = np.array(rows), np.array(cols)
    upper = rows_a <= cols_a
    p_rows, p_cols = rows_a[upper], cols_a[upper]
    nz = layout.nz
    p0 = sp.csc_matrix((np.ones(len(p_rows)), (p_rows, p_cols)), shape=(nz, nz))
    if p0.nnz != len(p_rows):
        raise AssertionError("duplicate entries in the cost pattern")
    return CostPattern(p_rows, p_cols, np.lexsort((p_rows, p_cols)))  # CSC data: by column, then row


def cost_matrix(layout: QpLayout, pattern: CostPattern, values: np.ndarray) -> sp.csc_matrix:
    """P (upper triangle) with `values` in the pattern's (rows, cols) order."""
    return sp.csc_matrix((values, (pattern.rows, pattern.cols)), shape=(layout.nz, layout.nz))


@dataclass(frozen=True, eq=False)
class ConstraintPattern:
    """A with its obstacle entries as placeholders, and where those entries sit in its CSC data."""

    matrix: sp.csc_matrix
    obstacle_data_index: np.ndarray  # (max_obstacles, M, N, 2, d)


def constraint_pattern(layout: QpLayout, model: FleetModel, accel_rows: str, sample_time_s: float):
    """A: x_0, the dynamics, the velocity box, the acceleration rows, the pair rows and the
    obstacle rows (placeholders, written per step). accel_rows "step": (v_{t+1} - v_t) / dt;
    "instant": the loop's command at each step start, omega^2 (u_t - p_t) - 2 zeta omega v_t."""
    m, d, n_h, nx, ns = layout.vehicles, layout.dims, layout.horizon, layout.nx, layout.state_size
    xi, ui = layout.x_index, layout.u_index
    a_rows: list[int] = []
    a_cols: list[int] = []
    a_vals: list[float] = []
    r = 0
    # x_0 = measured state
    for k in range(nx):
        a_rows.append(r + k)
        a_cols.append(k)
        a_vals.append(1.0)
    r += nx
    # dynamics: x_{t+1} - A x_t - B u_t = 0
    a1, b1 = model.a1, model.b1
    for t in range(n_h):
        for i in range(m):
            for c in range(ns):
                row = r + i * ns + c
                a_rows.append(row)
                a_cols.append(xi(t + 1, i, c))
                a_vals.append(1.0)
                for c2 in range(ns):
                    if a1[c, c2] != 0.0:
                        a_rows.append(row)
                        a_cols.append(xi(t, i, c2))
                        a_vals.append(-a1[c, c2])
                for ax in range(d):
                    if b1[c, ax] != 0.0:
                        a_rows.append(row)
                        a_cols.append(ui(t, i, ax))
                        a_vals.append(-b1[c, ax])
        r += nx
    # velocity box at t = 1..N
    for t in range(1, n_h + 1):
        for i in range(m):
            for ax in range(d):
                a_rows.append(r)
                a_cols.append(xi(t, i, d + ax))
                a_vals.append(1.0)
                r += 1
    # acceleration (Zhao (4.5)), t = 0..N-1
    loops = AXIS_LOOPS[:d]
    for t in range(n_h):
        for i in range(m):
            for ax in range(d):
                if accel_rows == "step":  # the velocity change over the step, per second
                    a_rows += [r, r]
                    a_cols += [xi(t + 1, i, d + ax), xi(t, i, d + ax)]
                    a_vals += [1.0 / sample_time_s, -1.0 / sample_time_s]
                else:
                    w2 = loops[ax].omega_radps ** 2
                    damping = 2.0 * loops[ax].zeta * loops[ax].omega_radps
                    a_rows += [r, r, r]
                    a_cols += [ui(t, i, ax), xi(t, i, ax), xi(t, i, d + ax)]
                    a_vals += [w2, -w2, -damping]
                r += 1
    # pair axis rows: p_i[a] - p_j[a], t = 1..N
    for i, j in layout.pairs:
        for t in range(1, n_h + 1):
            for ax in range(d):
                a_rows += [r, r]
                a_cols += [xi(t, i, ax), xi(t, j, ax)]
                a_vals += [1.0, -1.0]
                r += 1
    # obstacle rows: slot k, vehicle i, step s, end e in {0, 1} -> point s + e; d coefficients
    obs_entries = []
    for _k in range(layout.max_obstacles):
        for i in range(m):
            for st in range(n_h):
                for e in (0, 1):
                    for ax in range(d):
                        a_rows.append(r)
                        a_cols.append(xi(st + e, i, ax))
                        a_vals.append(1.0 if ax == 0 else 0.0)  # placeholder, replaced per step
                        obs_entries.append(len(a_rows) - 1)
                    r += 1
    if r != layout.rows:
        raise AssertionError("the constraint rows do not match the layout")
    a_mat = sp.csc_matrix((a_vals, (a_rows, a_cols)), shape=(r, layout.nz))
    if a_mat.nnz != len(a_vals):
        raise AssertionError("duplicate entries in the constraint pattern")
    # position of each COO entry in the CSC data
    order = np.lexsort((np.array(a_rows), np.array(a_cols)))
    pos = np.empty(len(a_vals), dtype=np.int64)
    pos[order] = np.arange(len(a_vals))
    obstacle_index = (
        pos[np.array(obs_entries, dtype=np.int64)].reshape(layout.max_obstacles, m, n_h, 2, d)
        if layout.max_obstacles
        else np.zeros((0, m, n_h, 2, d), dtype=np.int64)
    )
    return ConstraintPattern(a_mat, obstacle_index)
