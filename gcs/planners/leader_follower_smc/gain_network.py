"""The 5-node tanh variant of Chen & Deng's switching-gain network (method note section 9.4).

Section 5.1 of the paper trains "one hidden layer, 5 hidden nodes, activation tanh" with an
inertia (momentum) of 0.1; its equations (6)-(9) draw the 3-branch P/I/D sigmoid network that
vehicles/control/smc.py builds (the `pid3` choice). This is the other reading, as a selectable
network of the proposed law: the input is the paper's disturbed-motion state x = [e1, e2] (eq. 9:
[phi_a, phi_a_dot]), scaled as the 3-branch network's inputs, z = (c e1, e2) / s_ref; the 5 hidden
nodes are h_j = |tanh(w_j . z)| with fixed unit directions w_j spread over half a turn (0, 36,
72, 108, 144 degrees: every combination of error and rate excites some node; |.| because the
gain must not depend on the sign of the error), and the output is
    rho_hat = rho_min + sum_j v_j h_j.
The output weights adapt by the same Lyapunov-gradient law as the 3-branch network
(v_j_dot = Gamma |s| h_j - lambda (v_j - v0_j), clipped to [0, v_max], learning only while
|s| < learn_window phi and the command is not saturated), discretised with the paper's inertia:
    dv(k) = dt (Gamma |s| h_j - lambda (v_j - v0_j)) + momentum dv(k - 1).
The hidden directions are fixed [reconstruction]: adapting them as well buys nothing for a gain
that only has to grow with |s| and stay bounded. The paper's "20 error-correction iterations"
belong to offline training and are not used.
"""

from __future__ import annotations

import math

import numpy as np

HIDDEN_NODES = 5
_ANGLES_RAD = np.deg2rad(np.arange(HIDDEN_NODES) * 180.0 / HIDDEN_NODES)
DIRECTIONS = np.column_stack([np.cos(_ANGLES_RAD), np.sin(_ANGLES_RAD)])  # (5, 2): w_j


class Tanh5Gain:
    """One axis's 5-node tanh switching-gain network (module docstring)."""

    def __init__(
        self,
        c_per_s: float,
        input_scale: float,
        phi: float,
        rho_min: float,
        v0: tuple[float, ...] | np.ndarray,
        v_max: float,
        gamma: float,
        leak_per_s: float,
        momentum: float = 0.1,
        adapt: bool = True,
        learn_window: float = 1.0,
    ) -> None:
        v0 = np.asarray(v0, dtype=float)
        if v0.shape != (HIDDEN_NODES,) or np.any(v0 < 0) or np.any(v0 > v_max):
            raise ValueError(f"Tanh5Gain.v0 must be {HIDDEN_NODES} weights in [0, v_max], got {v0!r}")
        if not (
            c_per_s > 0 and input_scale > 0 and phi > 0 and rho_min >= 0 and gamma > 0 and leak_per_s >= 0
        ):
            raise ValueError("Tanh5Gain needs c, input_scale, phi, gamma > 0 and rho_min, leak >= 0")
        if not 0.0 <= momentum < 1.0:
            raise ValueError(f"Tanh5Gain.momentum must be in [0, 1), got {momentum!r}")
        self.c, self.scale, self.phi, self.rho_min = c_per_s, input_scale, phi, rho_min
        self.v0, self.v_max, self.gamma, self.leak = v0, v_max, gamma, leak_per_s
        self.momentum, self.adapt, self.learn_window = momentum, adapt, learn_window
        self.reset()

    def reset(self) -> None:
        self.v = self.v0.copy()
        self._dv = np.zeros(HIDDEN_NODES)
        self.hidden = np.zeros(HIDDEN_NODES)
        self.rho_hat = self.rho_min

    def update(self, e1: float, e2: float, s: float, dt_s: float, learn: bool = True) -> float:
        """The gain for this step: hidden outputs from (e1, e2), the weights' step, rho_hat."""
        z = np.array([self.c * e1, e2]) / self.scale
        h = np.abs(np.tanh(DIRECTIONS @ z))
        self.hidden = h
        if self.adapt:
            grow = self.gamma * abs(s) if learn and abs(s) < self.learn_window * self.phi else 0.0
            dv = dt_s * (grow * h - self.leak * (self.v - self.v0)) + self.momentum * self._dv
            v = np.clip(self.v + dv, 0.0, self.v_max)
            self._dv = v - self.v
            self.v = v
        self.rho_hat = float(self.rho_min + self.v @ h)
        return self.rho_hat

    @property
    def finite(self) -> bool:
        return math.isfinite(self.rho_hat) and bool(np.all(np.isfinite(self.v)))
