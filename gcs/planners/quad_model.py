"""Linear models of a quadcopter flown through its own position controller (Zhao 2012 ch. 4).

Zhao's Assumption 1: each vehicle's autopilot tracks a commanded position, and that closed loop
is a linear system x+ = A x + B u with state [position; velocity] (Zhao (4.2): outputs = state)
and input the commanded position u = [N_cmd, E_cmd, D_cmd]. The thesis gives no numbers, so we
derive them from the onboard controller we fly: PX4's cascade (vehicles/control/pid.py) is
  v_sp = K_p (u - p),   a = K_v (v_sp - v)   =>   p'' = K_v K_p (u - p) - K_v p',
a second-order loop with omega_n^2 = K_v K_p and 2 zeta omega_n = K_v, valid while the speed
and tilt limits do not bind (the MPC keeps |v| <= 5 m/s). Discretised exactly (zero-order hold).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True, slots=True)
class AxisLoop:
    """p'' = omega^2 (u - p) - 2 zeta omega p' for one axis."""

    omega_radps: float
    zeta: float

    @classmethod
    def from_cascade(cls, pos_p: float, vel_p: float) -> AxisLoop:
        if not (np.isfinite(pos_p) and np.isfinite(vel_p) and pos_p > 0 and vel_p > 0):
            raise ValueError(f"cascade gains must be finite and > 0, got pos_p={pos_p}, vel_p={vel_p}")
        omega = float(np.sqrt(pos_p * vel_p))
        return cls(omega, vel_p / (2.0 * omega))


# PX4's defaults (MPC_XY_P 0.95, MPC_XY_VEL_P_ACC 1.8, MPC_Z_P 1.0, MPC_Z_VEL_P_ACC 4.0), as in
# vehicles/control/pid.py: omega 1.31 rad/s, zeta 0.69 horizontally; 2 rad/s, zeta 1 vertically.
PX4_HORIZONTAL = AxisLoop.from_cascade(0.95, 1.8)
PX4_VERTICAL = AxisLoop.from_cascade(1.0, 4.0)


def continuous_model(loops: list[AxisLoop]) -> tuple[np.ndarray, np.ndarray]:
    """(A_c, B_c) for state [p_1..p_d, v_1..v_d], input [u_1..u_d], one loop per axis."""
    d = len(loops)
    a = np.zeros((2 * d, 2 * d))
    b = np.zeros((2 * d, d))
    for k, loop in enumerate(loops):
        a[k, d + k] = 1.0
        a[d + k, k] = -(loop.omega_radps**2)
        a[d + k, d + k] = -2.0 * loop.zeta * loop.omega_radps
        b[d + k, k] = loop.omega_radps**2
    return a, b


def zoh(a_c: np.ndarray, b_c: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (MATLAB's c2d)."""
    n, m = b_c.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a_c
    block[:n, n:] = b_c
    e = expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


def position_command_model(
    dt_s: float,
    dims: int = 2,
    horizontal: AxisLoop = PX4_HORIZONTAL,
    vertical: AxisLoop = PX4_VERTICAL,
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (A, B) of the position-command quad in 2-D (N, E) or 3-D (N, E, D)."""
    if dims not in (2, 3):
        raise ValueError(f"dims must be 2 or 3, got {dims}")
    loops = [horizontal, horizontal] + ([vertical] if dims == 3 else [])
    return zoh(*continuous_model(loops), dt_s)
