"""The model hold_mpc plans with: the hover linearization (5.6) of the mission's airframe, the
Table 5.1 weights and LQR laws, and what a hold block precomputes from them.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §1.7 (the model), §2.4 (cost), §10.1-10.3 (the
state ordering, the hold blocks, the input bounds). The mass and inertias come from the
vehicle's QuadParams (PlannerContext), so a heavier airframe gets its own B and input bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.planners.periodic_lq import dlqr
from gcs.planners.quad_model import zoh
from vehicles.quadcopter import QuadParams

GRAVITY_MPS2 = 9.81
NX, NU = 12, 4
# State x = [pN pE pD  vN vE vD  phi theta psi  phi_dot theta_dot psi_dot], input
# u = [dT tau_phi tau_theta tau_psi] (thrust deviation from m g in N, torques in N m).
POS, VEL, ANG, RATE = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
Q_DIAG = np.array([0.1] * 6 + [1.0] * 6)  # Table 5.1
R_DIAG = np.full(4, 0.02)  # Table 5.1
QK_DIAG = np.array([1000.0] * 3 + [300.0] * 3 + [1.0] * 6)  # the tightening LQR (method note §10.5)
# Input bounds (project choice, method note §10.3): |dT| <= 0.5 m g; the torque bounds were set
# for the Hummingbird (arm 0.17 m x about 2 N of differential thrust; yaw from k_M / k_F) and
# scale with another airframe's torque authority.
THRUST_FRACTION_OF_WEIGHT = 0.5
HUMMINGBIRD_TILT_TORQUE_NM = 0.35
HUMMINGBIRD_YAW_TORQUE_NM = 0.05


def hover_model(model_step_s: float, params: QuadParams) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (5.6): the hover linearization, ZOH-discretized at model_step_s (NED, psi = 0):
    a_N = -g theta, a_E = g phi, a_D = -dT / m, eta_ddot = tau / I."""
    if not (math.isfinite(model_step_s) and model_step_s > 0):
        raise ValueError(f"model_step_s must be > 0, got {model_step_s}")
    ac = np.zeros((NX, NX))
    bc = np.zeros((NX, NU))
    for a in range(3):
        ac[a, 3 + a] = 1.0
        ac[6 + a, 9 + a] = 1.0
    ac[3, 7] = -GRAVITY_MPS2  # nose up tilts the thrust backwards: a_N = -g theta
    ac[4, 6] = GRAVITY_MPS2  # right roll: a_E = g phi
    bc[5, 0] = -1.0 / params.mass_kg  # more thrust: up (negative down)
    bc[9, 1] = 1.0 / params.ixx_kgm2
    bc[10, 2] = 1.0 / params.iyy_kgm2
    bc[11, 3] = 1.0 / params.izz_kgm2
    return zoh(ac, bc, model_step_s)


def disturbance_input(model_step_s: float) -> np.ndarray:
    """E (12, 3): a constant acceleration d over one step moves p by Td^2/2 d and v by Td d."""
    e = np.zeros((NX, 3))
    for a in range(3):
        e[a, a] = 0.5 * model_step_s**2
        e[3 + a, a] = model_step_s
    return e


def _rotor_headroom_n(params: QuadParams) -> float:
    """How much one rotor can add to its hover thrust."""
    return params.rotor_max_thrust_n - params.weight_n / 4.0


def _tilt_torque_authority_nm(params: QuadParams) -> float:
    return params.arm_m * _rotor_headroom_n(params)


def _yaw_torque_authority_nm(params: QuadParams) -> float:
    return params.k_moment_nm_per_rpm2 / params.k_thrust_n_per_rpm2 * _rotor_headroom_n(params)


