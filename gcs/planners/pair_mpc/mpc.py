"""The wingman's pair MPC of Zhao 2012 ch. 3: the QP (3.21)-(3.24) of one linearisation.

Method note: docs/methods/zhao2012_mpc_ch1-4.md sections 2.6-2.8; how the terminal constraint and
the recovery came to be what they are: its "Implementation notes: how pair_mpc got here".

J = sum_{i=1}^{N2} |y(k+i)|^2 + lambda sum_{i<Nu} |du(k+i)|^2 (unweighted outputs, N1 = 1) over the
wingman's moves dV_Wc, dpsi_Wc (du = 0 beyond Nu; the leader's commands are held measured
disturbances), subject to the rate limits (bounds on the decisions), x >= x_min and y >= y_min at
every predicted step, optionally the speed envelope V_min <= V_Wc <= V_max and the settled-pair
terminal rows with the exact tail cost (section 3.2.4 [RECON]). Condensed: Y = Psi xi + G dU,
P = 2 (G'G + lambda I), q = 2 G' Psi xi. P and the constraint matrix depend only on the
linearisation (V_bar, x_bar, y_bar), so the OSQP problem is built once here and each solve only
updates q, l, u (warm-started). Headings are relative to the wingman's course at every solve.
A separation bound already violated is released until it holds again (the "Recovery").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gcs.planners.pair_mpc.config import PairMpcConfig
from gcs.planners.pair_mpc.model import (
    linear_pair_model,
    prediction_matrices,
    settled_pair_rows,
    tail_cost_matrix,
    velocity_form_model,
)
from gcs.planners.qp import SparseQp
from gcs.planners.quad_model import zoh
from vehicles.frames import wrap_angle_rad as wrap_rad  # (-pi, pi]

# Where x and y sit in each predicted xi = [x, V_W, V_L, y, psi_W, psi_L, u(k-1)].
X_INDEX, Y_INDEX, WING_HEADING_INDEX = 0, 3, 4
# The lags of the terminal tail, (state, its command) in xi: V_W, V_L, psi_W, psi_L.
LAG_PAIRS = ((1, 6), (2, 8), (4, 7), (5, 9))


@dataclass(frozen=True, slots=True)
class PairMeasurement:
    """What the wingman's MPC reads at a sample: (x, y) in the wingman frame, speeds, courses."""

    x_m: float
    y_m: float
    wing_speed_mps: float
    leader_speed_mps: float
    wing_heading_rad: float
    leader_heading_rad: float

    def is_finite(self) -> bool:
        return all(
            math.isfinite(v)
            for v in (
                self.x_m,
                self.y_m,
                self.wing_speed_mps,
                self.leader_speed_mps,
                self.wing_heading_rad,
                self.leader_heading_rad,
            )
        )


@dataclass(slots=True)
class PairMpcSolution:
    ok: bool
    status: str
    solve_ms: float
    # Absolute wingman commands (V_Wc m/s, psi_Wc rad) over the control horizon, (Nu, 2); None if not ok.
    commands: np.ndarray | None = None
    delta_u: np.ndarray | None = None  # (Nu, 2) moves
    # Predicted absolute (x, y, psi_W) for k+1..k+N2, (N2, 3); None if not ok.
    predicted: np.ndarray | None = None
    cost: float = math.nan  # J of (3.22) at the optimum (plus the tail cost with the terminal constraint)
    released: tuple[str, ...] = ()  # separation bounds ("x", "y") released because already violated


@dataclass(frozen=True, slots=True)
class ConstraintLayout:
    """The QP's constraint rows, in order: the moves' rate bounds (2 Nu), the cumulative wingman
    speed command (Nu), x (N2), y (N2), the settled-pair terminal rows (4, or none)."""

    moves: slice
    speed: slice
    x: slice
    y: slice
    terminal: slice

    @classmethod
    def of(cls, control_horizon: int, horizon: int, terminal: bool) -> ConstraintLayout:
        nd = 2 * control_horizon
        speed_end = nd + control_horizon
        x_end = speed_end + horizon
        y_end = x_end + horizon
        return cls(
            slice(0, nd),
            slice(nd, speed_end),
            slice(speed_end, x_end),
            slice(x_end, y_end),
            slice(y_end, y_end + (4 if terminal else 0)),
        )


@dataclass(frozen=True, slots=True)
class TerminalTail:
    """Section 3.2.4 as imposed [RECON]: the settled-pair rows on dU, and the lag errors at k + N2
    (lag_free xi + lag_gain dU) whose quadratic form tail_cost is the cost after the horizon."""

    rows: np.ndarray  # (4, 2 Nu): rows dU = -free xi
    free: np.ndarray  # (4, n_xi)
    lag_free: np.ndarray  # (4, n_xi)
    lag_gain: np.ndarray  # (4, 2 Nu)
    tail_cost: np.ndarray  # (4, 4)


