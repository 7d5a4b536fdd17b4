"""Sliding-mode multicopter controller with a PID-neural-network-tuned switching gain (Chen & Deng 2023).

Source: Y. Chen, T. Deng, "Leader-Follower UAV formation flight control based on feature
modelling", Systems Science & Control Engineering 11:1 (2023); spec
docs/methods/chen2023_leader_follower.md (section numbers below are the spec's). Labels:
[paper] = an equation that survives in the paper; [reconstruction] = the paper lost it (spec
section 7) and this is our design, motivated as stated; [project] = a project choice.

Structure: position layer -> (thrust, roll, pitch, yaw) -> attitude layer -> torques -> `mix()`.
Both layers use the same per-channel sliding-mode law (`SlidingChannel`):

- Channel model [paper eqs 2-3, 23-27]: Mn x_ddot + hn(x, x_dot) = u + rho(t), |rho| < rho_bar.
  Attitude: the three Euler channels with the FULL matrices of vehicles/control/euler_dynamics.py,
  Mn = M(eta) = W^T I W and hn = C(eta, eta_dot) eta_dot, u = tau_eta (generalized torque) [project:
  the full matrices make the nominal channels exactly decoupled, so each channel below is a unit
  double integrator plus its share of rho; the paper's scalar form is the diagonal special case].
  hn also carries the airframe's known rotational drag (QuadParams.angular_drag). rho lumps
  what the nominal model leaves out: the 0.05 s motor lag, mixer saturation, the difference
  between commanded and flown thrust. Position: per NED axis,
  Mn = 1 (per unit mass), hn = (linear drag / m) v (the airframe's known drag coefficient, with
  ground velocity for the unknown airspeed) [project, spec section 8 "hn = k_d e_dot"]; rho is
  the wind force, tilt-dependent drag and the attitude loop's lag.
- Sliding surface [paper eq 30]: s = c e1 + e2, e1 = x - x_d, e2 = x_dot - x_dot_d, c > 0.
  Written as s = x_dot - v_cmd with v_cmd = x_dot_d - c e1, and v_cmd clipped to the speed or
  rate limit [project: a saturated surface, so a 50 m step flies at the speed limit instead of
  demanding c * 50 m/s; inside the limits it is exactly eq 30].
- Control = equivalent part [paper eq 10] + reaching part:
      x_ddot_cmd = x_ddot_d - c e2  (eq 10 / Mn; 0 while v_cmd is clipped)
                   - k1 s           (the "exponential reaching law" named with eq 30 [paper, text])
                   - rho_hat * switching(s)   (the robust term, forced by eq 38 [paper])
  then u = Mn x_ddot_cmd + hn. With rho_hat in acceleration units (a bound on |Mn^-1 rho|), eq 38
  reads V_dot = s s_dot <= |s| (|Mn^-1 rho| - rho_hat) < 0 for V = s^2/2 outside the boundary
  layer (tests/test_smc.py checks it on a channel with a known disturbance).
- switching(s) [reconstruction of the lost "fast piecewise power approach factor", spec 7.7]:
  with the boundary layer width phi and z = |s| / phi,
      reaching="power": sgn(s) z^alpha_in for z < 1 (alpha_in = 0.5 < 1: continuous at s = 0,
                        finite-time, no relay), sgn(s) min(z^alpha_out, cap) for z >= 1
                        (alpha_out = 1.5 > 1: faster far from the surface); continuous at z = 1.
      reaching="sat":   sgn(s) min(z, 1) (classic boundary layer).
      reaching="sign":  sgn(s), the plain SMC of the paper's "before improvement" (Fig. 5a).
- Switching gain rho_hat [paper eqs 8-9: PID neural network; adaptive law reconstructed]:
      rho_hat = rho_min + w1 sigma(x_P) + w2 sigma(x_I) + w3 sigma(x_D)
  three branches fed by the channel's tracking state: the input weights (w_1j, w_2j) of eq 9 are
  fixed at (c, 1), so each branch sees s = c e1 + e2 [reconstruction]: x_P = |s| / s_ref (P),
  x_I = leaky integral of |s| over tau_I, / s_ref (I; leaky so it is bounded), x_D = |filtered
  s_dot| / sdot_ref (D). sigma(x) = 2 / (1 + exp(-x)) - 1, the logistic of eq 6 shifted so a
  zero error gives zero (then rho_hat = rho_min on a perfect track) [reconstruction]. The
  hidden-to-output weights adapt online [reconstruction of the lost law, spec 7.8]:
      w_j_dot = Gamma_j |s| sigma_j - lambda (w_j - w0_j),   w_j clipped to [0, w_max]
  the gradient of V = s^2/2 + sum (w_j - w_j*)^2 / (2 Gamma_j) for the sign law (it cancels the
  cross term and leaves V_dot <= -|s| (rho* - |rho|)), plus sigma-modification leakage so the
  weights stay bounded inside the boundary layer. At equilibrium w_j - w0_j = Gamma_j |s| sigma_j
  / lambda, which grows with |s| and so with the disturbance (spec 6, claim 4). Adaptation is
  frozen on ticks where the mixer saturated (a larger gain buys nothing then) [project].
  `adapt_gain=False` keeps rho_hat = rho_min + sum w0_j sigma_j with w fixed at w0.
  The paper's training hyper-parameters (momentum 0.1, 20 iterations, 5 tanh nodes; spec 4.1)
  belong to an offline-trained network and are not used.

Attitude references [project]: the position layer's (roll, pitch, yaw) commands pass through a
critically damped second-order command filter (omega_f = 12 rad/s, see Gains), which gives
the continuous eta_d, eta_dot_d, eta_ddot_d the surface needs
(numerical differentiation of a 100 Hz staircase would not). Yaw is filtered on the wrapped
error with the yaw-rate feed-forward as the filter's rate reference. The Euler-rate commands are
clipped to the body-rate limits of FlightLimits (Euler rates equal body rates at level).

Gains [project], chosen for the default airframe (QuadParams: Hummingbird, 0.05 s motor lag):
- attitude roll/pitch c = 5 1/s, k1 = 4 1/s: with the motor lag tau_m the nominal loop is
  tau_m s^3 + s^2 + (c + k1) s + c k1, roots -3.2 and -8.4 +- 7.5j (damping 0.75); larger c or
  k1 lose damping to the lag. Yaw c = 4, k1 = 4 (roots -2.9, -8.6 +- 6.1j).
  Boundary layer phi = 1 rad/s; rho_min = 1 rad/s^2 (yaw 0.5), w0 = (2, 1, 1) rad/s^2
  (yaw (1, 0.5, 0.5)), w_max = 8 rad/s^2 (yaw 4). Near |s| = phi the switching term acts as a
  gain of about rho_hat / phi, which adds to k1: rho_hat is kept small for that reason.
- position (xy, z): c = (1.0, 1.5) 1/s (PX4's MPC_XY_P 0.95; translational.py's k_p / k_d 1 and
  1.5), k1 = (3.5, 4.0) 1/s (translational.py's k_d 4 and 6; a stiffer k1 or a larger rho_hat /
  phi gives a limit cycle through the ~3 rad/s attitude loop, measured), phi = 1 m/s,
  rho_min = 0.2 m/s^2, w0 = (0.3, 0.2, 0.1) m/s^2, w_max = 1.5 m/s^2.
- PIDNN: s_ref = phi (P and I inputs |s| / s_ref), tau_I = 1 s, s_dot filter 0.02 s,
  s_dot_ref = 10 phi / s, Gamma = 2 (attitude) / 3 (position) per unit |s| per s, lambda = 0.5 /
  0.2 1/s, learning only while |s| < 3 phi (a transient far from the surface is the far-field
  law's job; learning there winds the gain up like an integrator). A smaller s_ref or a larger
  Gamma made the gain feed on its own limit cycle (rho_hat grew, s oscillated more): measured.
- alpha_in = 0.5, alpha_out = 1.5, cap = 2 (the far-field switching at most 2 rho_hat).
- command filter omega_f = 12 rad/s (about 4x the attitude loop's slow pole).

Measured (tests/test_smc.py; benchmarks/bench_controllers.py; 1 m/s 1-cosine gust, 16 s runs,
settle 6 s): RMS / max tracking error step 0.03 / 0.07 m, circle 0.03 / 0.06 m, helix 0.03-0.08 /
0.06-0.10 m (cascaded PID on the helix 0.24-0.40 m); chattering on the helix 1.3-1.9 N/s
against 9-11 N/s for reaching="sign"; steady error holding position in a steady wind 0.09 m
at 1 m/s and 0.26 m at 3 m/s (no integral action: the paper's law has none, the adapted gain
only shrinks the boundary-layer error; the PID's integrators do better here). Ranges: the
current vehicles/quadcopter.py integrates the attitude at twice the body rate (half-angle
bug, see the report); the figures hold both with it and with it corrected.

Timing: inner_rate_hz = 500 [project]. The attitude loop's closed-loop poles are below
12 rad/s (motor-lag bound), so 500 Hz is far above what they need; what the rate buys is a
small discrete-time chattering band for the sign variant (band ~ rho_hat / rate) at half the
cost of 1 kHz. The position layer runs every 5th call (100 Hz, as the PID's).
Cost [project]: `update` runs 500 times per simulated second per vehicle, so its hot path is
written flat: locals instead of attribute chains, the three attitude channels unrolled, the
sines and cosines of roll and pitch computed once and shared by the Euler rates and the torque
inversion W^-T (M u + C eta_dot) (euler_dynamics.body_torque_from_euler_accel, as rfl and
nn_adaptive: the same law evaluated in body axes), each
channel's PIDNN state as plain slots of its SlidingChannel, sigma(x) = tanh(x / 2) (the same
function as 2 / (1 + e^-x) - 1, one call), the power law evaluated once, the weight law with
its dt factors computed once per step size and skipped when it cannot change the weights (not
learning and at w0), constants read once. The same law as the plain form up to floating-point
rounding (outputs within 1e-13 relative of it on replayed flights; tests/test_smc.py checks the
channel against the plain PIDNN law; tests/test_euler_dynamics.py the torque inversion); about
8 us per call against 17-18 us before (benchmarks/bench_models.py section 2, same machine).
Limits: the same setpoint semantics and limits as CascadedPidController (speed, climb/descent,
tilt, 95 % of total thrust, minimum thrust 0.12 weight, yaw rate; yaw rate setpoints integrated
with a bounded lead; an axis with nothing commanded gets its acceleration feed-forward, 0).
The roll/pitch/yaw rate limits act on the Euler-rate commands (equal to the body rates at
level; at tilt phi a yaw rate r adds up to sin(phi) r to the body p, q).
Position layer written here, not on translational.TranslationalLoop: that loop's PD acceleration
is inline in its `update`, with no hook for another acceleration law (see the report).

Bad input: NaN setpoint components mean "not commanded" (setpoint.py); a non-finite state
estimate makes `update` return the previous output unchanged (and, before any good estimate,
a level hover command) without touching the internal state, so one bad sample cannot poison the
filters or the adapted weights. Invalid gains raise ValueError at construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.control.euler_dynamics import body_torque_from_euler_accel as _body_torque
from vehicles.control.euler_dynamics import thrust_and_tilt
from vehicles.control.pid import ControlOutput, mix
from vehicles.control.setpoint import FlightLimits, Setpoint, heading_target, limit_thrust_vector
from vehicles.quadcopter import GRAVITY_MPS2, QuadParams

_isfinite = math.isfinite
_tanh = math.tanh
_sin = math.sin
_cos = math.cos
_atan2 = math.atan2
_asin = math.asin
_fmod = math.fmod
_PI = math.pi
_TWO_PI = 2.0 * math.pi

REACHING_LAWS = ("power", "sat", "sign")


def switching(s: float, phi: float, reaching: str, alpha_in: float, alpha_out: float, cap: float) -> float:
    """The robust term's shape (module docstring): sign, boundary-layer saturation or piecewise power."""
    if reaching == "sign":
        return 1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0
    z = abs(s) / phi
    if reaching == "sat":
        m = z if z < 1.0 else 1.0
    elif z < 1.0:
        m = z**alpha_in
    else:
        m = z**alpha_out
        if m > cap:
            m = cap
    return m if s >= 0.0 else -m


