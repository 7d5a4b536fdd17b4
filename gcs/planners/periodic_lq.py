"""Periodic LQ for multiplexed MPC (Zhao 2012 §4.3.2, Appendix B (B-1)-(B-5), Remark 4).

Everything is in error coordinates (spec proposal, §3.4): x - x_e, u - u_e, so the linear terms of
(B-2) vanish (q = 0, r = 0, g = 0) and the terminal cost is F(x) = x' P x.

`periodic_riccati(a, b_list, q, r, schedule)`: the recursion (B-2)/(B-4) for a periodic system
x_{k+1} = A x_k + B_{s(k)} v_k, s(k) = schedule[k mod len(schedule)], iterated backwards until
P_k = P_{k+len} (the periodic fixed point), in the printed convention (the state at the current step
is penalised, P_k = Q + A'P_{k+1}A - A'P_{k+1}B (R + B'P_{k+1}B)^-1 B'P_{k+1}A), so that along the
closed loop v_k = K_k x_k the cost-to-go V_k(x) = x'P_k x satisfies exactly
V_{k+1}(x_{k+1}) - V_k(x_k) = -(x_k'Q x_k + v_k'R v_k)   (Zhao §4.4.1 condition (4); claim 7).
The monodromy Psi = Phi_{p-1} ... Phi_0, Phi_j = A + B_{s(j)} K_j (B-5) decides stability.

`fleet_model(a, b, n_vehicles)`: the multiplexed fleet (4.6)-(4.7) read as in the original MMPC
(Ling/Maciejowski, Zhao's ref [51]; spec §3.3): the plant runs at the slot period, every vehicle
holds its last command, and at slot k only vehicle s(k) changes it. State z = [x_1..x_m, u_1..u_m]
(the held commands are states), input of slot k = the increment Delta u of vehicle s(k):
    z+ = [[A, B], [0, I]] z + [[B E_s], [E_s]] dU.
Reconstruction choice: (4.7) printed literally (only B_s u_s, other inputs zero) would mean the
unscheduled vehicles command their equilibrium, which is not a hold; the Delta-u form is the hold.
The stage cost puts Q on the vehicle states, R on the held commands (Zhao's ||u - u_e||_R) and
R_delta on the increment (needed so the Riccati input weight is positive definite).

`vehicle_lq(a, b, q, r)`: one vehicle on its own sample grid (it updates every step: schedule (0,)),
the per-vehicle terminal cost and law of Remark 2 (terminal ingredients per vehicle from its own and
its neighbours' information). `robust_spectral_radius(a, b, k, eps)`: Remark 4's check
max over A(1 - eps), A(1 + eps) of rho(A' + B K) (the +-eps vertices of the relative uncertainty set (4.4)).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solve_discrete_are


@dataclass(frozen=True)
class PeriodicLq:
    """Periodic solution: phase j has cost-to-go P[j] (before slot j acts) and gain K[j] (v_j = K[j] x)."""

    schedule: tuple[int, ...]
    p: tuple[np.ndarray, ...]
    k: tuple[np.ndarray, ...]
    monodromy: np.ndarray
    spectral_radius: float
    iterations: int


def _check_finite(name: str, m: ArrayLike) -> np.ndarray:
    arr = np.asarray(m, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def periodic_riccati(
    a: ArrayLike,
    b_list: Sequence[ArrayLike],
    q: ArrayLike,
    r: ArrayLike | list[ArrayLike] | tuple[ArrayLike, ...],
    schedule: Sequence[int],
    tol: float = 1e-10,
    max_iter: int = 20000,
) -> PeriodicLq:
    """Backward (B-2)/(B-4) recursion to the periodic fixed point.

    a (n,n); b_list: one (n, m_j) input matrix per channel j; q (n,n) >= 0; r: one (m_j, m_j) > 0 per
    channel, or a single matrix used for all; schedule: channel index per slot.
    """
    a = _check_finite("a", a)
    bs = [_check_finite("b", b) for b in b_list]
    q = _check_finite("q", q)
    n = a.shape[0]
    sched = tuple(int(s) for s in schedule)
    if not sched or any(s < 0 or s >= len(bs) for s in sched):
        raise ValueError(f"schedule {schedule} must be non-empty indices into {len(bs)} channels")
    rs = (
        [_check_finite("r", x) for x in r]
        if isinstance(r, (list, tuple))
        else [_check_finite("r", r)] * len(bs)
    )
    for j, (b, rj) in enumerate(zip(bs, rs, strict=True)):
        if b.shape[0] != n or rj.shape != (b.shape[1], b.shape[1]):
            raise ValueError(f"channel {j}: b {b.shape} / r {rj.shape} do not fit n = {n}")
        if np.min(np.linalg.eigvalsh(0.5 * (rj + rj.T))) <= 0:
            raise ValueError(f"channel {j}: r must be positive definite")
    if a.shape != (n, n) or q.shape != (n, n):
        raise ValueError("a and q must be (n, n)")
    period = len(sched)
    p_next = q.copy()  # P at the end of the (far) horizon
    ps: list[np.ndarray] = [q] * period
    ks: list[np.ndarray] = [np.zeros((bs[s].shape[1], n)) for s in sched]
    it = 0
    while it < max_iter:
        it += 1
        p_start = p_next
        for j in reversed(range(period)):
            b = bs[sched[j]]
            pb = p_next @ b
            k = -np.linalg.solve(rs[sched[j]] + b.T @ pb, pb.T @ a)  # (B-4)
            p = q + a.T @ p_next @ (a + b @ k)  # (B-2), with A'PB(R+B'PB)^-1 B'PA = -A'PB K
            p = 0.5 * (p + p.T)
            ps[j], ks[j] = p, k
            p_next = p
        if np.max(np.abs(p_next - p_start)) <= tol * max(1.0, np.max(np.abs(p_next))):
            break
    mono = np.eye(n)
    for j in range(period):  # Psi = Phi_{p-1} ... Phi_0  (B-5)
        mono = (a + bs[sched[j]] @ ks[j]) @ mono
    rho = float(np.max(np.abs(np.linalg.eigvals(mono))))
    return PeriodicLq(sched, tuple(ps), tuple(ks), mono, rho, it)


def monodromy(a: ArrayLike, b_list: Sequence[ArrayLike], lq: PeriodicLq) -> np.ndarray:
    """Psi for a (possibly perturbed) plant a, b_list under the gains of lq (B-5)."""
    mono = np.eye(np.asarray(a).shape[0])
    for j, s in enumerate(lq.schedule):
        mono = (np.asarray(a) + np.asarray(b_list[s]) @ lq.k[j]) @ mono
    return mono


def spectral_radius(m: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(m, dtype=float)))))


def robust_spectral_radius(a: ArrayLike, b: ArrayLike, k: ArrayLike, eps: float) -> float:
    """Remark 4: max over the +-eps vertices of rho((1 +- eps) A + B K)."""
    if not (0.0 <= eps < 1.0):
        raise ValueError("eps must be in [0, 1)")
    a, b, k = (np.asarray(x, dtype=float) for x in (a, b, k))
    return max(spectral_radius(s * a + b @ k) for s in (1.0 - eps, 1.0 + eps))


def dlqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K (u = K x) and the cost-to-go P of the time-invariant discrete LQR (SciPy's DARE): the
    terminal and tracking laws of hold_mpc and central_mpc. vehicle_lq below is the same law
    through the periodic recursion (tests/test_periodic_lq.py checks they agree)."""
    p = solve_discrete_are(a, b, q, r)
    k = -np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    return k, p


