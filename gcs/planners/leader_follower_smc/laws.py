"""The follower's formation laws, one per follower, three axes each (method note section 9.3).

Every law sees the same thing: the follower's slot error e1 = x - x_d (x_d = the leader's
position + the slot offset), its velocity x_dot, the slot's velocity x_dot_d (the leader's) and
acceleration x_ddot_d (the leader's reference), and returns an acceleration setpoint u per axis.

- `SlidingModeLaw` (law: proposed, and sign_smc): the paper's sliding mode per axis,
      s = c e1 + e2 (eq. 30), written s = x_dot - v_cmd with v_cmd = x_dot_d - c e1 clipped to
      the speed limits (inside them exactly eq. 30; a far slot is flown to at the limit),
      u = Mn (x_ddot_d - c e2  - k1 s  - rho_hat switching(s)) + hn(x_dot)
          (eq. 10 per unit Mn; 0 while v_cmd is clipped) (exponential reaching) (robust, eq. 38)
  with the channel law of the onboard SMC (vehicles.control.smc.SlidingChannel: the PIDNN gain of
  eqs. 8-9 with its adaptive law and the piecewise-power `switching`), or the 5-node tanh network
  (gain_network.py) with the same `switching`. sign_smc is the same law with switching = sgn(s)
  and a constant gain (the paper's "before improvement").
- `PidLaw` (law: pid): u = x_ddot_d - K_p e1 - K_i int(e1) - K_d e2, the same speed limits
  (a far slot: v_cmd = x_dot_d - (K_p / K_d) e1 clipped, u = -K_d (x_dot - v_cmd)), no model.
Both limit the output: the horizontal part to the tilt limit's g tan(tilt), the vertical part to
max_vertical_accel_mps2; the gain adaptation and the PID integral are frozen while limited.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.planners.leader_follower_smc.config import LeaderFollowerSmcConfig
from gcs.planners.leader_follower_smc.gain_network import HIDDEN_NODES, Tanh5Gain
from gcs.planners.leader_follower_smc.model import AxisModel
from vehicles.control.smc import ChannelGains, SlidingChannel, SmcGains, switching

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class FollowerLimits:
    """Bounds of one follower: speeds of the surface's velocity command, the output acceleration."""

    max_speed_xy_mps: float
    max_speed_z_mps: float
    max_accel_xy_mps2: float
    max_accel_z_mps2: float


def velocity_command(
    v_d: np.ndarray, e1: np.ndarray, c: np.ndarray, limits: FollowerLimits
) -> tuple[np.ndarray, np.ndarray]:
    """v_cmd = v_d - c e1, its horizontal part scaled to max_speed_xy (direction kept), its vertical
    part clipped; and which axes were limited."""
    v_cmd = v_d - c * e1
    clipped = np.zeros(3, dtype=bool)
    speed = math.hypot(v_cmd[0], v_cmd[1])
    if speed > limits.max_speed_xy_mps:
        v_cmd[:2] *= limits.max_speed_xy_mps / speed
        clipped[:2] = True
    if abs(v_cmd[2]) > limits.max_speed_z_mps:
        v_cmd[2] = math.copysign(limits.max_speed_z_mps, v_cmd[2])
        clipped[2] = True
    return v_cmd, clipped


def limit_acceleration(u: np.ndarray, limits: FollowerLimits) -> tuple[np.ndarray, bool]:
    """The acceleration setpoint within the tilt and vertical bounds, and whether it was limited."""
    out = u.copy()
    horizontal = math.hypot(out[0], out[1])
    limited = False
    if horizontal > limits.max_accel_xy_mps2:
        out[:2] *= limits.max_accel_xy_mps2 / horizontal
        limited = True
    if abs(out[2]) > limits.max_accel_z_mps2:
        out[2] = math.copysign(limits.max_accel_z_mps2, out[2])
        limited = True
    return out, limited


class FollowerLaw:
    """What the planner asks of a law (subclasses below). `s` and `rho_hat` per axis for the
    diagnostics (PID: its velocity error and 0)."""

    s: np.ndarray
    rho_hat: np.ndarray
    limited: bool

    def command(
        self, e1: np.ndarray, v: np.ndarray, v_d: np.ndarray, a_d: np.ndarray, dt_s: float
    ) -> np.ndarray:
        raise NotImplementedError