def input_limits(params: QuadParams) -> np.ndarray:
    """|dT|, |tau_phi|, |tau_theta|, |tau_psi| bounds of the airframe: 0.5 m g (less where its
    rotors cannot give that much above or below hover), the Hummingbird's torque bounds scaled by
    the airframe's torque authority over the Hummingbird's (exactly them for the Hummingbird)."""
    weight = params.mass_kg * GRAVITY_MPS2
    thrust = min(
        THRUST_FRACTION_OF_WEIGHT * weight,
        4.0 * params.rotor_max_thrust_n - weight,
        weight - 4.0 * params.rotor_min_thrust_n,
    )
    if thrust <= 0.0 or _rotor_headroom_n(params) <= 0.0:
        raise ValueError("the airframe cannot hover: no thrust left above or below its weight")
    ref = QuadParams()  # the Hummingbird (Table 5.2): the QuadParams defaults
    tilt = HUMMINGBIRD_TILT_TORQUE_NM * (_tilt_torque_authority_nm(params) / _tilt_torque_authority_nm(ref))
    yaw = HUMMINGBIRD_YAW_TORQUE_NM * (_yaw_torque_authority_nm(params) / _yaw_torque_authority_nm(ref))
    return np.array([thrust, tilt, tilt, yaw])


@dataclass(frozen=True, eq=False)
class HoldModel:
    """The discretized model of one airframe and what the horizon QPs precompute from it.

    a, b: (5.6) at Td; k_lqr, p_terminal: the Table 5.1 LQR (the terminal law, the conventional
    MPC's terminal cost); k_tight, a_cl: the tightening LQR and its closed loop; e: the
    disturbance input. Within a hold block x_{b,j} = A^j X_b + G_j U_b (apow[j] = A^j, gsum[j] =
    G_j = sum_{i<j} A^i B, j = 0..N); block_hessian (16, 16) and block_linear (N, 16, 12): a
    block's fine-step stage cost as a quadratic form on z_b = [X_b; U_b] (times 2, OSQP's
    1/2 z'Pz) and the map from the stage references to its linear term.
    """

    params: QuadParams
    a: np.ndarray
    b: np.ndarray
    k_lqr: np.ndarray
    p_terminal: np.ndarray
    k_tight: np.ndarray
    a_cl: np.ndarray
    e: np.ndarray
    apow: np.ndarray
    gsum: np.ndarray
    block_hessian: np.ndarray
    block_linear: np.ndarray

    @classmethod
    def build(cls, params: QuadParams, model_step_s: float, block_steps: int) -> HoldModel:
        a, b = hover_model(model_step_s, params)
        r = np.diag(R_DIAG)
        k_lqr, p_terminal = dlqr(a, b, np.diag(Q_DIAG), r)  # Table 5.1 LQR
        k_tight, _ = dlqr(a, b, np.diag(QK_DIAG), r)
        apow, gsum = _hold_maps(a, b, block_steps)
        hessian, linear = _block_cost(apow, gsum, block_steps)
        return cls(
            params, a, b, k_lqr, p_terminal, k_tight, a + b @ k_tight, disturbance_input(model_step_s),
            apow, gsum, hessian, linear,
        )  # fmt: skip


def _hold_maps(a: np.ndarray, b: np.ndarray, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """A^j and G_j = sum_{i<j} A^i B for j = 0..nb."""
    apow = np.empty((nb + 1, NX, NX))
    gsum = np.empty((nb + 1, NX, NU))
    apow[0], gsum[0] = np.eye(NX), 0.0
    for j in range(nb):
        apow[j + 1] = a @ apow[j]
        gsum[j + 1] = a @ gsum[j] + b
    return apow, gsum


def _block_cost(apow: np.ndarray, gsum: np.ndarray, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """A block's stage cost sum_{j<nb} x_{b,j}' Q x_{b,j} + nb U_b' R U_b on z_b = [X_b; U_b]:
    its Hessian (times 2) and the map from the stage references to its linear term (-2 M_j' Q)."""
    maps = np.concatenate([apow[:nb], gsum[:nb]], axis=2)  # (nb, 12, 16)
    hess = 2.0 * np.einsum("jmc,m,jmd->cd", maps, Q_DIAG, maps)
    hess[NX:, NX:] += 2.0 * nb * np.diag(R_DIAG)
    return 0.5 * (hess + hess.T), -2.0 * np.einsum("jmc,m->jcm", maps, Q_DIAG)