@dataclass(frozen=True, slots=True)
class ChannelGains:
    """One sliding-mode channel (units: those of the channel's rate and acceleration)."""

    c: float  # surface slope, 1/s (eq 30)
    k1: float  # linear (exponential) reaching gain, 1/s
    phi: float  # boundary-layer width in s units
    rho_min: float  # floor of the switching gain (acceleration units)
    w0: tuple[float, float, float]  # PIDNN output weights at reset (P, I, D)
    w_max: float
    gamma: float = 20.0  # adaptation rate, 1/s per unit |s|
    leak: float = 0.5  # sigma-modification, 1/s
    tau_i_s: float = 1.0  # leaky integral of the I branch
    tau_d_s: float = 0.02  # low-pass on s_dot of the D branch
    sdot_ref_per_s: float = 10.0  # D-branch scale, in phi per second
    s_ref: float = 0.0  # PIDNN input scale of |s| (P, I branches); 0 means phi
    learn_window: float = 3.0  # weights learn only while |s| < learn_window * phi (not in transients)

    def __post_init__(self) -> None:
        for name in ("c", "k1", "phi", "gamma", "tau_i_s", "tau_d_s", "sdot_ref_per_s", "learn_window"):
            v = getattr(self, name)
            if not (_isfinite(v) and v > 0.0):
                raise ValueError(f"ChannelGains.{name} must be finite and > 0, got {v!r}")
        for name in ("rho_min", "leak", "w_max"):
            v = getattr(self, name)
            if not (_isfinite(v) and v >= 0.0):
                raise ValueError(f"ChannelGains.{name} must be finite and >= 0, got {v!r}")
        if not (_isfinite(self.s_ref) and self.s_ref >= 0.0):
            raise ValueError(f"ChannelGains.s_ref must be finite and >= 0, got {self.s_ref!r}")
        if len(self.w0) != 3 or not all(_isfinite(w) and 0.0 <= w <= self.w_max for w in self.w0):
            raise ValueError(f"ChannelGains.w0 must be three weights in [0, w_max], got {self.w0!r}")


