"""NN-adaptive dynamic inversion with pseudo-control hedging: Zhao 2012 chapter 6 attitude loop.

Spec zhao2012_mpc_ch5-7.md sections 5.3-5.5 and 5.8. Position loop and thrust as in rfl.py
(vehicles/control/translational.py, 100 Hz, thrust from the Z row of eq. 5.1 at the measured
attitude); the thesis's chapter 6 MPC sends Euler angles, ours come from that position loop.

Attitude loop, every call (1 kHz):
- hedged reference model per channel i (PCH, E. Johnson; thesis section 6.3, [74]):
      eta_ddot_crm = w_rm^2 (eta_c - eta_rm) + 2 z_rm w_rm (eta_dot_c - eta_dot_rm)
      eta_ddot_rm  = eta_ddot_crm - v_h
  eta_c = (roll, pitch) from the position loop and the yaw target, eta_dot_c = the position
  loop's roll/pitch rate feed-forward and yaw-rate feed-forward (translational.py), integrated by
  semi-implicit Euler at the call rate and started on the vehicle's attitude after reset().
  w_rm = (8, 8, 4) rad/s, z_rm = 1 (project choice: roll/pitch a little slower than the 10
  rad/s PD, whose slowest pole the 0.05 s motor lag pulls to 6.4 rad/s (rfl.py); yaw at 4 rad/s
  because the Hummingbird's yaw torque authority is only ~13 rad/s^2). (eta_c - eta_rm) is
  clamped to 2 z_rm rate_max / w_rm, so the model's rate settles at most at the FlightLimits
  rates.
- pseudo-control (eq. 6.5-6.6): v = eta_ddot_crm + K_p e + K_d e_dot - v_ad, e = eta_rm - eta,
  K_p = diag(100, 100, 196), K_d = diag(20, 20, 30) (thesis 6.5.2).
- dynamic inversion (eq. 6.2): tau_eta = M_hat(eta) v + C_hat(eta, eta_dot) eta_dot with the
  controller's *believed* model (its QuadParams), body torque W^-T tau_eta, evaluated in body
  axes as I (W v + W_dot eta_dot) + w x I w (the identity rfl.py documents and tests), then
  `pid.mix`.
- hedge (eq. 6.17, second): v_h = f_hat(tau_cmd) - f_hat(tau_achieved)
      = M_hat^-1 W^T (tau_b_cmd - tau_b_achieved) = W^-1 I_hat^-1 (tau_b_cmd - tau_b_achieved),
  tau_b_achieved computed from the rotor commands `mix` returned (what the saturating mixer
  actually delivers), so v_h is zero exactly when the mixer gives every torque asked for
  (up to rounding, ~1e-12 rad/s^2) and the NN never sees the saturation as model error.
  The motor lag is not hedged (it is model error the NN may learn, and hedging it would make
  v_h nonzero in every transient). Thrust: the vertical channel has no adaptive element and
  no reference model (a plain PD, eq. 5.37), so there is nothing a thrust hedge would protect;
  thrust saturation is reported in `saturated_axes` and the position loop's limits keep it
  rare. Reported in ControlOutput.hedge_radps2 (roll, pitch, yaw order).

SHL NN, one per attitude channel (Fig. 6.11 plots "pitch channel NN weights"), eq. 6.9-6.12:
- v_ad = W^T sigma(V^T gamma), sigma = (1, s_1, s_2, s_3) (bias + 3 hidden neurons),
  s_j = 1 / (1 + exp(-a_j x_j)) (evaluated as 0.5 + 0.5 tanh(a_j x_j / 2), the same function
  that cannot overflow exp() for large |a_j x_j|), activation potentials a_j drawn uniformly in (0, 1) from a
  seeded RNG (thesis: "a drawn at random in (0, 1)"; seed = `NnConfig.seed`, per channel).
- input gamma = (1, eta_rm - eta, eta_abs, eta_dot_rm / 10, eta_dot / 10, v_prev / 100):
  bias, the channel's command (as the error to it), actual angle, commanded and actual rate,
  and the last pseudo-control. The thesis's eq. 6.10 (a tapped delay line of outputs and
  inputs) is garbled; this is its one-tap version with the command included (the surviving
  "c(t)"). eta_abs is the roll or pitch angle; for yaw it is 0 (absolute heading is physically
  irrelevant and wraps at +-pi). Rates are scaled by 1/10 s/rad and the pseudo-control by
  1/100 s^2/rad so every input is O(1) and the sigmoids do not saturate (project choice).
- update (eq. 6.12, e-modification):
      V_dot = -Gamma_V [gamma z W^T sigma' + lambda_V |z| V]
      W_dot = -Gamma_W [(sigma - sigma' V^T gamma) z + lambda_W |z| W]
  Gamma_V = 10, Gamma_W = 1, lambda_V = lambda_W = 0.2 (Table 6.1), forward Euler at 1 kHz,
  weights start at 0 (v_ad = 0: plain dynamic inversion until the NN has learned something).
- z = e_rm^T P B, e_rm = (e, e_dot), B = (0, 1), P from A^T P + P A = -Q with
  A = [[0, 1], [-k_p, -k_d]] and Q = diag(k_p^2, k_d^2). The thesis gives no Q (spec "Gaps");
  this one gives z = (k_p/2) e + ((k_d^2 + k_p) / 2 k_d) e_dot, in rad/s^2 like the PD term,
  so with Gamma_W = 1 the NN cancels a constant model error with a time constant of about
  1 s (measured: 1.0 s to 63 % for the weak-rotor case below). With Q = I, z would be ~2e4
  times smaller and Table 6.1's rates would take hours to adapt.
- dead-zone (eq. 6.13): adaptation runs only while |eta_rm - eta| > 2 deg on that channel.
  Table 6.1 says "2" with no unit; 2 rad (115 deg) is meaningless for an attitude error, and
  the thesis's reason for the dead-zone (sensor noise and data-fusion error) is of the order
  of a MEMS attitude estimate's 1-2 deg, so the unit is degrees.
- safety: a non-finite estimate repeats the last valid command (as rfl.py); a non-finite NN
  output (never seen) resets that channel's weights; `reset()`
  (arming, mode change) clears weights and reference models like the PID clears integrators.

`adapt=False` gives the same controller with the NN off (pure dynamic inversion + PD over the
hedged reference model); `pch=False` turns the hedge off (v_h = 0). Both exist for tests.

Measured (tests/test_nn_adaptive.py) on the full model:
- nominal model, 1 m/s 1-cosine gust: position error RMS / max 0.048 / 0.083 m (step), 0.044 /
  0.084 m (circle), 0.046 / 0.086 m (helix); nothing is learned (errors stay in the dead-zone).
- injected model error: believed inertia 30 % below the plant's and a front rotor giving 80 % of
  its commanded thrust (0.06 N m pitch disturbance). Pure dynamic inversion (adapt=False) flies
  the circle with 0.355 m RMS position error and 8.3 deg RMS tilt error; with the NN 0.13 m and
  2.7 deg (the rest is the 2 deg dead-zone).
- saturation (25 m steps with yaw reversals, same model error): the mixer saturates a torque on
  10 % of the calls, the hedge is nonzero on exactly those calls, the weight norms peak at 0.8,
  7.0, 2.1 (roll, pitch, yaw); without PCH the yaw channel's peaks at 7.3.

Implementation (cost, CPython 3.11, replayed flight inputs as benchmarks/bench_models.py section 2):
the 1 kHz path is written out per channel on local floats; `ChannelNN.step` is `output` followed
by `adapt` (when outside the dead-zone), unrolled for 3 neurons with the same arithmetic in the
same order (tests compare the two paths in lockstep; against the earlier per-channel loop the
commands were bit-identical on ~50k replayed calls: nominal, model error, saturation with and
without PCH, adapt=False, mixed setpoints with limit changes and NaN estimates). The update
runs right after the channel's output, before the mixer: nothing later in the call reads the
weights. A network whose W is all zero is not evaluated inside the dead-zone: W^T sigma is then
exactly 0 for any finite V, and there is nothing to learn (nominal flight, where the errors stay
in the dead-zone, never leaves this case). Measured: ~5 us per update in nominal flight
(Hummingbird helix; was ~12 us), ~7.5 us while channels adapt (injected model error, adaptation
on 99 % of the calls; was ~15 us); the mixer ~1 us and the 100 Hz position loop ~0.5 us of it.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from vehicles.control.euler_dynamics import GRAVITY_MPS2
from vehicles.control.euler_dynamics import attitude_state as _attitude_state
from vehicles.control.euler_dynamics import body_torque_from_euler_accel as _body_torque
from vehicles.control.pid import mix
from vehicles.control.setpoint import FlightLimits, Setpoint
from vehicles.control.translational import AttitudeTarget, TranslationalGains, TranslationalLoop
from vehicles.quadcopter import QuadParams

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_isfinite = math.isfinite
_tanh = math.tanh
_sin, _cos, _atan2, _asin = math.sin, math.cos, math.atan2, math.asin


@dataclass(frozen=True)
class NnConfig:
    k_p: tuple[float, float, float] = (100.0, 100.0, 196.0)  # 1/s^2 (thesis 6.5.2)
    k_d: tuple[float, float, float] = (20.0, 20.0, 30.0)  # 1/s
    rm_omega_radps: tuple[float, float, float] = (8.0, 8.0, 4.0)
    rm_zeta: float = 1.0
    hidden_neurons: int = 3  # Table 6.1
    gamma_v: float = 10.0  # Table 6.1
    gamma_w: float = 1.0
    lambda_v: float = 0.2  # e-modification, Table 6.1
    lambda_w: float = 0.2
    dead_zone_rad: float = math.radians(2.0)  # Table 6.1 "2", read as degrees (docstring)
    rate_input_scale_s: float = 0.1  # gamma scaling of rates
    accel_input_scale_s2: float = 0.01  # gamma scaling of the pseudo-control
    seed: int = 0
    adapt: bool = True
    pch: bool = True

    def __post_init__(self) -> None:
        for v in (*self.k_p, *self.k_d, *self.rm_omega_radps, self.rm_zeta):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError("gains and reference-model parameters must be finite and > 0")
        for v in (self.gamma_v, self.gamma_w, self.lambda_v, self.lambda_w, self.dead_zone_rad):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError("learning rates, e-modification gains and dead-zone must be finite and >= 0")
        if self.hidden_neurons < 1:
            raise ValueError("hidden_neurons must be >= 1")


N_INPUTS = 6  # gamma = (1, e, eta_abs, eta_dot_rm, eta_dot, v_prev), scaled


def lyapunov_pb(k_p: float, k_d: float) -> tuple[float, float]:
    """(P12, P22) of A^T P + P A = -diag(k_p^2, k_d^2), A = [[0, 1], [-k_p, -k_d]]: z = P12 e + P22 e_dot."""
    p12 = k_p * k_p / (2.0 * k_p)
    p22 = (k_d * k_d + 2.0 * p12) / (2.0 * k_d)
    return p12, p22


class ChannelNN:
    """Single-hidden-layer NN of one attitude channel with the e-modification update (6.12)."""

    __slots__ = (
        "a",
        "v",
        "w",
        "n_hidden",
        "gamma_v",
        "gamma_w",
        "lambda_v",
        "lambda_w",
        "_s",
        "_ds",
        "_x",
        "step",
    )

    def __init__(self, n_hidden: int, rng: random.Random, cfg: NnConfig) -> None:
        self.n_hidden = n_hidden
        # Activation potentials in (0, 1): uniform, away from exactly 0.
        self.a = [rng.uniform(1e-3, 1.0) for _ in range(n_hidden)]
        self.gamma_v, self.gamma_w = cfg.gamma_v, cfg.gamma_w
        self.lambda_v, self.lambda_w = cfg.lambda_v, cfg.lambda_w
        # The controller's per-call entry point: unrolled for the thesis's 3 neurons.
        self.step = self._step3 if n_hidden == 3 else self._step_any
        self.reset()

    def reset(self) -> None:
        n = self.n_hidden
        self.v = [0.0] * (N_INPUTS * n)  # row-major: v[k * n + j], input k -> neuron j
        self.w = [0.0] * (n + 1)  # w[0]: bias
        self._s = [0.5] * n
        self._ds = [0.0] * n
        self._x = [0.0] * n

    def output(self, gamma) -> float:
        """v_ad = W^T sigma(V^T gamma); caches sigma, sigma' and V^T gamma for `adapt`."""
        n = self.n_hidden
        v = self.v
        w = self.w
        s_list, ds_list, x_list = self._s, self._ds, self._x
        g0, g1, g2, g3, g4, g5 = gamma
        out = w[0]
        for j in range(n):
            x = (
                v[j] * g0
                + v[n + j] * g1
                + v[2 * n + j] * g2
                + v[3 * n + j] * g3
                + v[4 * n + j] * g4
                + v[5 * n + j] * g5
            )
            a = self.a[j]
            ax = a * x
            s = 0.5 + 0.5 * _tanh(0.5 * ax)  # logistic via tanh: never overflows (module docstring)
            x_list[j] = x
            s_list[j] = s
            ds_list[j] = a * s * (1.0 - s)
            out += w[j + 1] * s
        return out

    def adapt(self, gamma, z: float, dt_s: float) -> None:
        """One forward-Euler step of (6.12) at the point cached by the last `output`."""
        n = self.n_hidden
        v = self.v
        w = self.w
        s_list, ds_list, x_list = self._s, self._ds, self._x
        abs_z = abs(z)
        kw = self.gamma_w * dt_s
        kv = self.gamma_v * dt_s
        lw = self.lambda_w * abs_z
        lv = self.lambda_v * abs_z
        # V first, with the W of this step (the gradient the law is written with).
        for j in range(n):
            c = z * w[j + 1] * ds_list[j]
            for k in range(N_INPUTS):
                idx = k * n + j
                v[idx] -= kv * (gamma[k] * c + lv * v[idx])
        w[0] -= kw * (z + lw * w[0])
        for j in range(n):
            w[j + 1] -= kw * ((s_list[j] - ds_list[j] * x_list[j]) * z + lw * w[j + 1])

    def weight_norm(self) -> float:
        return math.sqrt(sum(x * x for x in self.v) + sum(x * x for x in self.w))

    def _step_any(self, e: float, g2: float, g3: float, g4: float, g5: float, z, dt_s: float) -> float:
        """`step` for any neuron count: `output`, then `adapt` if z is not None (outside the dead-zone)."""
        gamma = (1.0, e, g2, g3, g4, g5)
        out = self.output(gamma)
        if not _isfinite(out):
            self.reset()
            out = 0.0
        if z is not None:
            self.adapt(gamma, z, dt_s)
        return out

    def _step3(self, e: float, g2: float, g3: float, g4: float, g5: float, z, dt_s: float) -> float:
        """`_step_any` unrolled for 3 neurons, on locals (the 1 kHz path); the same arithmetic in the
        same order as `output` + `adapt` (tests/test_nn_adaptive.py compares them). gamma =
        (1, e, g2, g3, g4, g5); z = None inside the dead-zone (no adaptation). Returns v_ad, 0 after
        a non-finite output (weights reset). Does not fill the caches `adapt` reads."""
        w0, w1, w2, w3 = self.w
        v0, v1, v2, v3, v4, v5, v6, v7, v8, v9, v10, v11, v12, v13, v14, v15, v16, v17 = self.v
        a0, a1, a2 = self.a
        # x_j = V^T gamma (gamma_0 = 1); row-major v[k * 3 + j].
        x0 = v0 + v3 * e + v6 * g2 + v9 * g3 + v12 * g4 + v15 * g5
        x1 = v1 + v4 * e + v7 * g2 + v10 * g3 + v13 * g4 + v16 * g5
        x2 = v2 + v5 * e + v8 * g2 + v11 * g3 + v14 * g4 + v17 * g5
        # Logistic, as in `output`.
        s0 = 0.5 + 0.5 * _tanh(0.5 * (a0 * x0))
        s1 = 0.5 + 0.5 * _tanh(0.5 * (a1 * x1))
        s2 = 0.5 + 0.5 * _tanh(0.5 * (a2 * x2))
        out = w0 + w1 * s0 + w2 * s1 + w3 * s2
        if not _isfinite(out):  # never seen: start this channel over (module docstring)
            self.reset()
            if z is not None:
                self.adapt((1.0, e, g2, g3, g4, g5), z, dt_s)
            return 0.0
        if z is None:
            return out
        # (6.12), forward Euler: V first, with the W of this step.
        kw = self.gamma_w * dt_s
        kv = self.gamma_v * dt_s
        abs_z = abs(z)
        lw = self.lambda_w * abs_z
        lv = self.lambda_v * abs_z
        ds0 = a0 * s0 * (1.0 - s0)
        ds1 = a1 * s1 * (1.0 - s1)
        ds2 = a2 * s2 * (1.0 - s2)
        c0 = z * w1 * ds0
        c1 = z * w2 * ds1
        c2 = z * w3 * ds2
        self.v = [
            v0 - kv * (c0 + lv * v0),
            v1 - kv * (c1 + lv * v1),
            v2 - kv * (c2 + lv * v2),
            v3 - kv * (e * c0 + lv * v3),
            v4 - kv * (e * c1 + lv * v4),
            v5 - kv * (e * c2 + lv * v5),
            v6 - kv * (g2 * c0 + lv * v6),
            v7 - kv * (g2 * c1 + lv * v7),
            v8 - kv * (g2 * c2 + lv * v8),
            v9 - kv * (g3 * c0 + lv * v9),
            v10 - kv * (g3 * c1 + lv * v10),
            v11 - kv * (g3 * c2 + lv * v11),
            v12 - kv * (g4 * c0 + lv * v12),
            v13 - kv * (g4 * c1 + lv * v13),
            v14 - kv * (g4 * c2 + lv * v14),
            v15 - kv * (g5 * c0 + lv * v15),
            v16 - kv * (g5 * c1 + lv * v16),
            v17 - kv * (g5 * c2 + lv * v17),
        ]
        self.w = [
            w0 - kw * (z + lw * w0),
            w1 - kw * ((s0 - ds0 * x0) * z + lw * w1),
            w2 - kw * ((s1 - ds1 * x1) * z + lw * w2),
            w3 - kw * ((s2 - ds2 * x2) * z + lw * w3),
        ]
        return out


