"""The leader-wingman pair of Zhao 2012 ch. 3: its kinematics and the linear prediction model.

Method note: docs/methods/zhao2012_mpc_ch1-4.md sections 2.2-2.6 and 2.8 (equation numbers are
the thesis's). (x, y) is the LEADER's position relative to the WINGMAN in the wingman's velocity
frame (x along its velocity, y starboard; x > 0: leader ahead, y > 0: leader to the right).
- Nonlinear pair, plain floats (closed-loop simulation): relative kinematics (3.6)-(3.7) and the
  first-order speed / heading autopilots (3.13)-(3.14), one RK4 step in `pair_step`.
- Linearised pair (3.15) about straight and level flight at V_bar, psi_e = 0 and the nominal
  separation (x_bar, y_bar): state [x, V_W, V_L, y, psi_W, psi_L], input [V_Wc, psi_Wc, V_Lc,
  psi_Lc] (the last two the leader's), output [x, V_W - V_L, y, psi_W - psi_L]; used in deviation
  variables, exact for the linearisation because the nominal point is an equilibrium.
- Delta-u (velocity-form) model (3.17)-(3.18) in the Maciejowski form, and its stacked
  predictions (3.19)-(3.20). The ZOH of (3.16) is gcs.planners.quad_model.zoh.
- The terminal ingredients of section 3.2.4 as we impose them [RECON]: the rows on which the
  pair, its inputs then held, settles at the formation, and the exact cost of that settling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vehicles.frames import wrap_angle_rad as wrap_rad  # (-pi, pi]

N_STATES = 6  # [x, V_W, V_L, y, psi_W, psi_L]
N_INPUTS = 4  # [V_Wc, psi_Wc, V_Lc, psi_Lc]
N_OUTPUTS = 4  # [x - x_bar, V_W - V_L, y - y_bar, psi_W - psi_L]


# ---------------------------------------------------------------------------------------------
# Nonlinear pair: (3.6)-(3.7) and (3.13)-(3.14), plain floats (closed-loop simulation)


def relative_kinematics(
    x_m: float,
    y_m: float,
    wing_speed_mps: float,
    wing_heading_rate_radps: float,
    leader_speed_mps: float,
    heading_error_rad: float,
) -> tuple[float, float]:
    """(x', y') of the leader relative to the wingman in the wingman's frame, (3.6)-(3.7)."""
    return (
        leader_speed_mps * math.cos(heading_error_rad) - wing_speed_mps + wing_heading_rate_radps * y_m,
        leader_speed_mps * math.sin(heading_error_rad) - wing_heading_rate_radps * x_m,
    )


def autopilot_rates(
    speed_mps: float,
    heading_rad: float,
    speed_cmd_mps: float,
    heading_cmd_rad: float,
    tau_v_s: float,
    tau_psi_s: float,
) -> tuple[float, float]:
    """(V', psi') of the first-order speed and heading hold autopilots, (3.13)-(3.14).
    The heading error is wrapped, so a command across +-pi turns the short way."""
    return (speed_cmd_mps - speed_mps) / tau_v_s, wrap_rad(heading_cmd_rad - heading_rad) / tau_psi_s


@dataclass(frozen=True, slots=True)
class PairState:
    """The nonlinear pair: separations in the wingman frame, both speeds and (absolute) headings."""

    x_m: float
    y_m: float
    wing_speed_mps: float
    leader_speed_mps: float
    wing_heading_rad: float
    leader_heading_rad: float


def _pair_derivative(
    s: tuple[float, ...],
    wing_cmd: tuple[float, float],
    leader_cmd: tuple[float, float],
    tau_v_s: float,
    tau_psi_s: float,
) -> tuple[float, ...]:
    x, y, vw, vl, pw, pl = s
    dvw, dpw = autopilot_rates(vw, pw, wing_cmd[0], wing_cmd[1], tau_v_s, tau_psi_s)
    dvl, dpl = autopilot_rates(vl, pl, leader_cmd[0], leader_cmd[1], tau_v_s, tau_psi_s)
    dx, dy = relative_kinematics(x, y, vw, dpw, vl, pl - pw)
    return dx, dy, dvw, dvl, dpw, dpl