@dataclass(frozen=True, slots=True)
class SmcGains:
    roll_pitch: ChannelGains = ChannelGains(5.0, 4.0, 1.0, 1.0, (2.0, 1.0, 1.0), 8.0, gamma=2.0)
    yaw: ChannelGains = ChannelGains(4.0, 4.0, 1.0, 0.5, (1.0, 0.5, 0.5), 4.0, gamma=2.0)
    pos_xy: ChannelGains = ChannelGains(1.0, 3.5, 1.0, 0.2, (0.3, 0.2, 0.1), 1.5, gamma=3.0, leak=0.2)
    pos_z: ChannelGains = ChannelGains(1.5, 4.0, 1.0, 0.2, (0.3, 0.2, 0.1), 1.5, gamma=3.0, leak=0.2)
    alpha_in: float = 0.5
    alpha_out: float = 1.5
    switching_cap: float = 2.0
    command_filter_radps: float = 12.0
    min_thrust_fraction: float = 0.12  # of the weight, as PidGains
    yaw_setpoint_lead_limit_rad: float = 0.5  # as PidGains
    max_model_pitch_rad: float = 1.3  # M(eta), W^-T are singular at +-pi/2: evaluated at most here

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha_in < 1.0 < self.alpha_out:
            raise ValueError("SmcGains needs 0 < alpha_in < 1 < alpha_out")
        for name in ("switching_cap", "command_filter_radps", "max_model_pitch_rad"):
            v = getattr(self, name)
            if not (_isfinite(v) and v > 0.0):
                raise ValueError(f"SmcGains.{name} must be finite and > 0, got {v!r}")
        if self.switching_cap < 1.0:
            raise ValueError("SmcGains.switching_cap must be >= 1 (the law is continuous at |s| = phi)")