class SlidingModeLaw(FollowerLaw):
    """The paper's sliding mode on three axes (module docstring)."""

    def __init__(
        self,
        config: LeaderFollowerSmcConfig,
        models: tuple[AxisModel, AxisModel],
        limits: FollowerLimits,
    ) -> None:
        cfg = config
        self.limits = limits
        self.models = (models[0], models[0], models[1])
        self.c = np.array([cfg.c_xy_per_s, cfg.c_xy_per_s, cfg.c_z_per_s])
        self.k1 = np.array([cfg.k1_xy_per_s, cfg.k1_xy_per_s, cfg.k1_z_per_s])
        plain = cfg.law == "sign_smc"
        self.reaching = "sign" if plain else cfg.reaching
        self.smc = SmcGains(alpha_in=cfg.alpha_in, alpha_out=cfg.alpha_out, switching_cap=cfg.switching_cap)
        self.tanh5 = not plain and cfg.gain_network == "tanh5"
        if plain:  # a constant gain: no network output, the floor is the gain
            rho_min, w0, w_max, adapt = cfg.sign_gain_mps2, (0.0, 0.0, 0.0), 0.0, False
        else:
            rho_min, w0, w_max, adapt = (
                cfg.rho_min_mps2,
                cfg.initial_weights_mps2,
                cfg.max_weight_mps2,
                cfg.adapt_gain,
            )
        self.channels = tuple(
            SlidingChannel(
                ChannelGains(
                    float(self.c[i]),
                    float(self.k1[i]),
                    cfg.phi_mps,
                    rho_min,
                    w0,
                    w_max,
                    gamma=cfg.adaptation_rate,
                    leak=cfg.leakage_per_s,
                    s_ref=cfg.input_scale_mps,
                    learn_window=cfg.learn_window,
                ),
                self.reaching,
                self.smc,
                adapt,
            )
            for i in range(3)
        )
        # tanh5: the same total initial weight and the same bound of the gain as the 3 branches
        # (rho_min + 3 w_max), spread over the 5 nodes.
        v0 = np.full(HIDDEN_NODES, sum(w0) / HIDDEN_NODES)
        v_max = 3.0 * w_max / HIDDEN_NODES
        self.networks = tuple(
            Tanh5Gain(
                float(self.c[i]),
                cfg.input_scale_mps,
                cfg.phi_mps,
                rho_min,
                v0,
                v_max,
                cfg.adaptation_rate,
                cfg.leakage_per_s,
                cfg.tanh5_momentum,
                adapt,
                cfg.learn_window,
            )
            for i in range(3)
        )
        self.phi = cfg.phi_mps
        self.s = np.zeros(3)
        self.rho_hat = np.full(3, rho_min)
        self.limited = False

    def command(self, e1, v, v_d, a_d, dt_s):
        v_cmd, clipped = velocity_command(v_d, e1, self.c, self.limits)
        learn = not self.limited
        u = np.zeros(3)
        for i in range(3):
            s = float(v[i] - v_cmd[i])
            a_eq = 0.0 if clipped[i] else float(a_d[i] - self.c[i] * (v[i] - v_d[i]))
            if self.tanh5:
                rho = self.networks[i].update(float(e1[i]), float(v[i] - v_d[i]), s, dt_s, learn)
                sw = switching(
                    s, self.phi, self.reaching, self.smc.alpha_in, self.smc.alpha_out, self.smc.switching_cap
                )
                a = a_eq - self.k1[i] * s - rho * sw
            else:
                a = self.channels[i].reach(s, a_eq, dt_s, learn)
                rho = self.channels[i].rho_hat
            model = self.models[i]
            u[i] = model.mn * a + model.hn(float(v[i]))
            self.s[i], self.rho_hat[i] = s, rho
        out, self.limited = limit_acceleration(u, self.limits)
        return out


class PidLaw(FollowerLaw):
    """The per-axis PID baseline (module docstring): the leader's acceleration fed forward, no model."""

    def __init__(self, config: LeaderFollowerSmcConfig, limits: FollowerLimits) -> None:
        self.limits = limits
        self.kp, self.ki, self.kd = config.pid_kp_per_s2, config.pid_ki_per_s3, config.pid_kd_per_s
        self.integral_limit = config.pid_integral_limit_m_s
        self.integral = np.zeros(3)
        self.s = np.zeros(3)
        self.rho_hat = np.zeros(3)
        self.limited = False

    def command(self, e1, v, v_d, a_d, dt_s):
        ratio = np.full(3, self.kp / self.kd)
        v_cmd, clipped = velocity_command(v_d, e1, ratio, self.limits)
        if not self.limited:  # anti-windup: no integration while the output is limited
            grow = np.where(clipped, 0.0, e1 * dt_s)
            self.integral = np.clip(self.integral + grow, -self.integral_limit, self.integral_limit)
        # kd (v - v_cmd) = kd e2 + kp e1 inside the limits.
        self.s = v - v_cmd
        u = np.where(clipped, 0.0, a_d) - self.kd * self.s - self.ki * self.integral
        out, self.limited = limit_acceleration(u, self.limits)
        return out


def make_law(
    config: LeaderFollowerSmcConfig, models: tuple[AxisModel, AxisModel], limits: FollowerLimits
) -> FollowerLaw:
    """The law the config names, for one follower."""
    if config.law == "pid":
        return PidLaw(config, limits)
    return SlidingModeLaw(config, models, limits)