def pair_step(
    state: PairState,
    wing_cmd: tuple[float, float],
    leader_cmd: tuple[float, float],
    tau_v_s: float,
    tau_psi_s: float,
    dt_s: float,
) -> PairState:
    """One RK4 step of (3.6)-(3.7) + (3.13)-(3.14) with the commands (speed, heading) held."""
    s0 = (
        state.x_m,
        state.y_m,
        state.wing_speed_mps,
        state.leader_speed_mps,
        state.wing_heading_rad,
        state.leader_heading_rad,
    )

    def add(s: tuple[float, ...], k: tuple[float, ...], h: float) -> tuple[float, ...]:
        return tuple(a + h * b for a, b in zip(s, k))

    k1 = _pair_derivative(s0, wing_cmd, leader_cmd, tau_v_s, tau_psi_s)
    k2 = _pair_derivative(add(s0, k1, 0.5 * dt_s), wing_cmd, leader_cmd, tau_v_s, tau_psi_s)
    k3 = _pair_derivative(add(s0, k2, 0.5 * dt_s), wing_cmd, leader_cmd, tau_v_s, tau_psi_s)
    k4 = _pair_derivative(add(s0, k3, dt_s), wing_cmd, leader_cmd, tau_v_s, tau_psi_s)
    s1 = tuple(a + dt_s / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(s0, k1, k2, k3, k4))
    return PairState(*s1)


# ---------------------------------------------------------------------------------------------
# Linear model (3.15)-(3.20)


def linear_pair_model(
    tau_v_s: float, tau_psi_s: float, speed_mps: float, x_bar_m: float, y_bar_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_c, B_c, C_c) of (3.15): state [x, V_W, V_L, y, psi_W, psi_L], input [V_Wc, psi_Wc, V_Lc, psi_Lc]."""
    tv, tp = tau_v_s, tau_psi_s
    a = np.zeros((N_STATES, N_STATES))
    b = np.zeros((N_STATES, N_INPUTS))
    # x' = dV_L - dV_W + y_bar psi_W',  psi_W' = (psi_Wc - psi_W) / tau_psi
    a[0, 1], a[0, 2], a[0, 4] = -1.0, 1.0, -y_bar_m / tp
    b[0, 1] = y_bar_m / tp
    a[1, 1], b[1, 0] = -1.0 / tv, 1.0 / tv
    a[2, 2], b[2, 2] = -1.0 / tv, 1.0 / tv
    # y' = V_bar (psi_L - psi_W) - x_bar psi_W'
    a[3, 4], a[3, 5] = x_bar_m / tp - speed_mps, speed_mps
    b[3, 1] = -x_bar_m / tp
    a[4, 4], b[4, 1] = -1.0 / tp, 1.0 / tp
    a[5, 5], b[5, 3] = -1.0 / tp, 1.0 / tp
    c = np.zeros((N_OUTPUTS, N_STATES))
    c[0, 0] = 1.0
    c[1, 1], c[1, 2] = 1.0, -1.0
    c[2, 3] = 1.0
    c[3, 4], c[3, 5] = 1.0, -1.0
    return a, b, c


def velocity_form_model(
    a1: np.ndarray, b1: np.ndarray, c1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Delta-u model (3.17)-(3.18), Maciejowski form: xi = [x(k); u(k-1)], input du(k)."""
    n, m = b1.shape
    p = c1.shape[0]
    a = np.block([[a1, b1], [np.zeros((m, n)), np.eye(m)]])
    b = np.vstack([b1, np.eye(m)])
    c = np.hstack([c1, np.zeros((p, m))])
    return a, b, c


