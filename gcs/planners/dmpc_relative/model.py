"""The error-state model of dmpc_relative and its terminal law (the paper's (16)-(18), (40)-(43)).

Method note: docs/methods/dmpc_relative_sensing_2022.md section 2 (the reconstruction: the
paper's equations are lost) and section 4 (Theorem 1). Per axis the error e of a UAV (against
the reference for the leader, against its neighbours' positions plus the desired offsets for a
follower) obeys e'' = nu, nu the virtual input (acceleration minus the neighbour's / reference's
acceleration); zero-order hold at T gives, for X = [e; e'] (3 + 3),

    X(k+1) = A X(k) + B nu(k),   A = [[I, T I], [0, I]],   B = [[T^2/2 I], [T I]]      ("(18)")

Terminal law: the backstepping input of Theorem 1, nu = -(1 + k1 k2) e - (k1 + k2) e', whose
closed loop e'' + (k1 + k2) e' + (1 + k1 k2) e = 0 ("(40)") is asymptotically stable for every
k1, k2 > 0 ("(41)-(43)"). Its infinite-horizon cost under the stage cost X'QX + nu'R nu is the
terminal cost X'PX, P from the discrete Lyapunov equation of the sampled closed loop: then the
shifted plan plus one step of the terminal law is a feasible candidate whose cost is at most
the previous optimum minus the first stage (the paper's formation-stability argument).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

AXES = 3
NX = 2 * AXES  # [p (3); v (3)]
NU = AXES


def double_integrator(sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the sampled 3-axis double integrator, state [p; v], input acceleration."""
    t = float(sample_time_s)
    eye = np.eye(AXES)
    a = np.block([[eye, t * eye], [np.zeros((AXES, AXES)), eye]])
    b = np.vstack([0.5 * t * t * eye, t * eye])
    return a, b


def backstepping_gain(k1: float, k2: float) -> np.ndarray:
    """K of the terminal law nu = K X = -(1 + k1 k2) e - (k1 + k2) e' (3 x 6)."""
    eye = np.eye(AXES)
    return np.hstack([-(1.0 + k1 * k2) * eye, -(k1 + k2) * eye])


def continuous_poles(k1: float, k2: float) -> np.ndarray:
    """Roots of s^2 + (k1 + k2) s + (1 + k1 k2): the eigenvalues of the closed loop (40)."""
    return np.roots([1.0, k1 + k2, 1.0 + k1 * k2])


def sampled_spectral_radius(k1: float, k2: float, sample_time_s: float) -> float:
    """Largest |eigenvalue| of A + B K: below 1 when the sampled terminal law is stable."""
    a, b = double_integrator(sample_time_s)
    return float(np.max(np.abs(np.linalg.eigvals(a + b @ backstepping_gain(k1, k2)))))


@dataclass(frozen=True, slots=True)
class ErrorModel:
    """Everything the QP of one UAV needs of the model: A, B, the weights, K and P."""

    sample_time_s: float
    a: np.ndarray
    b: np.ndarray
    q: np.ndarray  # stage weight on X (6 x 6)
    r: np.ndarray  # stage weight on nu (3 x 3)
    k: np.ndarray  # terminal law (3 x 6)
    p: np.ndarray  # terminal cost (6 x 6)

    def stage_cost(self, x_err: np.ndarray, nu: np.ndarray) -> float:
        return float(x_err @ self.q @ x_err + nu @ self.r @ nu)

    def terminal_cost(self, x_err: np.ndarray) -> float:
        return float(x_err @ self.p @ x_err)


def error_model(
    sample_time_s: float,
    position_weight: float,
    velocity_weight: float,
    input_weight: float,
    k1: float,
    k2: float,
) -> ErrorModel:
    """The model, Q = diag(qp I, qv I), R = r I, the terminal law and its Lyapunov cost P.

    Raises ValueError when the sampled terminal law is not stable (then no P exists)."""
    a, b = double_integrator(sample_time_s)
    k = backstepping_gain(k1, k2)
    closed = a + b @ k
    radius = float(np.max(np.abs(np.linalg.eigvals(closed))))
    if radius >= 1.0:
        raise ValueError(
            f"the terminal law (k1 = {k1:g}, k2 = {k2:g}) is unstable when sampled every "
            f"{sample_time_s:g} s (spectral radius {radius:.3f} >= 1)"
        )
    q = np.diag([position_weight] * AXES + [velocity_weight] * AXES)
    r = input_weight * np.eye(NU)
    # P = closed' P closed + Q + K' R K: the terminal law's cost to go.
    p = scipy.linalg.solve_discrete_lyapunov(closed.T, q + k.T @ r @ k)
    p = 0.5 * (p + p.T)
    return ErrorModel(float(sample_time_s), a, b, q, r, k, p)