def vehicle_lq(a: ArrayLike, b: ArrayLike, q: ArrayLike, r: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(P, K) of one vehicle updating every step (the 1-periodic case of periodic_riccati)."""
    lq = periodic_riccati(a, [b], q, r, (0,))
    return lq.p[0], lq.k[0]


@dataclass(frozen=True)
class FleetModel:
    """The multiplexed fleet (4.6)-(4.7) with held commands as states (see module docstring)."""

    a: np.ndarray  # (m(nx+nu), m(nx+nu))
    b: tuple[np.ndarray, ...]  # per vehicle, (m(nx+nu), nu)
    nx: int
    nu: int
    n_vehicles: int

    def state_index(self, i: int) -> slice:
        return slice(i * self.nx, (i + 1) * self.nx)

    def input_index(self, i: int) -> slice:
        off = self.n_vehicles * self.nx
        return slice(off + i * self.nu, off + (i + 1) * self.nu)


def fleet_model(a: ArrayLike, b: ArrayLike, n_vehicles: int) -> FleetModel:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nx, nu = b.shape
    m = int(n_vehicles)
    if m < 1:
        raise ValueError("need at least one vehicle")
    nz = m * (nx + nu)
    big_a = np.zeros((nz, nz))
    bs = []
    for i in range(m):
        xs, us = slice(i * nx, (i + 1) * nx), slice(m * nx + i * nu, m * nx + (i + 1) * nu)
        big_a[xs, xs] = a
        big_a[xs, us] = b
        big_a[us, us] = np.eye(nu)
        bi = np.zeros((nz, nu))
        bi[xs] = b
        bi[us] = np.eye(nu)
        bs.append(bi)
    return FleetModel(big_a, tuple(bs), nx, nu, m)


def fleet_cost(
    model: FleetModel,
    leaders: tuple[int, ...],
    edges: tuple[tuple[int, int], ...],
    q_target: float,
    q_formation: float,
    r_input: float,
) -> np.ndarray:
    """Stacked stage weight Q: q_target I on each leader's state error (target term of (4.13)),
    q_formation I on (x_i - x_j) for each edge (formation term), r_input I on each held command."""
    nz = model.a.shape[0]
    q = np.zeros((nz, nz))
    eye = np.eye(model.nx)
    for i in leaders:
        s = model.state_index(i)
        q[s, s] += q_target * eye
    for i, j in edges:
        si, sj = model.state_index(i), model.state_index(j)
        q[si, si] += q_formation * eye
        q[sj, sj] += q_formation * eye
        q[si, sj] -= q_formation * eye
        q[sj, si] -= q_formation * eye
    for i in range(model.n_vehicles):
        s = model.input_index(i)
        q[s, s] += r_input * np.eye(model.nu)
    return q


def fleet_periodic_lq(
    model: FleetModel,
    schedule: tuple[int, ...],
    leaders: tuple[int, ...],
    edges: tuple[tuple[int, int], ...],
    q_target: float = 1.0,
    q_formation: float = 1.0,
    r_input: float = 0.1,
    r_delta: float = 0.1,
) -> PeriodicLq:
    """Periodic LQ of the multiplexed fleet for a schedule (vehicle index per slot)."""
    q = fleet_cost(model, leaders, edges, q_target, q_formation, r_input)
    return periodic_riccati(model.a, list(model.b), q, r_delta * np.eye(model.nu), schedule)


def perturbed_fleet_a(model: FleetModel, a_vehicle_perturbed: ArrayLike) -> np.ndarray:
    """The fleet matrix with every vehicle's own A replaced (Remark 4's A + A_hat)."""
    big = model.a.copy()
    for i in range(model.n_vehicles):
        s = model.state_index(i)
        big[s, s] = a_vehicle_perturbed
    return big
