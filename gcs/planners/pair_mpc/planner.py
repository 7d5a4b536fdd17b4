"""Leader-wingman pair MPC of Zhao 2012, thesis chapter 3 (spec zhao2012_mpc_ch1-4.md section 2).

Each wingman carries its own MPC that keeps it at the nominal separation (x_bar, y_bar) from the
leader, in the wingman's velocity frame; the GCS commands the leader (speed and heading) and the
wingman's MPC treats those commands as measured disturbances (thesis Fig. 3.2, spec 2.5).

Model (all equation numbers are the thesis's):
- Relative kinematics (3.6)-(3.7): (x, y) = position of the LEAD relative to the WING in the
  wing's rotating frame (x along the wing's velocity, y starboard; x > 0: leader ahead, y > 0:
  leader to the right):
      x' = V_L cos(psi_e) - V_W + psi_W' y,   y' = V_L sin(psi_e) - psi_W' x,   psi_e = psi_L - psi_W.
- First-order speed / heading autopilots (3.13)-(3.14), the same form for leader and wingman:
      V' = (V_c - V) / tau_v,   psi' = (psi_c - psi) / tau_psi.
  `relative_kinematics`, `autopilot_rates` and `pair_step` (RK4) are these, for closed-loop
  simulation of the nonlinear pair.
- Linearised pair model (3.15) about straight and level flight at V_bar with psi_e = 0 and the
  nominal separation (x_bar, y_bar); state [x, V_W, V_L, y, psi_W, psi_L], input
  [V_Wc, psi_Wc, V_Lc, psi_Lc] (the last two are the leader's, measured disturbances), output
  C_c x = [x, V_W - V_L, y, psi_W - psi_L] (spec 2.5: the reconstructed A_c, B_c; C_c survives).
  We use it in deviation variables (x - x_bar, V - V_bar, y - y_bar, psi - psi_0), which is exact
  for the linearisation because the nominal point is an equilibrium; the outputs
  [x - x_bar, V_W - V_L, y - y_bar, psi_W - psi_L] are driven to w = 0 (spec 2.5 [INFER]).
  Headings are taken relative to the wingman's current course psi_0 at every solve and wrapped to
  (-pi, pi] (vehicles.frames.wrap_angle_rad), so nothing depends on the absolute heading (and a
  wrap at +-pi is harmless).
- Zero-order hold at Ts (MATLAB c2d, (3.16)): gcs.planners.quad_model.zoh.
- Delta-u (velocity-form) prediction model (3.17)-(3.20), in the Maciejowski form the spec allows
  (section 2.6): xi(k) = [z(k); u(k-1)], xi+ = [[A1, B1], [0, I]] xi + [B1; I] du, y = [C1, 0] xi.
  The decisions are the wingman's dV_Wc, dpsi_Wc over Nu steps (du = 0 beyond Nu); the leader's
  commands enter u(k-1) at their current value and stay there over the horizon (du_L = 0: held
  measured disturbances, spec 2.7 [INFER]).
- QP (3.21)-(3.24): J = sum_{i=1}^{N2} |y(k+i)|^2 + lambda sum_{i<Nu} |du(k+i)|^2 (unweighted outputs,
  as printed; N1 = 1), subject to |dV_Wc| <= dV_max, |dpsi_Wc| <= dpsi_max (bounds on the decision
  variables), x(k+i) >= x_min and y(k+i) >= y_min at every predicted step i = 1..N2 (half-planes),
  optionally V_min <= V_Wc <= V_max (project addition: a plane's airspeed envelope, spec silent)
  and optionally the terminal equality of section 3.2.4 (below). Condensed form: with
  Y = Psi xi + G dU, P = 2 (G'G + lambda I), q = 2 G' Psi xi. P and the constraint matrix depend
  only on the linearisation (tau_v, tau_psi, V_bar, x_bar, y_bar), so the OSQP problem
  (gcs.planners.qp.SparseQp) is built once per linearisation and each solve only updates q, l, u
  (warm-started). The planner rebuilds only when V_bar or the nominal separation changes.
- Terminal equality (section 3.2.4, spec 2.8; option `terminal_constraint`). The thesis writes
  x(k + Hp) = 0 and argues J(t+1) <= J(t) - q(t) by shifting the last plan and appending du = 0,
  "which keeps x = 0". Taken literally on our state that needs the wingman's first-order lags AT
  their commands at k + N2, i.e. a dead-beat plan: with Nu = 3 the 6 rows fix the 6 moves and a
  1 cm x error already needs dV = +1.3, -2.5, +1.2 m/s (measured), infeasible under any rate
  limit. We impose instead what the argument needs [RECON]: the predicted pair, its inputs held
  after the horizon, SETTLES at the formation (`settled_pair_rows`, 4 rows: V_Wc = V_Lc,
  psi_Wc = psi_Lc, and the settled x, y, closed-form integrals of (3.15), equal to x_bar, y_bar),
  and the cost gets the exact tail sum_{j > N2} |y_j|^2 of that settling (`tail_cost_matrix`, a
  quadratic form in the lag errors, which decay). J is then the infinite-horizon cost of the plan
  and the shifting argument is exact for the nominal model: J(t+1) <= J(t) - q(t) (tested). The
  leader's lags need not have settled (their decay is in the tail). Still restrictive: within Nu
  moves the wingman's commands must reach the leader's, so the 60 deg step (3 x 0.07 rad) is
  infeasible with it and the planner falls back (below); hence off by default, as the section
  3.2.5 run does not say it used it.
- Recovery [project choice]: a separation bound the pair already violates (x < x_min or
  y < y_min measured) cannot be restored within one sample, so as a hard row it would keep the QP
  infeasible for ever and leave the wingman on the fallbacks, out of formation (measured: stuck at
  x = 5.4 m, y = -2.2 m after a turn toward the wingman in the scaled mission). While violated,
  that bound is released (its rows get l = -inf; `PairMpcSolution.released`,
  last_info.extra[id]["released"]) and the MPC steers back to (x_bar, y_bar); it is imposed again
  as soon as it holds. A turn toward the wingman is the case: y >= y_min is infeasible under the
  heading rate limit (the wingman cannot turn 60 deg as fast as its leader), the planner falls
  back, the bound is lost, then released, and the pair recovers (tested).

Numbers (PairMpcParams defaults, the thesis's section 3.2.5 case): tau_v 5 s, tau_psi 0.75 s,
Ts 0.2 s, Nu 3, N2 20, |dV_c| <= 0.2 m/s per step, |dpsi_c| <= 0.07 rad per step, x_min = y_min
= 1 m. lambda is not given by the thesis (spec 2.7 GAP): 0.5, inside the proposed 0.1-1 range,
chosen because the rate limits then bind only in the transient (Fig. 3.4) and the pair settles
within the claim-3 time (tests/test_pair_mpc.py).

Planner adapter (`PairMpcPlanner`, the planner interface of the issue-5 contract):
- The leader is reference.groups[0].leader_id; the GCS streams it its commands as a velocity
  setpoint: reference.leader_speed_mps along reference.leader_yaw_rad horizontally (a plane given
  velocity only flies course and speed), plus a vertical velocity from a P term that holds the
  altitude of reference.leader_position_ned_m (gain 0.5 1/s on our plane's 1 s climb lag gives a
  damping ratio 0.71; limited to 2 m/s, PX4's FW_T_SINK_R_SP; project choices).
- Every other vehicle is a wingman of the leader. Its nominal separation comes from the slots:
  wingman slot - leader slot = (-x_bar, -y_bar) in the formation frame (slots_ned_m are rotated by
  leader_yaw_rad, so they are rotated back by it). Its measurement: course = atan2(v_e, v_n),
  speed = horizontal ground speed (the velocity frame of (3.1)); the leader's likewise; (x, y) =
  the leader's horizontal position relative to the wingman in the wingman's velocity frame. Its
  command V_Wc along psi_Wc goes out as a velocity setpoint with the same altitude hold (the
  leader's altitude plus the slot's down offset).
- Fallbacks when a solve fails (infeasible, solver trouble, a NaN measurement, a lost leader):
  1. "previous_plan": the next move of the last successful plan (at most Nu - 1 such steps);
  2. "terminal_law": the terminal law of the pair, i.e. match the leader's commands (the
     equilibrium the terminal set describes), moved there within the rate limits;
  3. "hold": repeat the last command (when the leader's commands are not finite).
  Each step's fallbacks are in last_info.fallbacks.
- last_info.predicted_ned_m: the leader's path predicted with its autopilot model (3.13)-(3.14) and
  its commands; each wingman's path = the leader's prediction minus the predicted separation
  rotated from the wingman's predicted course into NED.
A speed below MIN_COURSE_SPEED_MPS has no course (a vehicle on the ground, a hovering quad): the
measurement is then refused (fallback), since (3.1) needs the velocity frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from gcs.planners.base import PlannerStepInfo, SetpointCommand, VehicleObservation
from gcs.planners.qp import SparseQp
from gcs.planners.quad_model import zoh
from vehicles.frames import wrap_angle_rad as wrap_rad  # (-pi, pi]

MIN_COURSE_SPEED_MPS = 0.5  # below this the course (velocity frame) is undefined
ALTITUDE_GAIN_PER_S = 0.5  # altitude-hold P term (module docstring)
MAX_VERTICAL_SPEED_MPS = 2.0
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


def _pair_derivative(s: tuple, wing_cmd: tuple, leader_cmd: tuple, tau_v_s: float, tau_psi_s: float) -> tuple:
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

    def add(s, k, h):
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
    lag_errors, tau_v_s: float, tau_psi_s: float, speed_mps: float, x_bar_m: float, y_bar_m: float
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


# ---------------------------------------------------------------------------------------------
# The pair MPC


@dataclass(frozen=True, slots=True)
class PairMpcParams:
    """Thesis section 3.2.5 numbers (module docstring); speeds in m/s, headings in rad."""

    tau_v_s: float = 5.0
    tau_psi_s: float = 0.75
    sample_time_s: float = 0.2
    horizon_steps: int = 20
    control_horizon_steps: int = 3
    effort_weight: float = 0.5
    max_delta_speed_mps: float = 0.2
    max_delta_heading_rad: float = 0.07
    min_separation_x_m: float = 1.0
    min_separation_y_m: float = 1.0
    terminal_constraint: bool = False
    max_speed_mps: float | None = None
    min_speed_mps: float | None = None

    def __post_init__(self) -> None:
        for name in ("tau_v_s", "tau_psi_s", "sample_time_s", "max_delta_speed_mps", "max_delta_heading_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.effort_weight) and self.effort_weight >= 0):
            raise ValueError(f"effort_weight must be >= 0, got {self.effort_weight!r}")
        for name in ("min_separation_x_m", "min_separation_y_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")
        nu, n2 = self.control_horizon_steps, self.horizon_steps
        if not (isinstance(nu, int) and isinstance(n2, int) and 1 <= nu <= n2):
            raise ValueError(f"need integers 1 <= control_horizon_steps <= horizon_steps, got {nu}, {n2}")
        lo, hi = self.min_speed_mps, self.max_speed_mps
        for value in (lo, hi):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"speed limits must be finite and >= 0, got {value!r}")
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"min_speed_mps {lo} > max_speed_mps {hi}")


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


class PairMpc:
    """The wingman's MPC for one linearisation (V_bar, x_bar, y_bar); QP built once here."""

    def __init__(self, params: PairMpcParams, speed_mps: float, x_bar_m: float, y_bar_m: float) -> None:
        for name, value in (("speed_mps", speed_mps), ("x_bar_m", x_bar_m), ("y_bar_m", y_bar_m)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        self.params = p = params
        self.speed_mps, self.x_bar_m, self.y_bar_m = float(speed_mps), float(x_bar_m), float(y_bar_m)
        a_c, b_c, c_c = linear_pair_model(p.tau_v_s, p.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
        a1, b1 = zoh(a_c, b_c, p.sample_time_s)
        self.a1, self.b1, self.c1 = a1, b1, c_c
        a, b, c = velocity_form_model(a1, b1, c_c)
        bw = b[:, :2]  # decisions: the wingman's du only; the leader's du is 0 (held disturbance)
        n2, nu = p.horizon_steps, p.control_horizon_steps
        self.n_xi = n_xi = a.shape[0]
        phi, gamma = prediction_matrices(a, bw, n2, nu)
        c_big = np.kron(np.eye(n2), c)
        self.psi = c_big @ phi  # (4 N2, n_xi)
        self.g = c_big @ gamma  # (4 N2, 2 Nu)
        self.phi, self.gamma = phi, gamma
        nd = 2 * nu
        self.n_decisions = nd
        hessian = 2.0 * (self.g.T @ self.g + p.effort_weight * np.eye(nd))
        self._q_matrix = 2.0 * self.g.T @ self.psi  # q = this @ xi

        # Constraint rows: [du bounds (2Nu); cumulative V_Wc (Nu); x (N2); y (N2); settled pair (4)].
        rows = [np.eye(nd)]
        cum = np.zeros((nu, nd))
        for i in range(nu):
            cum[i, 0 : 2 * (i + 1) : 2] = 1.0
        rows.append(cum)
        x_idx = np.arange(n2) * n_xi + 0  # state x in each predicted xi
        y_idx = np.arange(n2) * n_xi + 3
        rows += [gamma[x_idx], gamma[y_idx]]
        self._x_free = phi[x_idx]
        self._y_free = phi[y_idx]
        self._tail = None
        if p.terminal_constraint:
            last = slice((n2 - 1) * n_xi, n2 * n_xi)
            settle = settled_pair_rows(p.tau_v_s, p.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
            rows.append(settle @ gamma[last])
            self._term_free = settle @ phi[last]
            # Exact tail cost sum_{j > N2} |y_j|^2 with du = 0 after the horizon (module docstring).
            lag = np.zeros((4, n_xi))
            for r, (state, cmd) in enumerate(((1, 6), (2, 8), (4, 7), (5, 9))):
                lag[r, state], lag[r, cmd] = 1.0, -1.0
            p_tail = tail_cost_matrix(a, c, p.tau_v_s, p.tau_psi_s, speed_mps, x_bar_m, y_bar_m)
            g_lag = lag @ gamma[last]
            self._tail = (lag @ phi[last], g_lag, p_tail)
            hessian = hessian + 2.0 * g_lag.T @ p_tail @ g_lag
            self._q_matrix = self._q_matrix + 2.0 * g_lag.T @ p_tail @ (lag @ phi[last])
        else:
            self._term_free = np.zeros((0, n_xi))
        a_con = np.vstack(rows)
        self._n_cum, self._n_sep = nu, n2
        m = a_con.shape[0]
        du_max = np.tile([p.max_delta_speed_mps, p.max_delta_heading_rad], nu)
        self._du_max = du_max
        lower = np.concatenate([-du_max, np.full(m - nd, -np.inf)])
        upper = np.concatenate([du_max, np.full(m - nd, np.inf)])
        self.qp = SparseQp(sp.csc_matrix(hessian), np.zeros(nd), sp.csc_matrix(a_con), lower, upper)
        self._lower, self._upper = lower, upper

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

    def solve(
        self, meas: PairMeasurement, wing_cmd_prev: tuple[float, float], leader_cmd: tuple[float, float]
    ) -> PairMpcSolution:
        """One receding-horizon solve. Never raises: a bad input or a failed solve gives ok=False."""
        p = self.params
        values = (*wing_cmd_prev, *leader_cmd)
        if not (meas.is_finite() and all(math.isfinite(v) for v in values)):
            return PairMpcSolution(False, "non-finite input", 0.0)
        xi = self.xi(meas, wing_cmd_prev, leader_cmd)
        nd = self.n_decisions
        lower, upper = self._lower.copy(), self._upper.copy()
        k = nd
        v_prev = wing_cmd_prev[0]
        if p.min_speed_mps is not None:
            lower[k : k + self._n_cum] = p.min_speed_mps - v_prev
        if p.max_speed_mps is not None:
            upper[k : k + self._n_cum] = p.max_speed_mps - v_prev
        k += self._n_cum
        # A bound the pair already violates cannot be restored within a sample: released until
        # it holds again (module docstring, "Recovery").
        released = []
        if meas.x_m >= p.min_separation_x_m:
            lower[k : k + self._n_sep] = (p.min_separation_x_m - self.x_bar_m) - self._x_free @ xi
        else:
            released.append("x")
        k += self._n_sep
        if meas.y_m >= p.min_separation_y_m:
            lower[k : k + self._n_sep] = (p.min_separation_y_m - self.y_bar_m) - self._y_free @ xi
        else:
            released.append("y")
        k += self._n_sep
        if p.terminal_constraint:
            t = -(self._term_free @ xi)
            lower[k:], upper[k:] = t, t
        # A start outside the speed envelope: no move can reach it in one step -> the bounds
        # cross; let the solver report infeasibility rather than OSQP refusing l > u.
        upper = np.maximum(upper, lower)
        free_y = self.psi @ xi
        self.qp.update(q=self._q_matrix @ xi, l=lower, u=upper)
        res = self.qp.solve()
        if not res.ok:
            return PairMpcSolution(False, res.status, res.solve_ms, released=tuple(released))
        du = res.x.reshape(-1, 2)
        # OSQP meets bounds to its tolerance; clip the moves so the rate limits hold exactly.
        du = np.clip(du, -self._du_max.reshape(-1, 2), self._du_max.reshape(-1, 2))
        commands = np.array(wing_cmd_prev, dtype=float) + np.cumsum(du, axis=0)
        commands[:, 1] = [wrap_rad(v) for v in commands[:, 1]]
        dflat = du.reshape(-1)
        y_pred = free_y + self.g @ dflat
        cost = float(y_pred @ y_pred + p.effort_weight * dflat @ dflat)
        if self._tail is not None:
            lag_free, g_lag, p_tail = self._tail
            e = lag_free @ xi + g_lag @ dflat
            cost += float(e @ p_tail @ e)
        states = (self.phi @ xi + self.gamma @ dflat).reshape(p.horizon_steps, self.n_xi)
        predicted = np.column_stack(
            [states[:, 0] + self.x_bar_m, states[:, 3] + self.y_bar_m, states[:, 4] + meas.wing_heading_rad]
        )
        return PairMpcSolution(True, res.status, res.solve_ms, commands, du, predicted, cost, tuple(released))


def terminal_law(
    wing_cmd_prev: tuple[float, float], leader_cmd: tuple[float, float], params: PairMpcParams
) -> tuple[float, float]:
    """Fallback 2: move the wingman's commands toward the leader's (the terminal equilibrium),
    within the rate limits and the speed envelope."""
    dv = min(max(leader_cmd[0] - wing_cmd_prev[0], -params.max_delta_speed_mps), params.max_delta_speed_mps)
    dpsi = min(
        max(wrap_rad(leader_cmd[1] - wing_cmd_prev[1]), -params.max_delta_heading_rad),
        params.max_delta_heading_rad,
    )
    v = wing_cmd_prev[0] + dv
    if params.max_speed_mps is not None:
        v = min(v, params.max_speed_mps)
    if params.min_speed_mps is not None:
        v = max(v, params.min_speed_mps)
    return v, wrap_rad(wing_cmd_prev[1] + dpsi)


def pair_measurement(wing: VehicleObservation, leader: VehicleObservation) -> PairMeasurement | None:
    """(3.1)'s frame from two observations: None when either has no course or is not finite."""
    wp, wv = np.asarray(wing.position_ned_m, float), np.asarray(wing.velocity_ned_mps, float)
    lp, lv = np.asarray(leader.position_ned_m, float), np.asarray(leader.velocity_ned_mps, float)
    if not (
        np.all(np.isfinite(wp))
        and np.all(np.isfinite(wv))
        and np.all(np.isfinite(lp))
        and np.all(np.isfinite(lv))
    ):
        return None
    vw = math.hypot(wv[0], wv[1])
    vl = math.hypot(lv[0], lv[1])
    if vw < MIN_COURSE_SPEED_MPS or vl < MIN_COURSE_SPEED_MPS:
        return None
    psi_w = math.atan2(wv[1], wv[0])
    psi_l = math.atan2(lv[1], lv[0])
    dn, de = lp[0] - wp[0], lp[1] - wp[1]
    c, s = math.cos(psi_w), math.sin(psi_w)
    return PairMeasurement(c * dn + s * de, -s * dn + c * de, vw, vl, psi_w, psi_l)


def predict_leader_path(
    position_ned_m, speed_mps: float, heading_rad: float, cmd: tuple[float, float], params: PairMpcParams
) -> np.ndarray:
    """(N2+1, 3) NED path of the leader under its commands, (3.13)-(3.14) integrated exactly per
    sample for the speed and heading lags (trapezoidal position)."""
    dt, n2 = params.sample_time_s, params.horizon_steps
    av = math.exp(-dt / params.tau_v_s)
    ap = math.exp(-dt / params.tau_psi_s)
    out = np.empty((n2 + 1, 3))
    n, e, d = (float(v) for v in position_ned_m)
    v, psi = speed_mps, heading_rad
    out[0] = (n, e, d)
    for i in range(n2):
        v1 = cmd[0] + (v - cmd[0]) * av
        psi1 = psi + wrap_rad(cmd[1] - psi) * (1.0 - ap)
        n += 0.5 * dt * (v * math.cos(psi) + v1 * math.cos(psi1))
        e += 0.5 * dt * (v * math.sin(psi) + v1 * math.sin(psi1))
        v, psi = v1, psi1
        out[i + 1] = (n, e, d)
    return out


# ---------------------------------------------------------------------------------------------
# Planner adapter


class _Wingman:
    """Per-wingman memory: its MPC (for the current linearisation), last command and plan."""

    __slots__ = ("mpc", "key", "command", "plan", "plan_index")

    def __init__(self) -> None:
        self.mpc: PairMpc | None = None
        self.key: tuple | None = None
        self.command: tuple[float, float] | None = None  # (V_Wc, psi_Wc) last sent
        self.plan: np.ndarray | None = None  # absolute commands of the last good plan (Nu, 2)
        self.plan_index = 0  # next unused move of that plan


def _altitude_velocity(target_down_m: float, down_m: float) -> float:
    vd = ALTITUDE_GAIN_PER_S * (target_down_m - down_m)
    return min(max(vd, -MAX_VERTICAL_SPEED_MPS), MAX_VERTICAL_SPEED_MPS)


def _finite(v) -> bool:
    return v is not None and bool(np.all(np.isfinite(np.asarray(v, dtype=float))))


class PairMpcPlanner:
    """Leader + wingmen, each wingman with its own pair MPC on its leader (Zhao 2012 Fig. 3.2)."""

    def __init__(
        self, vehicle_ids: list[str], params: PairMpcParams | None = None, rate_hz: float | None = None
    ) -> None:
        if not vehicle_ids:
            raise ValueError("pair_mpc needs at least one vehicle")
        self.vehicle_ids = list(vehicle_ids)
        self.params = params or PairMpcParams()
        self.rate_hz = float(rate_hz) if rate_hz is not None else 1.0 / self.params.sample_time_s
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        self._wingmen: dict[str, _Wingman] = {}
        self._leader_command: SetpointCommand | None = None
        self.last_info = PlannerStepInfo()

    @classmethod
    def from_config(cls, vehicle_ids: list[str], config, limits=None) -> PairMpcPlanner:
        """config: rate_hz (1/Ts), tau_v_s, tau_psi_s, horizon_steps, control_horizon_steps,
        effort_weight, max_delta_speed_mps, max_delta_heading_rad, min_separation_x_m,
        min_separation_y_m, terminal_constraint, max_speed_mps, min_speed_mps. `limits` is not
        used (the speed envelope is the config's)."""
        rate = float(config.rate_hz)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"rate_hz must be positive, got {rate!r}")
        params = PairMpcParams(
            tau_v_s=float(config.tau_v_s),
            tau_psi_s=float(config.tau_psi_s),
            sample_time_s=1.0 / rate,
            horizon_steps=int(config.horizon_steps),
            control_horizon_steps=int(config.control_horizon_steps),
            effort_weight=float(config.effort_weight),
            max_delta_speed_mps=float(config.max_delta_speed_mps),
            max_delta_heading_rad=float(config.max_delta_heading_rad),
            min_separation_x_m=float(config.min_separation_x_m),
            min_separation_y_m=float(config.min_separation_y_m),
            terminal_constraint=bool(config.terminal_constraint),
            max_speed_mps=None if config.max_speed_mps is None else float(config.max_speed_mps),
            min_speed_mps=None if config.min_speed_mps is None else float(config.min_speed_mps),
        )
        return cls(vehicle_ids, params, rate)

    # -- helpers ----------------------------------------------------------------------------

    def _leader_id(self, reference) -> str:
        groups = getattr(reference, "groups", None) or ()
        if groups and groups[0].leader_id is not None:
            return groups[0].leader_id
        return self.vehicle_ids[0]  # no vehicle leader named: the first vehicle leads (documented)

    def _nominal_separation(
        self, reference, wing_id: str, leader_id: str
    ) -> tuple[float, float, float] | None:
        """(x_bar, y_bar, slot down offset) from the rotated slots, or None if a slot is missing."""
        slots = getattr(reference, "slots_ned_m", None) or {}
        if wing_id not in slots or leader_id not in slots:
            return None
        rel = np.asarray(slots[wing_id], float) - np.asarray(slots[leader_id], float)
        yaw = float(reference.leader_yaw_rad)
        c, s = math.cos(yaw), math.sin(yaw)
        fwd = c * rel[0] + s * rel[1]
        right = -s * rel[0] + c * rel[1]
        return -fwd, -right, float(rel[2])

    def _mpc_for(self, w: _Wingman, speed: float, x_bar: float, y_bar: float) -> PairMpc:
        key = (round(speed, 9), round(x_bar, 9), round(y_bar, 9))
        if w.mpc is None or w.key != key:
            w.mpc = PairMpc(self.params, speed, x_bar, y_bar)  # rebuilt only on a new linearisation
            w.key = key
            w.plan = None
        return w.mpc

    # -- step ----------------------------------------------------------------------------------

    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference
    ) -> dict[str, SetpointCommand]:
        p = self.params
        leader_id = self._leader_id(reference)
        v_lc = float(getattr(reference, "leader_speed_mps", math.nan))
        psi_lc = float(reference.leader_yaw_rad)
        leader_cmd = (v_lc, psi_lc)
        cmd_ok = math.isfinite(v_lc) and math.isfinite(psi_lc) and v_lc > 0
        lpos = getattr(reference, "leader_position_ned_m", None)
        target_down = float(lpos[2]) if _finite(lpos) else math.nan
        leader_obs = observations.get(leader_id)
        commands: dict[str, SetpointCommand] = {}
        predicted: dict[str, np.ndarray] = {}
        fallbacks: dict[str, str] = {}
        extra: dict = {}
        solve_ms = 0.0

        def vertical(obs, target):
            if obs is None or not math.isfinite(target) or not _finite(obs.position_ned_m):
                return 0.0  # no altitude known: level flight
            return _altitude_velocity(target, float(obs.position_ned_m[2]))

        # Leader: its commands, straight to it (the thesis's leader obeys the GCS unconstrained).
        leader_path = None
        if cmd_ok:
            vd = vertical(leader_obs, target_down)
            commands[leader_id] = SetpointCommand(
                velocity_ned_mps=np.array([v_lc * math.cos(psi_lc), v_lc * math.sin(psi_lc), vd])
            )
            if (
                leader_obs is not None
                and _finite(leader_obs.position_ned_m)
                and _finite(leader_obs.velocity_ned_mps)
            ):
                lv = np.asarray(leader_obs.velocity_ned_mps, float)
                speed = math.hypot(lv[0], lv[1])
                course = math.atan2(lv[1], lv[0]) if speed >= MIN_COURSE_SPEED_MPS else psi_lc
                leader_path = predict_leader_path(leader_obs.position_ned_m, speed, course, leader_cmd, p)
                predicted[leader_id] = leader_path

        for vid in self.vehicle_ids:
            if vid == leader_id:
                continue
            w = self._wingmen.setdefault(vid, _Wingman())
            obs = observations.get(vid)
            nominal = self._nominal_separation(reference, vid, leader_id)
            meas = None
            if obs is not None and leader_obs is not None:
                meas = pair_measurement(obs, leader_obs)
            if w.command is None and meas is not None:
                w.command = (meas.wing_speed_mps, meas.wing_heading_rad)  # u(k-1) at start: what it flies
            sol = None
            if meas is not None and nominal is not None and cmd_ok and w.command is not None:
                try:
                    mpc = self._mpc_for(w, v_lc, nominal[0], nominal[1])
                    sol = mpc.solve(meas, w.command, leader_cmd)
                except ValueError as err:  # e.g. a non-finite slot: no model, fall back
                    sol = PairMpcSolution(False, f"model: {err}", 0.0)
                solve_ms += sol.solve_ms
            status = "no measurement" if sol is None else sol.status
            if sol is not None and sol.ok:
                w.plan, w.plan_index = sol.commands, 1
                new_cmd = (float(sol.commands[0, 0]), float(sol.commands[0, 1]))
                extra[vid] = {
                    "cost": sol.cost,
                    "status": status,
                    "x_m": meas.x_m,
                    "y_m": meas.y_m,
                    "released": sol.released,
                }
            else:
                new_cmd = None
                if w.plan is not None and w.plan_index < len(w.plan):
                    new_cmd = (float(w.plan[w.plan_index, 0]), float(w.plan[w.plan_index, 1]))
                    w.plan_index += 1
                    fallbacks[vid] = "previous_plan"
                elif cmd_ok:
                    base = w.command if w.command is not None else leader_cmd
                    new_cmd = terminal_law(base, leader_cmd, p)
                    fallbacks[vid] = "terminal_law"
                elif w.command is not None:
                    new_cmd = w.command
                    fallbacks[vid] = "hold"
                else:
                    fallbacks[vid] = "hold"
                extra[vid] = {"status": status}
            if new_cmd is None:
                # Nothing ever known for this vehicle and no leader command: no course to give.
                # Fly on as it flies (its own velocity), if that is known.
                if obs is not None and _finite(obs.velocity_ned_mps):
                    v = np.asarray(obs.velocity_ned_mps, float)
                    commands[vid] = SetpointCommand(velocity_ned_mps=np.array([v[0], v[1], 0.0]))
                continue
            w.command = new_cmd
            target = target_down + nominal[2] if nominal is not None else target_down
            vd = vertical(obs, target)
            vc, psic = new_cmd
            commands[vid] = SetpointCommand(
                velocity_ned_mps=np.array([vc * math.cos(psic), vc * math.sin(psic), vd])
            )
            if sol is not None and sol.ok and leader_path is not None:
                predicted[vid] = _wingman_path(leader_path, obs, sol.predicted)

        # The leader when its commands are unusable: hold what it was last told (or fly on).
        if leader_id in commands:
            self._leader_command = commands[leader_id]
        else:
            fallbacks[leader_id] = "hold"
            if self._leader_command is not None:
                commands[leader_id] = self._leader_command
            elif leader_obs is not None and _finite(leader_obs.velocity_ned_mps):
                v = np.asarray(leader_obs.velocity_ned_mps, float)
                commands[leader_id] = SetpointCommand(velocity_ned_mps=np.array([v[0], v[1], 0.0]))
        self.last_info = PlannerStepInfo(
            solve_ms=solve_ms, extra=extra, predicted_ned_m=predicted, fallbacks=fallbacks
        )
        return commands


def _wingman_path(leader_path: np.ndarray, obs: VehicleObservation, predicted: np.ndarray) -> np.ndarray:
    """Wingman NED path = leader path - R(psi_W) [x, y] (first point: where it is)."""
    out = np.empty_like(leader_path)
    out[0] = np.asarray(obs.position_ned_m, float)
    x, y, psi = predicted[:, 0], predicted[:, 1], predicted[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    out[1:, 0] = leader_path[1:, 0] - (c * x - s * y)
    out[1:, 1] = leader_path[1:, 1] - (s * x + c * y)
    out[1:, 2] = out[0, 2]
    return out
