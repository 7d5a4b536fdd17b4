"""reach_mpc's prediction model: the quad linearised about hover (spec §1.7, eq. 5.6), NED.

State x = (p_N, p_E, p_D, v_N, v_E, v_D, pitch, roll); input u = (pitch_cmd, roll_cmd, a_T),
a_T = (T - m g) / m the thrust's deviation from hover as an acceleration. Hover linearisation
(yaw 0): a_N = -g pitch, a_E = g roll, a_D = -a_T; the attitude loop (nn_adaptive) follows its
command as a first-order lag tau (project choice). Zero-order hold at step_s (scipy expm).
Method note: docs/methods/zhao2012_ch6_reach.md.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

G_MPS2 = 9.81
NX, NU = 8, 3
POS, VEL, ANG = slice(0, 3), slice(3, 6), slice(6, 8)


def continuous(tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    a = np.zeros((NX, NX))
    b = np.zeros((NX, NU))
    a[0:3, 3:6] = np.eye(3)
    a[3, 6] = -G_MPS2
    a[4, 7] = G_MPS2
    a[6, 6] = a[7, 7] = -1.0 / tau_s
    b[6, 0] = b[7, 1] = 1.0 / tau_s
    b[5, 2] = -1.0
    return a, b


def discrete(tau_s: float, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH of `continuous` (the augmented-matrix exponential)."""
    a, b = continuous(tau_s)
    m = np.zeros((NX + NU, NX + NU))
    m[:NX, :NX], m[:NX, NX:] = a, b
    e = expm(m * step_s)
    return e[:NX, :NX], e[:NX, NX:]
