"""Robust feedback linearization: the onboard bottom layer of Zhao 2012, chapter 5 (section 5.5).

Cascade (spec zhao2012_mpc_ch5-7.md section 4):
- position loop: thesis eq. 5.37 PD + eq. 5.36 exact inversion, in
  vehicles/control/translational.py (shared with nn_adaptive and smc), run every 10th call;
- attitude loop, every call, the realizable form of eq. 5.30 (spec section 4.1 [I]):
      tau_eta = M(eta) (eta_ddot_r - K_D e_dot - K_P e) + C(eta, eta_dot) eta_dot,  e = eta - eta_r,
  with the full M(eta), C(eta, eta_dot) of eq. 5.4 (vehicles/control/euler_dynamics.py, no
  small-angle approximation), tau_eta the generalized torque, mapped to body torques by
  tau_body = W^-T tau_eta (`body_torque`), then the shared saturating mixer `pid.mix`.
  With a perfect model the error obeys e_ddot + K_D e_dot + K_P e = M^-1 tau_b, tau_b the
  lumped disturbance (eq. 5.29).
  The 1 kHz path evaluates the same law in body axes: with M = W^T I W and the Euler-Lagrange
  identity C eta_dot = W^T (I W_dot eta_dot + w x I w),
      tau_body = W^-T (M u + C eta_dot) = I (W u + W_dot eta_dot) + w x I w,  u = eta_ddot_r - ...,
  which needs no 3x3 products (about 2 us less per call; tests/test_rfl.py checks it
  against `attitude_body_torque_reference`, the spelled-out M / C / body_torque form).
- thrust: the Z row of eq. 5.1 solved at the measured roll and pitch
  (`translational.tilt_compensated_thrust_n`), i.e. exact linearization of the vertical channel;
  it equals eq. 5.36's T once the attitude has reached its target.

Rates: attitude loop 1 kHz (thesis section 5.7.2 and Table 5.1 agree). Position loop 100 Hz,
the section 5.7.2 text value, not Table 5.1's 50 Hz: the SITL physics runs at 400 Hz and
setpoints arrive at ~50 Hz, so 100 Hz halves the loop's sample delay for no cost worth
mentioning (the position step is ~7 us every 10 ms).

Reference: eta_r = (roll, pitch) from the position loop and the yaw target; eta_dot_r = the
position loop's roll/pitch rate feed-forward (the finite-differenced tilt of the reference's
feed-forward acceleration, translational.py) and the yaw-rate feed-forward; eta_ddot_r = 0 (the
uplink carries position and velocity only, spec section 4.2 [I]). Yaw error wrapped to [-pi, pi].
Rate limits (FlightLimits.max_roll_pitch_rate_radps, max_yaw_rate_radps): each angle error is
clamped to K_D rate_max / K_P, so on a large step the PD settles on e_dot = -K_P e / K_D =
rate_max instead of demanding a rate the vehicle cannot stop from (project choice; the
thesis's steps are small). A clamped PD on a double integrator stays globally stable.
A non-finite estimate (NaN attitude or rates) repeats the last valid command (idle rotors if
there was none since reset): one bad sample at 1 kHz is then harmless, and no NaN ever reaches
the rotors; a persistent one is the autopilot's failsafe to handle.
Gimbal lock: pitch is clamped to +-80 deg (euler_dynamics.PITCH_MODEL_LIMIT_RAD) inside the
model terms (W^-T and M^-1 divide by cos(pitch)); the tilt limit keeps a flying vehicle far
from it.

Gains: K_P = diag(100, 100, 196) 1/s^2, K_D = diag(20, 20, 30) 1/s, the thesis's chapter 6
values (chapter 5 gives none; spec section 4.1). Analysis with the Hummingbird's motor lag
(tau_m = 0.05 s, vehicles/quadcopter.py): one channel becomes tau_m s^3 + s^2 + K_D s + K_P,
roots -6.4 and -6.8 +- 16.3j for roll/pitch (damping 0.38 of the pair) and -7.8, -6.1 +- 21.6j
for yaw. Stable (Routh: K_D > tau_m K_P holds with margin 4x for roll/pitch, 3x for yaw), the
slowest pole is 6.4 rad/s instead of the nominal 10; it dominates, so a small attitude step
(measured on the full model) rises to 90 % in 0.34 s without overshoot. Lowering K_P to damp the
complex pair would lower that slow pole too, so the thesis gains are kept; the position loop
is designed around the 6.4 rad/s pole (translational.py).

Measured on the full model (tests/test_rfl.py, vehicles/control/closed_loop.py), 1 m/s 1-cosine
gust: position error RMS / max 0.048 / 0.083 m on the step reference (after 5 s), 0.044 /
0.084 m on the circle, 0.044 / 0.079 m on the helix (0.020 m RMS without the gust); a 3 m
position step settles within 5 cm in 3.5 s; a 3.1 rad yaw step saturates the yaw torque
(~13 rad/s^2 authority), overshoots the 3.5 rad/s yaw-rate limit by 7 % and moves the vehicle
0.05 m. Cost: ~3.3 us per update call (CPython 3.11, replayed helix inputs as
benchmarks/bench_models.py section 2; the mixer ~1.0 us and the 100 Hz position loop ~0.5 us of
it): per-call constants and the target's fields are unpacked from one tuple each, refreshed when
the limits or the target change.

Robustness certificate (eq. 5.34-5.35): `certify_attitude_gains` finds P > 0, lambda >= 0 with
    [[A^T P + P A + alpha P + lambda r^2 I,  P B], [B^T P,  -lambda I]] <= 0,
A = [[0, I], [-K_P, -K_D]] (the realizable form) and the perturbation g = M^-1 tau_b entering
the acceleration rows (B = [0; I]) with |g| <= r |(e, e_dot)|; B = I (the thesis's literal
form, a perturbation on every state) is available too. Then V = x^T P x decays at least at rate
alpha for every such g. The LMI is homogeneous in (P, lambda), so lambda = 1 without loss, and
by the Schur complement it holds iff the Riccati inequality
    (A + alpha/2 I)^T P + P (A + alpha/2 I) + P B B^T P + r^2 I <= 0
has a solution; we solve the equality with r^2 I + eps I (scipy.linalg.solve_continuous_are with
R = -I), which exists iff r < 1 / |(sI - A - alpha/2 I)^-1 B|_inf (bounded-real lemma).
Chosen alpha = 2 1/s (V halves in 0.35 s, well inside the 10 rad/s nominal poles): the largest
certified r is 17.8 rad/s^2 per unit of |(e, e_dot)| (acceleration rows) and 0.80 for the
literal B = I form (`max_certified_r`, tests/test_rfl.py). The certificate is for the model
without motor lag, as in the thesis; the motor lag is checked by the pole analysis above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.control.euler_dynamics import (
    GRAVITY_MPS2,
    body_torque,
    coriolis_matrix,
    inertia_matrix,
    mat_vec,
)
from vehicles.control.euler_dynamics import attitude_state as _attitude_state
from vehicles.control.euler_dynamics import body_torque_from_euler_accel as _body_torque
from vehicles.control.pid import mix
from vehicles.control.setpoint import FlightLimits, Setpoint
from vehicles.control.translational import TranslationalGains, TranslationalLoop
from vehicles.quadcopter import QuadParams

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_sin, _cos, _atan2, _asin, _isfinite = math.sin, math.cos, math.atan2, math.asin, math.isfinite


@dataclass(frozen=True)
class AttitudeGains:
    """Diagonal attitude PD gains (roll, pitch, yaw)."""

    k_p: tuple[float, float, float] = (100.0, 100.0, 196.0)  # 1/s^2 (thesis 6.5.2)
    k_d: tuple[float, float, float] = (20.0, 20.0, 30.0)  # 1/s

    def __post_init__(self) -> None:
        if len(self.k_p) != 3 or len(self.k_d) != 3:
            raise ValueError("k_p and k_d need one value per attitude axis")
        for v in (*self.k_p, *self.k_d):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"attitude gains must be finite and > 0, got {self.k_p}, {self.k_d}")


class RobustFeedbackLinearization:
    """Zhao 2012 ch. 5 bottom layer. State: the position-loop divider and the last attitude target."""

    inner_rate_hz = 1000.0
    position_divider = 10  # position loop at 100 Hz

    def __init__(
        self,
        params: QuadParams,
        limits: FlightLimits | None = None,
        gains: AttitudeGains | None = None,
        translational_gains: TranslationalGains | None = None,
    ) -> None:
        self.params = params
        self.gains = gains or AttitudeGains()
        self.translational = TranslationalLoop(params, limits, translational_gains)
        self._tick = 0
        self._set_target(self.translational.last_target)
        self._last_out = mix(0.0, 0.0, 0.0, 0.0, params)
        self._kp = self.gains.k_p
        self._kd = self.gains.k_d
        self._inertia = (params.ixx_kgm2, params.iyy_kgm2, params.izz_kgm2)  # fixed at construction
        self._mass = params.mass_kg
        self._set_clamps(self.translational.limits)

    @property
    def limits(self) -> FlightLimits:
        return self.translational.limits

    @limits.setter
    def limits(self, value: FlightLimits) -> None:
        self.translational.limits = value

    @property
    def last_velocity_sp(self):
        return self.translational.last_velocity_sp

    @property
    def last_target(self):
        return self._target

    def reset(self, yaw_rad: float) -> None:
        self.translational.reset(yaw_rad)
        self._set_target(self.translational.last_target)
        self._tick = 0
        self._last_out = mix(0.0, 0.0, 0.0, 0.0, self.params)  # idle, until a valid estimate

    def hold_yaw(self, yaw_rad: float) -> None:
        self.translational.hold_yaw(yaw_rad)

    def update(
        self, position_ned_m, velocity_ned_mps, attitude_q, body_rates_radps, sp: Setpoint, dt_s: float
    ):
        """One attitude-loop tick (call at inner_rate_hz). Returns a ControlOutput."""
        # Euler angles (pitch clamped, module docstring) and eta_dot = W^-1 w.
        phi, theta, psi, sph, cph, sth, cth, dphi, dtheta, dpsi = _attitude_state(
            attitude_q, body_rates_radps
        )
        wx, wy, wz = body_rates_radps
        tick = self._tick
        if tick % self.position_divider == 0:
            self._set_target(
                self.translational.update(
                    position_ned_m, velocity_ned_mps, psi, sp, dt_s * self.position_divider
                )
            )
            lim = self.translational.limits
            if lim is not self._clamp_limits:
                self._set_clamps(lim)  # limits are assignable: refresh the error clamps
        self._tick = tick + 1
        if not _isfinite(phi + theta + psi + dphi + dtheta + dpsi):
            return self._last_out  # a NaN estimate: hold the last valid command (docstring)

        kp1, kp2, kp3, kd1, kd2, kd3, c1, c2, c3, ixx, iyy, izz, mass = self._const
        roll_r, pitch_r, yaw_r, roll_rate_r, pitch_rate_r, yaw_rate_r, acc_down = self._tgt
        e1 = phi - roll_r
        e2 = theta - pitch_r
        e3 = (psi - yaw_r + _PI) % _TWO_PI - _PI
        # Clamp the angle errors so the PD heads for at most the rate limit (docstring).
        e1 = -c1 if e1 < -c1 else c1 if e1 > c1 else e1
        e2 = -c2 if e2 < -c2 else c2 if e2 > c2 else e2
        e3 = -c3 if e3 < -c3 else c3 if e3 > c3 else e3
        u1 = -kd1 * (dphi - roll_rate_r) - kp1 * e1
        u2 = -kd2 * (dtheta - pitch_rate_r) - kp2 * e2
        u3 = -kd3 * (dpsi - yaw_rate_r) - kp3 * e3

        # tau_body = W^-T (M u + C eta_dot), evaluated in body axes (derivation in
        # euler_dynamics.body_torque_from_euler_accel); tests/test_rfl.py checks it against
        # euler_dynamics's M, C and body_torque to rounding on random states.
        tx, ty, tz = _body_torque(
            u1, u2, u3, sph, cph, sth, cth, dphi, dtheta, dpsi, wx, wy, wz, ixx, iyy, izz
        )
        # Thrust: Z row of eq. 5.1 at the measured attitude (translational.tilt_compensated_thrust_n).
        c = cph * cth
        c = 0.5 if c < 0.5 else c
        thrust = mass * (GRAVITY_MPS2 - acc_down) / c
        out = mix(thrust if thrust > 0.0 else 0.0, tx, ty, tz, self.params)
        self._last_out = out
        return out

    def _set_clamps(self, lim: FlightLimits) -> None:
        kp, kd = self._kp, self._kd
        rp = lim.max_roll_pitch_rate_radps
        self._clamps = (kd[0] * rp / kp[0], kd[1] * rp / kp[1], kd[2] * lim.max_yaw_rate_radps / kp[2])
        self._clamp_limits = lim
        # Every per-call constant in one tuple, unpacked at once by `update`.
        self._const = (*kp, *kd, *self._clamps, *self._inertia, self._mass)

    def _set_target(self, tgt) -> None:
        self._target = tgt
        self._tgt = tgt.attitude_loop_fields()  # once per position-loop step, not per call


def attitude_body_torque_reference(phi, theta, eta_dot, u, ixx, iyy, izz):
    """tau_body = W^-T (M(eta) u + C(eta, eta_dot) eta_dot), spelled out with euler_dynamics (tests)."""
    m = inertia_matrix(phi, theta, ixx, iyy, izz)
    dphi, dtheta, dpsi = eta_dot
    c = coriolis_matrix(phi, theta, dphi, dtheta, dpsi, ixx, iyy, izz)
    mu = mat_vec(m, u)
    ce = mat_vec(c, eta_dot)
    return body_torque(phi, theta, (mu[0] + ce[0], mu[1] + ce[1], mu[2] + ce[2]))


# ------------------------------------------------------------------ robustness certificate (eq. 5.35)


@dataclass(frozen=True)
class Certificate:
    """A feasible point of LMI (5.35): V = x^T P x decays at rate >= alpha for |g| <= r |x|."""

    p_matrix: object  # numpy (6, 6), symmetric positive definite
    lam: float
    r: float
    alpha: float
    lmi: object  # numpy: the LMI matrix at (P, lambda), negative semidefinite
    max_lmi_eigenvalue: float
    min_p_eigenvalue: float


def _closed_loop(kp, kd):
    import numpy as np

    kp_m = np.diag(np.asarray(kp, dtype=float))
    kd_m = np.diag(np.asarray(kd, dtype=float))
    n = kp_m.shape[0]
    return np.block([[np.zeros((n, n)), np.eye(n)], [-kp_m, -kd_m]]), n


def certify_attitude_gains(kp, kd, r: float, alpha: float, full_state_disturbance: bool = False):
    """P > 0 and lambda >= 0 satisfying LMI (5.35) for A = [[0, I], [-K_P, -K_D]], or None.

    kp, kd: the diagonal gains (any number of axes). r: the bound |g| <= r |(e, e_dot)| on the
    lumped perturbation (rad/s^2 per unit state norm when it enters the acceleration rows, the
    default; `full_state_disturbance=True` is the thesis's literal g on every state).
    alpha: the guaranteed decay rate of V, 1/s.
    """
    import numpy as np
    import scipy.linalg as sl

    if not (math.isfinite(r) and r >= 0.0 and math.isfinite(alpha) and alpha >= 0.0):
        raise ValueError("r and alpha must be finite and >= 0")
    a, n = _closed_loop(kp, kd)
    b = np.eye(2 * n) if full_state_disturbance else np.vstack([np.zeros((n, n)), np.eye(n)])
    a_alpha = a + 0.5 * alpha * np.eye(2 * n)
    if np.max(np.linalg.eigvals(a_alpha).real) >= 0.0:
        return None  # the nominal loop does not even decay at rate alpha
    lam = 1.0  # the LMI is homogeneous in (P, lambda)
    # Margin eps: the solved Riccati equality then makes the LMI strictly negative definite.
    eps = 1e-9 * max(1.0, r * r)
    q = (lam * r * r + eps) * np.eye(2 * n)
    try:
        p = sl.solve_continuous_are(a_alpha, b, q, -lam * np.eye(b.shape[1]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(p)):
        return None
    p = 0.5 * (p + p.T)
    lmi = np.block(
        [
            [a.T @ p + p @ a + alpha * p + lam * r * r * np.eye(2 * n), p @ b],
            [b.T @ p, -lam * np.eye(b.shape[1])],
        ]
    )
    p_min = float(np.min(np.linalg.eigvalsh(p)))
    lmi_max = float(np.max(np.linalg.eigvalsh(0.5 * (lmi + lmi.T))))
    scale = max(1.0, float(np.max(np.abs(lmi))))
    if p_min <= 0.0 or lmi_max > 1e-9 * scale:
        return None  # not the stabilizing solution: r is beyond what the gains certify
    return Certificate(p, lam, float(r), float(alpha), lmi, lmi_max, p_min)


def max_certified_r(
    kp, kd, alpha: float, full_state_disturbance: bool = False, rel_tol: float = 1e-4
) -> float:
    """Largest r for which `certify_attitude_gains` succeeds (bisection)."""
    lo, hi = 0.0, 1.0
    while certify_attitude_gains(kp, kd, hi, alpha, full_state_disturbance) is not None:
        lo, hi = hi, 2.0 * hi
        if hi > 1e6:
            return math.inf
    if certify_attitude_gains(kp, kd, lo, alpha, full_state_disturbance) is None:
        return 0.0
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if certify_attitude_gains(kp, kd, mid, alpha, full_state_disturbance) is not None:
            lo = mid
        else:
            hi = mid
    return lo