class NnAdaptiveController:
    """Zhao 2012 ch. 6 attitude loop (dynamic inversion + SHL NN + PCH) over the shared position loop."""

    inner_rate_hz = 1000.0
    position_divider = 10  # position loop at 100 Hz, as rfl.py

    def __init__(
        self,
        params: QuadParams,
        limits: FlightLimits | None = None,
        config: NnConfig | None = None,
        translational_gains: TranslationalGains | None = None,
    ) -> None:
        self.params = params  # the controller's belief: f_hat uses its inertia
        self.config = cfg = config or NnConfig()
        self.translational = TranslationalLoop(params, limits, translational_gains)
        rng = random.Random(cfg.seed)
        self.networks = tuple(ChannelNN(cfg.hidden_neurons, rng, cfg) for _ in range(3))
        self._pb = tuple(lyapunov_pb(kp, kd) for kp, kd in zip(cfg.k_p, cfg.k_d))
        self.adapt = cfg.adapt
        self.pch = cfg.pch
        self._kp, self._kd = cfg.k_p, cfg.k_d
        self._w2 = tuple(w * w for w in cfg.rm_omega_radps)
        self._zw2 = tuple(2.0 * cfg.rm_zeta * w for w in cfg.rm_omega_radps)
        self._rate_scale = cfg.rate_input_scale_s
        self._accel_scale = cfg.accel_input_scale_s2
        self._const_params: QuadParams | None = None
        self._zero_w = [0.0] * (cfg.hidden_neurons + 1)  # W of a network that has learned nothing
        self._set_clamps(self.translational.limits)
        self.reset(0.0)

    def _set_clamps(self, lim: FlightLimits) -> None:
        """(eta_c - eta_rm) clamp: the reference model's rate then settles at most at the rate limit.

        Also packs every per-call constant into one tuple (`_const`), which `update` unpacks at once
        instead of reading a dozen attributes per call; rebuilt when the limits or params change.
        """
        cfg = self.config
        rates = (lim.max_roll_pitch_rate_radps, lim.max_roll_pitch_rate_radps, lim.max_yaw_rate_radps)
        self._clamps = tuple(2.0 * cfg.rm_zeta * r / w for r, w in zip(rates, cfg.rm_omega_radps))
        self._clamp_limits = lim
        p = self.params
        self._const_params = p
        self._const = (
            *self._clamps,
            *self._w2,
            *self._zw2,
            *self._kp,
            *self._kd,
            *(v for pb in self._pb for v in pb),
            cfg.dead_zone_rad,
            self._rate_scale,
            self._accel_scale,
            p.ixx_kgm2,
            p.iyy_kgm2,
            p.izz_kgm2,
            p.mass_kg,
            p.arm_m * p.k_thrust_n_per_rpm2,  # = arm * kf, as the hedge multiplies it out
            p.k_moment_nm_per_rpm2,
        )

    @property
    def limits(self) -> FlightLimits:
        return self.translational.limits

    @limits.setter
    def limits(self, value: FlightLimits) -> None:
        self.translational.limits = value

    @property
    def last_velocity_sp(self):
        return self.translational.last_velocity_sp

    def _set_target(self, tgt: AttitudeTarget, sp: Setpoint | None = None) -> None:
        """Once per position-loop step, not per call. An attitude target (Setpoint.
        is_attitude_target, the thesis's chapter-6 MPC output: Euler angles + thrust) replaces
        the position loop's roll and pitch, with no rate feed-forward, and a finite thrust_n its
        thrust; the heading and (without a thrust) the vertical channel stay the position loop's."""
        f = tgt.attitude_loop_fields()
        thrust = math.nan
        if sp is not None and sp.is_attitude_target():
            tilt = self.translational.limits.max_tilt_rad
            roll = max(-tilt, min(tilt, sp.roll_rad))
            pitch = max(-tilt, min(tilt, sp.pitch_rad))
            f = (roll, pitch, f[2], 0.0, 0.0, f[5], f[6])
            thrust = sp.thrust_n
        self._tgt = f
        self._thrust_direct_n = thrust

    def reset(self, yaw_rad: float) -> None:
        self.translational.reset(yaw_rad)
        self._set_target(self.translational.last_target)
        self._tick = 0
        self._rm = (0.0, 0.0, float(yaw_rad))  # reference-model angles
        self._rm_rate = (0.0, 0.0, 0.0)
        self._rm_initialized = False
        self._last_out = mix(0.0, 0.0, 0.0, 0.0, self.params)  # idle, until a valid estimate
        self._v_prev = (0.0, 0.0, 0.0)
        self.last_v_ad = (0.0, 0.0, 0.0)
        self.last_hedge = (0.0, 0.0, 0.0)
        for nn in self.networks:
            nn.reset()

    def hold_yaw(self, yaw_rad: float) -> None:
        self.translational.hold_yaw(yaw_rad)

    def weight_norms(self) -> tuple[float, float, float]:
        a, b, c = (nn.weight_norm() for nn in self.networks)
        return a, b, c

    def update(
        self, position_ned_m, velocity_ned_mps, attitude_q, body_rates_radps, sp: Setpoint, dt_s: float
    ):
        """One attitude-loop tick (call at inner_rate_hz). Returns a ControlOutput.

        The 1 kHz path: the three channels written out on local floats (the law of the module
        docstring, channel by channel in the same arithmetic order as a per-channel loop).
        """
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
                ),
                sp,
            )
        self._tick = tick + 1
        if not (_isfinite(phi + theta + psi + dphi + dtheta + dpsi) and dt_s > 0.0):
            return self._last_out  # a NaN estimate: hold the last valid command (as rfl.py)
        if self._rm_initialized:
            rm0, rm1, rm2 = self._rm
            rr0, rr1, rr2 = self._rm_rate
        else:
            # Start the reference model on the vehicle, so arming in any attitude gives no kick.
            rm0, rm1, rm2 = phi, theta, psi
            rr0, rr1, rr2 = dphi, dtheta, dpsi
            self._rm_initialized = True

        if self.translational.limits is not self._clamp_limits or self.params is not self._const_params:
            self._set_clamps(self.translational.limits)  # limits are assignable: refresh the clamps
        (
            c0, c1, c2, w2_0, w2_1, w2_2, zw2_0, zw2_1, zw2_2, kp0, kp1, kp2, kd0, kd1, kd2,
            p12_0, p22_0, p12_1, p22_1, p12_2, p22_2, dz, kv, ka, ixx, iyy, izz, mass, arm_kf, km,
        ) = self._const  # fmt: skip
        cmd0, cmd1, cmd2, cr0, cr1, cr2, acc_down = self._tgt

        # Hedged reference model (command error clamped), tracking errors, per channel.
        d = cmd0 - rm0
        d = -c0 if d < -c0 else c0 if d > c0 else d
        a_crm0 = w2_0 * d + zw2_0 * (cr0 - rr0)
        e0 = rm0 - phi
        ed0 = rr0 - dphi
        d = cmd1 - rm1
        d = -c1 if d < -c1 else c1 if d > c1 else d
        a_crm1 = w2_1 * d + zw2_1 * (cr1 - rr1)
        e1 = rm1 - theta
        ed1 = rr1 - dtheta
        d = (cmd2 - rm2 + _PI) % _TWO_PI - _PI
        d = -c2 if d < -c2 else c2 if d > c2 else d
        a_crm2 = w2_2 * d + zw2_2 * (cr2 - rr2)
        e2 = (rm2 - psi + _PI) % _TWO_PI - _PI
        ed2 = rr2 - dpsi

        if self.adapt:
            # NN output and, outside the dead-zone (6.13), its update (6.12) right away: the
            # update changes nothing this call reads (v_ad is already out, the hedge is not an input).
            # A network with W = 0 inside the dead-zone is skipped: W^T sigma is exactly 0 for any
            # finite V, and there is nothing to learn (the common case in nominal flight).
            vp0, vp1, vp2 = self._v_prev
            nn0, nn1, nn2 = self.networks
            w_zero = self._zero_w
            if e0 > dz or e0 < -dz:
                vad0 = nn0.step(e0, phi, kv * rr0, kv * dphi, ka * vp0, p12_0 * e0 + p22_0 * ed0, dt_s)
            elif nn0.w == w_zero:
                vad0 = 0.0
            else:
                vad0 = nn0.step(e0, phi, kv * rr0, kv * dphi, ka * vp0, None, dt_s)
            if e1 > dz or e1 < -dz:
                vad1 = nn1.step(e1, theta, kv * rr1, kv * dtheta, ka * vp1, p12_1 * e1 + p22_1 * ed1, dt_s)
            elif nn1.w == w_zero:
                vad1 = 0.0
            else:
                vad1 = nn1.step(e1, theta, kv * rr1, kv * dtheta, ka * vp1, None, dt_s)
            if e2 > dz or e2 < -dz:
                vad2 = nn2.step(e2, 0.0, kv * rr2, kv * dpsi, ka * vp2, p12_2 * e2 + p22_2 * ed2, dt_s)
            elif nn2.w == w_zero:
                vad2 = 0.0
            else:
                vad2 = nn2.step(e2, 0.0, kv * rr2, kv * dpsi, ka * vp2, None, dt_s)
            u1 = a_crm0 + kp0 * e0 + kd0 * ed0 - vad0
            u2 = a_crm1 + kp1 * e1 + kd1 * ed1 - vad1
            u3 = a_crm2 + kp2 * e2 + kd2 * ed2 - vad2
            self.last_v_ad = (vad0, vad1, vad2)
        else:
            u1 = a_crm0 + kp0 * e0 + kd0 * ed0
            u2 = a_crm1 + kp1 * e1 + kd1 * ed1
            u3 = a_crm2 + kp2 * e2 + kd2 * ed2
            self.last_v_ad = (0.0, 0.0, 0.0)

        # Dynamic inversion with the believed model, tau_body = W^-T (M_hat v + C_hat eta_dot),
        # evaluated in body axes (euler_dynamics.body_torque_from_euler_accel, shared with rfl.py).
        tx, ty, tz = _body_torque(
            u1, u2, u3, sph, cph, sth, cth, dphi, dtheta, dpsi, wx, wy, wz, ixx, iyy, izz
        )
        # Thrust: translational.tilt_compensated_thrust_n, inline.
        thrust = self._thrust_direct_n
        if thrust != thrust:  # NaN: no thrust target
            c = cph * cth
            c = 0.5 if c < 0.5 else c
            thrust = mass * (GRAVITY_MPS2 - acc_down) / c
        out = mix(thrust if thrust > 0.0 else 0.0, tx, ty, tz, self.params)

        # Hedge: what the mixer did not deliver, as an Euler-angle acceleration.
        if self.pch:
            r1, r2, r3, r4 = out.rotor_cmd_rpm
            s1, s2, s3, s4 = r1 * r1, r2 * r2, r3 * r3, r4 * r4
            # W^-1 I^-1 (shortfall): euler_dynamics.euler_rates of the body-axis acceleration deficit.
            hp = (tx - arm_kf * (s4 - s2)) / ixx
            hq = (ty - arm_kf * (s1 - s3)) / iyy
            hr = (tz - km * (s2 + s4 - s1 - s3)) / izz
            t = (hq * sph + hr * cph) / cth
            h0, h1, h2 = hp + t * sth, hq * cph - hr * sph, t
            hedge = (h0, h1, h2)
            # Semi-implicit Euler of the hedged reference model.
            rr0 += (a_crm0 - h0) * dt_s
            rr1 += (a_crm1 - h1) * dt_s
            rr2 += (a_crm2 - h2) * dt_s
        else:
            hedge = (0.0, 0.0, 0.0)
            rr0 += a_crm0 * dt_s
            rr1 += a_crm1 * dt_s
            rr2 += a_crm2 * dt_s
        out.hedge_radps2 = hedge
        self.last_hedge = hedge
        self._rm_rate = (rr0, rr1, rr2)
        self._rm = (rm0 + rr0 * dt_s, rm1 + rr1 * dt_s, (rm2 + rr2 * dt_s + _PI) % _TWO_PI - _PI)
        self._v_prev = (u1, u2, u3)
        self._last_out = out
        return out