def prediction_matrices(
    a: np.ndarray, b: np.ndarray, horizon: int, control_horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Stacked STATE predictions X = [xi(k+1); ...; xi(k+N)] = Phi xi(k) + Gamma dU (3.19)-(3.20),
    dU = [du(k); ...; du(k+Nu-1)], du = 0 beyond Nu. Output predictions are (I_N kron C) X."""
    n, m = b.shape
    phi = np.zeros((horizon * n, n))
    gamma = np.zeros((horizon * n, control_horizon * m))
    power = np.eye(n)
    impulse = [b]  # A^j B
    for _ in range(horizon):
        impulse.append(a @ impulse[-1])
    for i in range(horizon):
        power = a @ power
        phi[i * n : (i + 1) * n] = power
        for j in range(min(i + 1, control_horizon)):
            gamma[i * n : (i + 1) * n, j * m : (j + 1) * m] = impulse[i - j]
    return phi, gamma


def settled_pair_rows(
    tau_v_s: float, tau_psi_s: float, speed_mps: float, x_bar_m: float, y_bar_m: float
) -> np.ndarray:
    """(4, 10) rows R with R xi = 0 iff the pair, its inputs then held, settles at the formation:
    V_Wc = V_Lc, psi_Wc = psi_Lc, and the settled separations (x, y after the lags decay, the
    integrals of (3.15) in closed form) are (x_bar, y_bar). xi = [z; u(k-1)] in deviations."""
    r = np.zeros((4, N_STATES + N_INPUTS))
    iv_w, iv_l, ip_w, ip_l = N_STATES + 0, N_STATES + 2, N_STATES + 1, N_STATES + 3
    r[0, iv_w], r[0, iv_l] = 1.0, -1.0
    r[1, ip_w], r[1, ip_l] = 1.0, -1.0
    # x_inf = x + tau_v ((V_L - V_Lc) - (V_W - V_Wc)) + y_bar (psi_Wc - psi_W)
    r[2, 0] = 1.0
    r[2, 2], r[2, iv_l], r[2, 1], r[2, iv_w] = tau_v_s, -tau_v_s, -tau_v_s, tau_v_s
    r[2, ip_w], r[2, 4] = y_bar_m, -y_bar_m
    # y_inf = y + V tau_psi ((psi_L - psi_Lc) - (psi_W - psi_Wc)) - x_bar (psi_Wc - psi_W)
    k = speed_mps * tau_psi_s
    r[3, 3] = 1.0
    r[3, 5], r[3, ip_l], r[3, 4], r[3, ip_w] = k, -k, -k, k
    r[3, ip_w] += -x_bar_m
    r[3, 4] += x_bar_m
    return r


def settled_state_from_lags(
    lag_errors: Sequence[float] | np.ndarray,
    tau_v_s: float,
    tau_psi_s: float,
    speed_mps: float,
    x_bar_m: float,
    y_bar_m: float,
) -> np.ndarray:
    """A xi on the settled manifold (inputs 0) with lag errors e = [V_W - V_Wc, V_L - V_Lc,
    psi_W - psi_Wc, psi_L - psi_Lc]: the x, y deviations that settled_pair_rows demands."""
    e0, e1, e2, e3 = (float(v) for v in lag_errors)
    xi = np.zeros(N_STATES + N_INPUTS)
    xi[1], xi[2], xi[4], xi[5] = e0, e1, e2, e3
    xi[0] = tau_v_s * (e0 - e1) + y_bar_m * e2
    xi[3] = -speed_mps * tau_psi_s * (e3 - e2) - x_bar_m * e2
    return xi


def tail_cost_matrix(
    a: np.ndarray,
    c: np.ndarray,
    tau_v_s: float,
    tau_psi_s: float,
    speed_mps: float,
    x_bar_m: float,
    y_bar_m: float,
) -> np.ndarray:
    """P (4, 4): sum_{j >= 1} |C A^j xi|^2 = e' P e for xi on the settled manifold with lag errors
    e (the outputs then decay with the lags only; summed until the slowest lag is below 1e-12)."""
    basis = np.column_stack(
        [
            settled_state_from_lags(np.eye(4)[k], tau_v_s, tau_psi_s, speed_mps, x_bar_m, y_bar_m)
            for k in range(4)
        ]
    )
    # Outputs do not depend on a common offset of the inputs, so basis columns with u = 0 span it.
    p = np.zeros((4, 4))
    m = basis
    for _ in range(1_000_000):  # geometric decay: ~ 30 tau_max / Ts terms
        m = a @ m
        y = c @ m
        p += y.T @ y
        if np.abs(y).max() < 1e-12:
            break
    return p