_SIGN, _SAT, _POWER = 0, 1, 2  # switching-law codes for the hot path
_MODES = {"sign": _SIGN, "sat": _SAT, "power": _POWER}


class SlidingChannel:
    """One channel's law: returns the commanded acceleration (module docstring, "Control").

    It holds its PIDNN switching gain (eqs 8-9 with the reconstructed adaptive law) as flat
    state: rho_hat, the weights `w`, the hidden outputs `sigma`. Constants are read from the
    (frozen) gains once; the per-step filter factors are recomputed only when dt_s changes.
    """

    __slots__ = (
        "g", "reaching", "alpha_in", "alpha_out", "cap", "adapt", "s", "switching_term", "rho_hat",
        "_mode", "_c", "_k1", "_phi", "_w0", "_w1", "_w2", "_i", "_d", "_s_prev", "_sp", "_si", "_sd",
        "_r0", "_r1", "_r2", "_rho_min", "_w_max", "_gamma", "_leak", "_learn_lim", "_two_s_ref",
        "_two_sdot_ref", "_dt", "_k",
    )  # fmt: skip

    def __init__(self, gains: ChannelGains, reaching: str, smc: SmcGains, adapt_gain: bool = True) -> None:
        if reaching not in REACHING_LAWS:
            raise ValueError(f"reaching must be one of {REACHING_LAWS}, got {reaching!r}")
        self.g = g = gains
        self.reaching = reaching
        self._mode = _MODES[reaching]
        self.alpha_in, self.alpha_out, self.cap = smc.alpha_in, smc.alpha_out, smc.switching_cap
        self.adapt = adapt_gain
        self._c, self._k1, self._phi = g.c, g.k1, g.phi
        self._r0, self._r1, self._r2 = g.w0
        self._rho_min = g.rho_min
        self._w_max = g.w_max
        self._gamma = g.gamma
        self._leak = g.leak
        self._learn_lim = g.learn_window * g.phi
        s_ref = g.s_ref or g.phi
        # sigma(x) = 2 / (1 + e^-x) - 1 = tanh(x / 2): the scales carry the 1/2.
        self._two_s_ref = 2.0 * s_ref
        self._two_sdot_ref = 2.0 * g.sdot_ref_per_s * s_ref
        self._dt = math.nan  # never equal: the first update sets the factors
        self.reset()

    def reset(self) -> None:
        self._w0, self._w1, self._w2 = self.g.w0
        self._i = 0.0
        self._d = 0.0
        self._s_prev: float | None = None
        self._sp = self._si = self._sd = 0.0
        self.rho_hat = self.g.rho_min
        self.s = 0.0
        self.switching_term = 0.0

    @property
    def w(self) -> tuple[float, float, float]:
        """PIDNN hidden-to-output weights (P, I, D), acceleration units."""
        return (self._w0, self._w1, self._w2)

    @property
    def sigma(self) -> tuple[float, float, float]:
        """PIDNN hidden-layer outputs (P, I, D) of the last update, in [0, 1)."""
        return (self._sp, self._si, self._sd)

    def _set_dt(self, dt_s: float) -> None:
        """Per-step factors: the filters' dt / (tau + dt) and those of the weight law, rearranged as
        w + dt (Gamma |s| sigma - lambda (w - w0)) = (1 - dt lambda) w + dt Gamma |s| sigma + dt lambda w0."""
        g = self.g
        self._dt = dt_s
        dl = dt_s * self._leak
        r0, r1, r2 = g.w0
        self._k = (
            dt_s / (g.tau_i_s + dt_s), dt_s / (g.tau_d_s + dt_s), dt_s * self._gamma, 1.0 - dl,
            dl * r0, dl * r1, dl * r2,
        )  # fmt: skip

    def surface(self, e1: float, rate: float, rate_ref: float, acc_ref: float, rate_limit: float):
        """(s, equivalent acceleration) for the saturated surface s = rate - clip(rate_ref - c e1)."""
        c = self._c
        v_cmd = rate_ref - c * e1
        if v_cmd > rate_limit:
            return rate - rate_limit, 0.0
        if v_cmd < -rate_limit:
            return rate + rate_limit, 0.0
        return rate - v_cmd, acc_ref - c * (rate - rate_ref)

    def reach(self, s: float, a_eq: float, dt_s: float, learn: bool = True) -> float:
        """a_eq - k1 s - rho_hat switching(s), updating rho_hat (the hot path of both layers)."""
        self.s = s
        if dt_s != self._dt:
            self._set_dt(dt_s)
        ki, kd, kg, kw, kr0, kr1, kr2 = self._k
        # PIDNN inputs: |s|, its leaky integral, the filtered s_dot.
        a = s if s >= 0.0 else -s
        i = self._i
        i += (a - i) * ki
        self._i = i
        d = self._d
        s_prev = self._s_prev
        if s_prev is not None:
            d += ((s - s_prev) / dt_s - d) * kd
            self._d = d
        self._s_prev = s
        two_s_ref = self._two_s_ref
        sp = _tanh(a / two_s_ref)
        si = _tanh(i / two_s_ref)
        sd = _tanh((d if d >= 0.0 else -d) / self._two_sdot_ref)
        self._sp = sp
        self._si = si
        self._sd = sd
        w0 = self._w0
        w1 = self._w1
        w2 = self._w2
        if self.adapt:
            if learn and a < self._learn_lim:
                grow = kg * a
                step = True
            else:  # leakage only: nothing to do with the weights at rest
                grow = 0.0
                step = w0 != self._r0 or w1 != self._r1 or w2 != self._r2
            if step:
                w_max = self._w_max
                w = kw * w0 + grow * sp + kr0
                w0 = 0.0 if w < 0.0 else w_max if w > w_max else w
                w = kw * w1 + grow * si + kr1
                w1 = 0.0 if w < 0.0 else w_max if w > w_max else w
                w = kw * w2 + grow * sd + kr2
                w2 = 0.0 if w < 0.0 else w_max if w > w_max else w
                self._w0 = w0
                self._w1 = w1
                self._w2 = w2
        rho = self._rho_min + w0 * sp + w1 * si + w2 * sd
        self.rho_hat = rho
        # rho_hat * switching(s), the power law evaluated once.
        mode = self._mode
        if mode == _SIGN:
            sw = rho * (1.0 if s > 0.0 else -1.0 if s < 0.0 else 0.0)
        else:
            z = a / self._phi
            if mode == _SAT:
                m = z if z < 1.0 else 1.0
            elif z < 1.0:
                m = z**self.alpha_in
            else:
                m = z**self.alpha_out
                if m > self.cap:
                    m = self.cap
            sw = rho * (m if s >= 0.0 else -m)
        self.switching_term = sw
        return a_eq - self._k1 * s - sw

    def update(
        self, e1: float, rate: float, rate_ref: float, acc_ref: float, dt_s: float,
        rate_limit: float = math.inf, learn: bool = True,
    ) -> float:  # fmt: skip
        s, a_eq = self.surface(e1, rate, rate_ref, acc_ref, rate_limit)
        return self.reach(s, a_eq, dt_s, learn)


