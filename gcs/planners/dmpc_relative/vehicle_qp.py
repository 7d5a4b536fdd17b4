"""One UAV's DMPC problem as a QP: built once, then only vectors (and the plane rows) updated.

Method note: docs/methods/dmpc_relative_sensing_2022.md sections 3 (the costs) and 5 (the
limits). Variables z = [x_1 .. x_N, u_0 .. u_{N-1}] (absolute states [p; v] and accelerations,
sparse form). With the references r_k (the leader's trajectory, or the follower's neighbour-
implied target) and a_k (their accelerations), the cost of the error-state model (18) is

    J = sum_{k<N} (x_k - r_k)' Q (x_k - r_k) + (u_k - a_k)' R (u_k - a_k) + (x_N - r_N)' P (x_N - r_N)

(the k = 0 state term is a constant; it is counted in the reported cost, the Lyapunov value).
Rows: the dynamics x_{k+1} = A x_k + B u_k, the per-axis boxes on u and v, the change of u per
step (u_{-1}: the input applied last), and for a plane the rows of envelope.py, linearised about
its current course (their values rewritten in place each solve, the pattern fixed). A velocity
bound the current state already breaks is relaxed toward it (it must come back at
`recovery_mps2` at least) so the QP stays feasible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gcs.planners.dmpc_relative.envelope import Envelope, course_axes, speed_cut_directions
from gcs.planners.dmpc_relative.model import NU, NX, ErrorModel
from gcs.planners.qp import SparseQp

INF = math.inf
# Directions used at build time for the plane rows: every entry nonzero, so the pattern holds all.
_BUILD_T = np.array([math.cos(0.3), math.sin(0.3), 0.0])
_BUILD_N = np.array([-math.sin(0.3), math.cos(0.3), 0.0])


@dataclass(slots=True)
class QpSolution:
    ok: bool
    status: str
    solve_ms: float
    iterations: int
    states: np.ndarray | None = None  # (N + 1, 6): x_0 .. x_N
    inputs: np.ndarray | None = None  # (N, 3): u_0 .. u_{N-1}
    cost: float = math.nan  # J above at the optimum
    duals: np.ndarray | None = None  # OSQP's y at the optimum (rows in this QP's order)


class _Triplets:
    """COO entries of the constraint matrix in a fixed order, and their CSC permutation."""

    def __init__(self) -> None:
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []

    def add(self, r: int, c: int, v: float) -> int:
        self.rows.append(r)
        self.cols.append(c)
        self.vals.append(float(v))
        return len(self.vals) - 1

    def csc(self, n_rows: int, n_cols: int) -> tuple[sp.csc_matrix, np.ndarray]:
        rows, cols = np.array(self.rows), np.array(self.cols)
        order = np.lexsort((rows, cols))
        indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n_cols))])
        m = sp.csc_matrix((np.array(self.vals)[order], rows[order], indptr), shape=(n_rows, n_cols))
        where = np.empty_like(order)
        where[order] = np.arange(len(order))  # COO entry j sits at data[where[j]]
        return m, where


class VehicleQp:
    """The QP of one UAV over horizon N for its envelope (module docstring)."""

    def __init__(self, model: ErrorModel, horizon_steps: int, envelope: Envelope, recovery_mps2: float):
        self.model, self.n, self.env = model, int(horizon_steps), envelope
        self.recovery_mps2 = float(recovery_mps2)
        n = self.n
        self.n_var = NX * n + NU * n
        a, b = model.a, model.b
        trip = _Triplets()
        row = 0
        # Dynamics: x_{k+1} - A x_k - B u_k = (A x_0 for k = 0, else 0).
        self.dyn = slice(row, row + NX * n)
        for k in range(n):
            for i in range(NX):
                trip.add(row + i, self._x(k + 1) + i, 1.0)
                if k > 0:
                    for j in range(NX):
                        if a[i, j] != 0.0:
                            trip.add(row + i, self._x(k) + j, -a[i, j])
                for j in range(NU):
                    if b[i, j] != 0.0:
                        trip.add(row + i, self._u(k) + j, -b[i, j])
            row += NX
        self.ubox = slice(row, row + NU * n)
        for k in range(n):
            for i in range(NU):
                trip.add(row + i, self._u(k) + i, 1.0)
            row += NU
        self.du = slice(row, row + NU * n)
        for k in range(n):
            for i in range(NU):
                trip.add(row + i, self._u(k) + i, 1.0)
                if k > 0:
                    trip.add(row + i, self._u(k - 1) + i, -1.0)
            row += NU
        self.vbox = slice(row, row + NU * n)
        for k in range(1, n + 1):
            for i in range(NU):
                trip.add(row + i, self._x(k) + 3 + i, 1.0)
            row += NU
        # Plane rows: per k = 1..N the along-course speed and the 4 cuts (velocity rows); per
        # k = 0..N-1 the airspeed loop, the lateral acceleration and the climb loop.
        self._dir_entries: list[tuple[int, str, int, int]] = []  # (COO index, which, k, axis)
        self.plane = envelope.plane
        if self.plane is not None:
            cuts = speed_cut_directions(_BUILD_T)
            self.speed_rows = slice(row, row + 5 * n)
            for k in range(1, n + 1):
                for m, d in enumerate([_BUILD_T, *cuts]):
                    for axis in range(2):
                        j = trip.add(row + m, self._x(k) + 3 + axis, d[axis])
                        self._dir_entries.append((j, "t" if m == 0 else f"c{m - 1}", 1, axis))
                row += 5
            self.accel_rows = slice(row, row + 3 * n)
            tau_v, tau_c = self.plane.tau_airspeed_s, self.plane.tau_climb_s
            for k in range(n):
                for axis in range(2):
                    j = trip.add(row, self._u(k) + axis, _BUILD_T[axis])
                    self._dir_entries.append((j, "t", 1, axis))
                    if k > 0:
                        j = trip.add(row, self._x(k) + 3 + axis, _BUILD_T[axis] / tau_v)
                        self._dir_entries.append((j, "t", 2, axis))  # scaled by 1 / tau_v
                    j = trip.add(row + 1, self._u(k) + axis, _BUILD_N[axis])
                    self._dir_entries.append((j, "n", 1, axis))
                trip.add(row + 2, self._u(k) + 2, tau_c)
                if k > 0:
                    trip.add(row + 2, self._x(k) + 5, 1.0)
                row += 3
        self.n_rows = row
        a_mat, self._where = trip.csc(row, self.n_var)
        self._coo_vals = np.array(trip.vals)
        # The plane rows' entries as arrays: COO index, which direction (t, n, c0..c3), axis, scale.
        order = ["t", "n", "c0", "c1", "c2", "c3"]
        entries = self._dir_entries
        self._dir_index = np.array([e[0] for e in entries], dtype=int)
        self._dir_which = np.array([order.index(e[1]) for e in entries], dtype=int)
        self._dir_axis = np.array([e[3] for e in entries], dtype=int)
        tau_v = self.plane.tau_airspeed_s if self.plane is not None else 1.0
        self._dir_scale = np.array([1.0 / tau_v if e[2] == 2 else 1.0 for e in entries])
        self._last_dirs: np.ndarray | None = None
        # Cost: 1/2 z'Hz + q'z with H = 2 blockdiag(Q .. Q, P, R .. R).
        blocks = [model.q] * (n - 1) + [model.p] + [model.r] * n
        hess = 2.0 * sp.block_diag(blocks, format="csc")
        self.qp = SparseQp(hess, np.zeros(self.n_var), a_mat, -np.ones(row), np.ones(row))
        self._last_z: np.ndarray | None = None

    def _x(self, k: int) -> int:
        """Column of x_k (k = 1..N)."""
        return NX * (k - 1)

    def _u(self, k: int) -> int:
        """Column of u_k (k = 0..N-1)."""
        return NX * self.n + NU * k

    # ------------------------------------------------------------------------------------------
    def solve(
        self,
        x0: np.ndarray,
        refs: np.ndarray,
        ref_accels: np.ndarray,
        u_prev: np.ndarray,
        yaw_rad: float = 0.0,
        warm: np.ndarray | None = None,
        warm_duals: np.ndarray | None = None,
    ) -> QpSolution:
        """Optimal plan from state x0 (6) for references refs (N + 1, 6) and ref_accels (N, 3),
        with u_prev the input applied last; warm: a starting z (the shifted previous plan) and
        warm_duals its rows' multipliers (shift_duals of the previous ones)."""
        n, env, model = self.n, self.env, self.model
        x0 = np.asarray(x0, float)
        lo, hi = np.empty(self.n_rows), np.empty(self.n_rows)
        ax0 = model.a @ x0
        lo[self.dyn], hi[self.dyn] = 0.0, 0.0
        lo[self.dyn.start : self.dyn.start + NX] = ax0
        hi[self.dyn.start : self.dyn.start + NX] = ax0
        lo[self.ubox], hi[self.ubox] = np.tile(env.input_low_mps2, n), np.tile(env.input_high_mps2, n)
        du = env.max_input_change_mps2
        up = np.clip(np.asarray(u_prev, float), env.input_low_mps2, env.input_high_mps2)
        lo[self.du], hi[self.du] = -du, du
        lo[self.du.start : self.du.start + NU] = up - du
        hi[self.du.start : self.du.start + NU] = up + du
        v0 = x0[3:]
        steps = np.arange(1, n + 1)[:, None]
        vlo, vhi = self._relaxed(env.velocity_low_mps, env.velocity_high_mps, v0[None, :], steps)
        lo[self.vbox], hi[self.vbox] = vlo.ravel(), vhi.ravel()
        if self.plane is not None:
            self._plane_rows(v0, yaw_rad, lo, hi)
        q = np.empty(self.n_var)
        q[: NX * (n - 1)] = (-2.0 * refs[1:n] @ model.q.T).ravel()
        q[NX * (n - 1) : NX * n] = -2.0 * model.p @ refs[n]
        q[NX * n :] = (-2.0 * ref_accels @ model.r.T).ravel()
        self.qp.update(q=q, l=lo, u=hi)
        if warm is not None:
            self.qp.warm_start(warm, warm_duals)
        res = self.qp.solve()
        if not res.ok or res.x is None:
            return QpSolution(False, res.status, res.solve_ms, res.iterations)
        z = res.x
        self._last_z = z
        states = np.vstack([x0, z[: NX * n].reshape(n, NX)])
        inputs = z[NX * n :].reshape(n, NU)
        cost = plan_cost(model, states, inputs, refs, ref_accels)
        return QpSolution(True, res.status, res.solve_ms, res.iterations, states, inputs, cost, res.y)

    def shift_duals(self, y: np.ndarray) -> np.ndarray:
        """The multipliers of a plan one step on: every per-step block of rows moved one step
        earlier, the last step's repeated (the warm start's dual half)."""
        out = np.array(y, dtype=float)
        blocks = [(self.dyn, NX), (self.ubox, NU), (self.du, NU), (self.vbox, NU)]
        if self.plane is not None:
            blocks += [(self.speed_rows, 5), (self.accel_rows, 3)]
        for rows, per in blocks:
            block = out[rows].reshape(self.n, per)
            out[rows] = np.vstack([block[1:], block[-1:]]).ravel()
        return out

    def pack(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """z of a plan (states x_0..x_N, inputs u_0..u_{N-1}), e.g. a warm start."""
        return np.concatenate([np.asarray(states[1:], float).ravel(), np.asarray(inputs, float).ravel()])

    def _relaxed(self, low, high, current, steps):
        """Bounds at predicted steps `steps` of a quantity now at `current`: a bound it breaks now
        is moved out to where it can be back at recovery_mps2 (never inside the bound)."""
        reach = self.recovery_mps2 * self.model.sample_time_s * steps
        return np.minimum(low, current + reach), np.maximum(high, current - reach)

    def _plane_rows(self, v0: np.ndarray, yaw_rad: float, lo: np.ndarray, hi: np.ndarray) -> None:
        """The plane rows' coefficients (about the current course) and bounds."""
        pe = self.plane
        assert pe is not None
        t, nrm = course_axes(v0, yaw_rad)
        cuts = speed_cut_directions(t)
        dirs = np.array([t, nrm, *cuts])
        if self._last_dirs is None or not np.array_equal(dirs, self._last_dirs):
            vals = self._coo_vals
            vals[self._dir_index] = dirs[self._dir_which, self._dir_axis] * self._dir_scale
            data = np.empty_like(vals)
            data[self._where] = vals
            self.qp.update(Ax=data)
            self._last_dirs = dirs
        n = self.n
        steps = np.arange(1, n + 1)[:, None]
        s0 = np.array([t @ v0, *(d @ v0 for d in cuts)])
        low = np.array([pe.min_speed_mps] + [-INF] * 4)
        high = np.full(5, pe.max_speed_mps)
        slo, shi = self._relaxed(low[None, :], high[None, :], s0[None, :], steps)
        lo[self.speed_rows], hi[self.speed_rows] = slo.ravel(), shi.ravel()
        tau_v = pe.tau_airspeed_s
        # The loops' commands stay in the envelope (always reachable with |u| <= 12: no relaxing).
        along_lo = np.full(n, pe.min_speed_mps / tau_v)
        along_hi = np.full(n, pe.max_speed_mps / tau_v)
        along_lo[0] -= s0[0] / tau_v  # k = 0: t.v_0 / tau_v is known, it moves to the bounds
        along_hi[0] -= s0[0] / tau_v
        climb_lo = np.full(n, -pe.max_climb_mps)
        climb_hi = np.full(n, pe.max_sink_mps)
        climb_lo[0] -= v0[2]
        climb_hi[0] -= v0[2]
        a_lat = pe.max_lateral_accel_mps2
        rows = self.accel_rows
        lo[rows.start : rows.stop : 3], hi[rows.start : rows.stop : 3] = along_lo, along_hi
        lo[rows.start + 1 : rows.stop : 3], hi[rows.start + 1 : rows.stop : 3] = -a_lat, a_lat
        lo[rows.start + 2 : rows.stop : 3], hi[rows.start + 2 : rows.stop : 3] = climb_lo, climb_hi


def plan_cost(
    model: ErrorModel, states: np.ndarray, inputs: np.ndarray, refs: np.ndarray, ref_accels: np.ndarray
) -> float:
    """J of a plan (module docstring), the k = 0 stage included."""
    n = len(inputs)
    e = states[:n] - refs[:n]
    nu = inputs - ref_accels
    stages = np.einsum("ki,ij,kj->", e, model.q, e) + np.einsum("ki,ij,kj->", nu, model.r, nu)
    return float(stages) + model.terminal_cost(states[n] - refs[n])


def rollout(model: ErrorModel, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """States x_0..x_N of the model under `inputs` from x0."""
    out = [np.asarray(x0, float)]
    for u in inputs:
        out.append(model.a @ out[-1] + model.b @ u)
    return np.array(out)