def cumulative_speed_rows(control_horizon: int) -> np.ndarray:
    """(Nu, 2 Nu): row i sums the speed moves 0..i, so V_Wc(k+i) = V_Wc(k-1) + row_i dU."""
    cum = np.zeros((control_horizon, 2 * control_horizon))
    for i in range(control_horizon):
        cum[i, 0 : 2 * (i + 1) : 2] = 1.0
    return cum


def terminal_tail(
    config: PairMpcConfig,
    a: np.ndarray,
    c: np.ndarray,
    phi: np.ndarray,
    gamma: np.ndarray,
    speed_mps: float,
    x_bar_m: float,
    y_bar_m: float,
) -> TerminalTail:
    """The terminal rows and the exact tail cost sum_{j > N2} |y_j|^2 with du = 0 after the horizon."""
    n2, n_xi = config.horizon_steps, a.shape[0]
    last = slice((n2 - 1) * n_xi, n2 * n_xi)
    settle = settled_pair_rows(config.tau_v_s, config.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
    lag = np.zeros((4, n_xi))
    for r, (state, cmd) in enumerate(LAG_PAIRS):
        lag[r, state], lag[r, cmd] = 1.0, -1.0
    tail_cost = tail_cost_matrix(a, c, config.tau_v_s, config.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
    return TerminalTail(
        settle @ gamma[last], settle @ phi[last], lag @ phi[last], lag @ gamma[last], tail_cost
    )


class PairMpc:
    """The wingman's MPC for one linearisation (V_bar, x_bar, y_bar); QP built once here."""

    def __init__(self, config: PairMpcConfig, speed_mps: float, x_bar_m: float, y_bar_m: float) -> None:
        for name, value in (("speed_mps", speed_mps), ("x_bar_m", x_bar_m), ("y_bar_m", y_bar_m)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        self.config = p = config
        self.speed_mps, self.x_bar_m, self.y_bar_m = float(speed_mps), float(x_bar_m), float(y_bar_m)
        a_c, b_c, c_c = linear_pair_model(p.tau_v_s, p.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
        a1, b1 = zoh(a_c, b_c, p.sample_time_s)
        self.a1, self.b1, self.c1 = a1, b1, c_c
        a, b, c = velocity_form_model(a1, b1, c_c)
        bw = b[:, :2]  # decisions: the wingman's du only; the leader's du is 0 (held disturbance)
        n2, nu = p.horizon_steps, p.control_horizon_steps
        self.n_xi = n_xi = a.shape[0]
        self.phi, self.gamma = phi, gamma = prediction_matrices(a, bw, n2, nu)
        c_big = np.kron(np.eye(n2), c)
        self.psi = c_big @ phi  # (4 N2, n_xi)
        self.g = c_big @ gamma  # (4 N2, 2 Nu)
        self.n_decisions = nd = 2 * nu
        self.layout = ConstraintLayout.of(nu, n2, p.terminal_constraint)
        x_idx = np.arange(n2) * n_xi + X_INDEX  # state x in each predicted xi
        y_idx = np.arange(n2) * n_xi + Y_INDEX
        self._x_free, self._y_free = phi[x_idx], phi[y_idx]
        hessian = 2.0 * (self.g.T @ self.g + p.effort_weight * np.eye(nd))
        self._q_matrix = 2.0 * self.g.T @ self.psi  # q = this @ xi
        rows = [np.eye(nd), cumulative_speed_rows(nu), gamma[x_idx], gamma[y_idx]]
        self.tail: TerminalTail | None = None
        if p.terminal_constraint:
            self.tail = tail = terminal_tail(p, a, c, phi, gamma, speed_mps, x_bar_m, y_bar_m)
            rows.append(tail.rows)
            hessian = hessian + 2.0 * tail.lag_gain.T @ tail.tail_cost @ tail.lag_gain
            self._q_matrix = self._q_matrix + 2.0 * tail.lag_gain.T @ tail.tail_cost @ tail.lag_free
        a_con = np.vstack(rows)
        self._du_max = du_max = np.tile([p.max_delta_speed_mps, p.max_delta_heading_rad], nu)
        m = a_con.shape[0]
        self._lower = np.concatenate([-du_max, np.full(m - nd, -np.inf)])
        self._upper = np.concatenate([du_max, np.full(m - nd, np.inf)])
        self.qp = SparseQp(
            sp.csc_matrix(hessian), np.zeros(nd), sp.csc_matrix(a_con), self._lower, self._upper
        )

    def xi(
        self, meas: PairMeasurement, wing_cmd_prev: tuple[float, float], leader_cmd: tuple[float, float]
    ) -> np.ndarray:
        """Augmented deviation state: headings relative to the wingman's course (wrapped)."""
        psi0 = meas.wing_heading_rad
        vb = self.speed_mps
        return np.array(
            [
                meas.x_m - self.x_bar_m,
                meas.wing_speed_mps - vb,
                meas.leader_speed_mps - vb,
                meas.y_m - self.y_bar_m,
                0.0,
                wrap_rad(meas.leader_heading_rad - psi0),
                wing_cmd_prev[0] - vb,
                wrap_rad(wing_cmd_prev[1] - psi0),
                leader_cmd[0] - vb,
                wrap_rad(leader_cmd[1] - psi0),
            ]
        )

    def bounds(
        self, meas: PairMeasurement, wing_speed_cmd_prev: float, xi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """(l, u) of this solve's constraint rows, and the separation bounds released."""
        p, rows = self.config, self.layout
        lower, upper = self._lower.copy(), self._upper.copy()
        if p.min_speed_mps is not None:
            lower[rows.speed] = p.min_speed_mps - wing_speed_cmd_prev
        if p.max_speed_mps is not None:
            upper[rows.speed] = p.max_speed_mps - wing_speed_cmd_prev
        # A bound the pair already violates cannot be restored within a sample: released until
        # it holds again (the "Recovery" of the module docstring).
        released = []
        if meas.x_m >= p.min_separation_x_m:
            lower[rows.x] = (p.min_separation_x_m - self.x_bar_m) - self._x_free @ xi
        else:
            released.append("x")
        if meas.y_m >= p.min_separation_y_m:
            lower[rows.y] = (p.min_separation_y_m - self.y_bar_m) - self._y_free @ xi
        else:
            released.append("y")
        if self.tail is not None:
            t = -(self.tail.free @ xi)
            lower[rows.terminal], upper[rows.terminal] = t, t
        # A start outside the speed envelope: no move can reach it in one step -> the bounds
        # cross; let the solver report infeasibility rather than OSQP refusing l > u.
        return lower, np.maximum(upper, lower), tuple(released)

    def plan_cost(self, xi: np.ndarray, moves: np.ndarray) -> float:
        """J of (3.22) for the flat moves dU from xi, plus the tail cost with the terminal rows."""
        y_pred = self.psi @ xi + self.g @ moves
        cost = float(y_pred @ y_pred + self.config.effort_weight * moves @ moves)
        if self.tail is not None:
            e = self.tail.lag_free @ xi + self.tail.lag_gain @ moves
            cost += float(e @ self.tail.tail_cost @ e)
        return cost

    def predicted_separations(self, xi: np.ndarray, moves: np.ndarray, wing_heading_rad: float) -> np.ndarray:
        """(N2, 3) absolute (x, y, psi_W) predicted for k+1..k+N2 under the flat moves dU."""
        states = (self.phi @ xi + self.gamma @ moves).reshape(self.config.horizon_steps, self.n_xi)
        return np.column_stack(
            [
                states[:, X_INDEX] + self.x_bar_m,
                states[:, Y_INDEX] + self.y_bar_m,
                states[:, WING_HEADING_INDEX] + wing_heading_rad,
            ]
        )

    def solve(
        self, meas: PairMeasurement, wing_cmd_prev: tuple[float, float], leader_cmd: tuple[float, float]
    ) -> PairMpcSolution:
        """One receding-horizon solve. Never raises: a bad input or a failed solve gives ok=False."""
        values = (*wing_cmd_prev, *leader_cmd)
        if not (meas.is_finite() and all(math.isfinite(v) for v in values)):
            return PairMpcSolution(False, "non-finite input", 0.0)
        xi = self.xi(meas, wing_cmd_prev, leader_cmd)
        lower, upper, released = self.bounds(meas, wing_cmd_prev[0], xi)
        self.qp.update(q=self._q_matrix @ xi, l=lower, u=upper)
        res = self.qp.solve()
        if not res.ok or res.x is None:
            return PairMpcSolution(False, res.status, res.solve_ms, released=released)
        # OSQP meets bounds to its tolerance; clip the moves so the rate limits hold exactly.
        du_max = self._du_max.reshape(-1, 2)
        du = np.clip(res.x.reshape(-1, 2), -du_max, du_max)
        commands = np.array(wing_cmd_prev, dtype=float) + np.cumsum(du, axis=0)
        commands[:, 1] = [wrap_rad(v) for v in commands[:, 1]]
        moves = du.reshape(-1)
        cost = self.plan_cost(xi, moves)
        predicted = self.predicted_separations(xi, moves, meas.wing_heading_rad)
        return PairMpcSolution(True, res.status, res.solve_ms, commands, du, predicted, cost, released)