class SlidingModeController:
    """Tracks a Setpoint with sliding-mode position and attitude layers (module docstring).

    `limits` may be replaced at any time (read on every call). `params` and `gains` are fixed
    at construction: the channels, the drag model and the cached constants are built from them.
    """

    inner_rate_hz = 500.0

    def __init__(
        self,
        params: QuadParams,
        limits: FlightLimits | None = None,
        gains: SmcGains | None = None,
        reaching: str = "power",
        adapt_gain: bool = True,
        outer_divider: int = 5,
    ) -> None:
        if not (isinstance(outer_divider, int) and outer_divider >= 1):
            raise ValueError(f"outer_divider must be a positive int, got {outer_divider!r}")
        self._params = params
        self.limits = limits or FlightLimits()
        self._gains = g = gains or SmcGains()
        self.reaching = reaching
        self.outer_divider = outer_divider
        self.attitude_channels = (
            SlidingChannel(g.roll_pitch, reaching, g, adapt_gain),
            SlidingChannel(g.roll_pitch, reaching, g, adapt_gain),
            SlidingChannel(g.yaw, reaching, g, adapt_gain),
        )
        self.position_channels = (
            SlidingChannel(g.pos_xy, reaching, g, adapt_gain),
            SlidingChannel(g.pos_xy, reaching, g, adapt_gain),
            SlidingChannel(g.pos_z, reaching, g, adapt_gain),
        )
        self._drag = (
            params.drag_xy_n_per_mps / params.mass_kg,
            params.drag_xy_n_per_mps / params.mass_kg,
            params.drag_z_n_per_mps / params.mass_kg,
        )
        # Constants of the hot path, read once (QuadParams and SmcGains are frozen).
        self._inertia = (params.ixx_kgm2, params.iyy_kgm2, params.izz_kgm2)
        self._cw = params.angular_drag_nm_per_radps
        self._mass = params.mass_kg
        self._f_max = 4.0 * params.rotor_max_thrust_n * 0.95
        self._fd_min_n = -g.min_thrust_fraction * params.weight_n
        self._wf2 = g.command_filter_radps * g.command_filter_radps
        self._wf_2 = 2.0 * g.command_filter_radps
        self._att_c = (g.roll_pitch.c, g.yaw.c)
        self._pos_c = (g.pos_xy.c, g.pos_xy.c, g.pos_z.c)
        self.reset(0.0)

    @property
    def params(self) -> QuadParams:
        return self._params

    @property
    def gains(self) -> SmcGains:
        return self._gains

    # ------------------------------------------------------------------ state
    def reset(self, yaw_rad: float) -> None:
        """Clear filters and adapted weights and hold the given heading (arming, mode changes)."""
        for ch in self.attitude_channels + self.position_channels:
            ch.reset()
        self._countdown = 0  # calls until the next position-layer update
        self._yaw_sp = yaw_rad
        self._yaw_rate_ff = 0.0
        self._force = (0.0, 0.0, -self.params.weight_n)
        self._eta_cmd = (0.0, 0.0, yaw_rad)
        self._filt: tuple[float, ...] | None = None  # (roll, pitch, yaw, their rates), set on first update
        self._last_out: ControlOutput | None = None
        self._learn = True
        self.last_velocity_sp = (math.nan, math.nan, math.nan)
        self.last_acceleration_sp = (0.0, 0.0, 0.0)

    def hold_yaw(self, yaw_rad: float) -> None:
        self._yaw_sp = yaw_rad

    @property
    def switching_gains(self) -> tuple[float, ...]:
        """rho_hat of (roll, pitch, yaw, north, east, down), acceleration units."""
        return tuple(ch.rho_hat for ch in self.attitude_channels + self.position_channels)

    @property
    def sliding_variables(self) -> tuple[float, ...]:
        """s of (roll, pitch, yaw, north, east, down) at the last update of each layer."""
        return tuple(ch.s for ch in self.attitude_channels + self.position_channels)

    # ------------------------------------------------------------ position layer
    def _outer(self, pos, vel, yaw: float, sp: Setpoint, dt_s: float) -> None:
        lim = self.limits
        g = self._gains
        c_xy, _, c_z = self._pos_c
        x0, x1, x2 = pos
        u0, u1, u2 = vel
        p0, p1, p2 = sp.position_ned_m
        s0, s1, s2 = sp.velocity_ned_mps
        a0, a1, a2 = sp.acceleration_ned_mps2
        # Per axis (unrolled): acceleration and velocity feed-forward, 0 when not commanded; the
        # velocity command as the PID: position -> c e + v_ff, else the velocity setpoint, else NaN.
        if not _isfinite(a0):
            a0 = 0.0
        if not _isfinite(a1):
            a1 = 0.0
        if not _isfinite(a2):
            a2 = 0.0
        f0 = s0 if (vs0 := _isfinite(s0)) else 0.0
        f1 = s1 if (vs1 := _isfinite(s1)) else 0.0
        f2 = s2 if (vs2 := _isfinite(s2)) else 0.0
        if hp0 := _isfinite(p0):
            v0 = f0 - c_xy * (x0 - p0)
        else:
            v0 = s0 if vs0 else math.nan
        if hp1 := _isfinite(p1):
            v1 = f1 - c_xy * (x1 - p1)
        else:
            v1 = s1 if vs1 else math.nan
        if hp2 := _isfinite(p2):
            v2 = f2 - c_z * (x2 - p2)
        else:
            v2 = s2 if vs2 else math.nan
        k0 = k1 = k2 = False  # clipped to a limit
        v_xy_max = lim.max_speed_xy_mps
        fin0 = _isfinite(v0)
        fin1 = _isfinite(v1)
        if fin0 and fin1:
            speed = math.hypot(v0, v1)
            if speed > v_xy_max:
                k = v_xy_max / speed
                v0 *= k
                v1 *= k
                k0 = k1 = True
        else:
            if fin0 and abs(v0) > v_xy_max:
                v0 = math.copysign(v_xy_max, v0)
                k0 = True
            if fin1 and abs(v1) > v_xy_max:
                v1 = math.copysign(v_xy_max, v1)
                k1 = True
        fin2 = _isfinite(v2)
        if fin2:
            vz = max(-lim.max_climb_mps, min(lim.max_descent_mps, v2))
            k2 = vz != v2
            v2 = vz

        # s = v - v_cmd; a_eq = 0 while v_cmd is held at a limit, eq 10 per unit mass on a position
        # axis, the feed-forward on a velocity axis (first-order surface s = v - v_d); hn cancels
        # the airframe's known linear drag (on ground velocity). An axis with no velocity command
        # flies open loop on its acceleration feed-forward.
        learn = self._learn
        ch0, ch1, ch2 = self.position_channels
        dr0, dr1, dr2 = self._drag
        if fin0:
            a_eq = 0.0 if k0 else a0 - c_xy * (u0 - f0) if hp0 else a0
            a0 = ch0.reach(u0 - v0, a_eq + dr0 * u0, dt_s, learn)
        if fin1:
            a_eq = 0.0 if k1 else a1 - c_xy * (u1 - f1) if hp1 else a1
            a1 = ch1.reach(u1 - v1, a_eq + dr1 * u1, dt_s, learn)
        if fin2:
            a_eq = 0.0 if k2 else a2 - c_z * (u2 - f2) if hp2 else a2
            a2 = ch2.reach(u2 - v2, a_eq + dr2 * u2, dt_s, learn)

        # Thrust vector f = m (a - g e_z) with the PID's limits: minimum and maximum thrust, tilt.
        m = self._mass
        f_max = self._f_max
        fn, fe, fd = limit_thrust_vector(
            m * a0, m * a1, m * (a2 - GRAVITY_MPS2), self._fd_min_n, f_max, lim.max_tilt_rad
        )
        self._force = (fn, fe, fd)
        self.last_velocity_sp = (v0, v1, v2)
        self.last_acceleration_sp = acc_sp = (fn / m, fe / m, fd / m + GRAVITY_MPS2)

        self._yaw_sp, self._yaw_rate_ff = heading_target(
            sp, self._yaw_sp, yaw, dt_s, lim.max_yaw_rate_radps, g.yaw_setpoint_lead_limit_rad
        )
        # Exact inversion of the (limited) force into ZYX roll and pitch about the measured heading
        # (so the thrust points right while a yaw step is under way, as translational.py).
        _, roll, pitch = thrust_and_tilt(acc_sp, yaw, m)
        self._eta_cmd = (roll, pitch, self._yaw_sp)

    # ------------------------------------------------------------ attitude layer
    def update(
        self, position_ned_m, velocity_ned_mps, attitude_q, body_rates_radps, sp: Setpoint, dt_s: float
    ) -> ControlOutput:
        """One control tick at inner_rate_hz. Returns a ControlOutput.

        Written flat (locals, the three channels unrolled, shared sines and cosines) because it
        runs 500 times per simulated second per vehicle; the arithmetic is that of
        euler_dynamics.euler_from_quat / euler_rates, frames.wrap_angle_rad and
        euler_dynamics.body_torque_from_euler_accel.
        """
        qw, qx, qy, qz = attitude_q
        wx, wy, wz = body_rates_radps
        pn, pe, pd = position_ned_m
        vn, ve, vd = velocity_ned_mps
        # A float sum is finite only if every term is: one test in flight, the exact one otherwise.
        if not _isfinite(qw + qx + qy + qz + wx + wy + wz + pn + pe + pd + vn + ve + vd) and not all(
            _isfinite(v) for v in (qw, qx, qy, qz, wx, wy, wz, pn, pe, pd, vn, ve, vd)
        ):
            if self._last_out is None:
                p = self._params
                return mix(p.weight_n, 0.0, 0.0, 0.0, p)
            return self._last_out
        # euler_from_quat
        sinp = 2.0 * (qw * qy - qz * qx)
        sinp = 1.0 if sinp > 1.0 else -1.0 if sinp < -1.0 else sinp
        phi = _atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        theta = _asin(sinp)
        psi = _atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        n = self._countdown
        if n == 0:
            n = self.outer_divider
            self._outer(position_ned_m, velocity_ned_mps, psi, sp, dt_s * n)
        self._countdown = n - 1

        lim = self.limits
        ct_lim = self._gains.max_model_pitch_rad
        theta_m = ct_lim if theta > ct_lim else -ct_lim if theta < -ct_lim else theta
        sphi = _sin(phi)
        cphi = _cos(phi)
        st = _sin(theta_m)
        ct = _cos(theta_m)
        # euler_rates
        qr = wy * sphi + wz * cphi
        d0 = wx + qr * (st / ct)
        d1 = wy * cphi - wz * sphi
        d2 = qr / ct

        # Command filter -> (eta_d, eta_dot_d, eta_ddot_d), critically damped, semi-implicit Euler.
        f = self._filt
        if f is None:
            f0, f1, f2, r0, r1, r2 = phi, theta, psi, 0.0, 0.0, 0.0
        else:
            f0, f1, f2, r0, r1, r2 = f
        wf2 = self._wf2
        wf_2 = self._wf_2
        cmd0, cmd1, cmd2 = self._eta_cmd
        rp_lim = lim.max_roll_pitch_rate_radps
        y_lim = lim.max_yaw_rate_radps
        r = r0 + (wf2 * (cmd0 - f0) - wf_2 * r0) * dt_s
        r = rp_lim if r > rp_lim else -rp_lim if r < -rp_lim else r
        ra0 = (r - r0) / dt_s
        r0 = r
        f0 = f0 + r * dt_s
        r = r1 + (wf2 * (cmd1 - f1) - wf_2 * r1) * dt_s
        r = rp_lim if r > rp_lim else -rp_lim if r < -rp_lim else r
        ra1 = (r - r1) / dt_s
        r1 = r
        f1 = f1 + r * dt_s
        err = _fmod(cmd2 - f2 + _PI, _TWO_PI)  # wrap_angle_rad, inlined (three times below)
        if err <= 0.0:
            err += _TWO_PI
        r = r2 + (wf2 * (err - _PI) + wf_2 * (self._yaw_rate_ff - r2)) * dt_s
        r = y_lim if r > y_lim else -y_lim if r < -y_lim else r
        ra2 = (r - r2) / dt_s
        r2 = r
        f2 = _fmod(f2 + r * dt_s + _PI, _TWO_PI)
        if f2 <= 0.0:
            f2 += _TWO_PI
        f2 -= _PI
        self._filt = (f0, f1, f2, r0, r1, r2)

        # The three channels: saturated surface s = rate - clip(v_cmd) with a_eq = 0 while v_cmd is
        # held at the rate limit (SlidingChannel.surface, inlined), then the reaching law.
        learn = self._learn
        ch0, ch1, ch2 = self.attitude_channels
        c, c_yaw = self._att_c
        v = r0 - c * (phi - f0)
        if v > rp_lim:
            v, a_eq = rp_lim, 0.0
        elif v < -rp_lim:
            v, a_eq = -rp_lim, 0.0
        else:
            a_eq = ra0 - c * (d0 - r0)
        a0 = ch0.reach(d0 - v, a_eq, dt_s, learn)
        v = r1 - c * (theta - f1)
        if v > rp_lim:
            v, a_eq = rp_lim, 0.0
        elif v < -rp_lim:
            v, a_eq = -rp_lim, 0.0
        else:
            a_eq = ra1 - c * (d1 - r1)
        a1 = ch1.reach(d1 - v, a_eq, dt_s, learn)
        e = _fmod(psi - f2 + _PI, _TWO_PI)
        if e <= 0.0:
            e += _TWO_PI
        v = r2 - c_yaw * (e - _PI)
        if v > y_lim:
            v, a_eq = y_lim, 0.0
        elif v < -y_lim:
            v, a_eq = -y_lim, 0.0
        else:
            a_eq = ra2 - c_yaw * (d2 - r2)
        a2 = ch2.reach(d2 - v, a_eq, dt_s, learn)

        # u = Mn(eta) eta_ddot_cmd + hn, hn = C(eta, eta_dot) eta_dot; then tau_body = W^-T u.
        ixx, iyy, izz = self._inertia
        tx, ty, tz = _body_torque(a0, a1, a2, sphi, cphi, st, ct, d0, d1, d2, wx, wy, wz, ixx, iyy, izz)
        # Rotational drag is known: add it back (part of hn).
        cw = self._cw
        tx += cw * wx
        ty += cw * wy
        tz += cw * wz

        # Collective thrust: the demanded force projected on the current body z axis (as the PID).
        fn, fe, fd = self._force
        thrust = -(
            fn * 2.0 * (qx * qz + qw * qy)
            + fe * 2.0 * (qy * qz - qw * qx)
            + fd * (1.0 - 2.0 * (qx * qx + qy * qy))
        )
        if thrust < 0.0:
            thrust = 0.0
        out = mix(thrust, tx, ty, tz, self._params)
        # Freeze the gain adaptation while the actuators are saturated (module docstring).
        self._learn = not out.saturated
        self._last_out = out
        return out
