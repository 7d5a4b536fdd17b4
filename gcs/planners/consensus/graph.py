"""Zhu 2017's directed communication graph and the convergence condition of its consensus.

Method note: docs/methods/zhu2017_consensus.md sections 1 and 2 (Convergence). An edge e_ij
runs from U_j to U_i: U_i receives U_j's position and velocity (its coordination variables),
with weight a_ij > 0; a_ii = 0. Missions write edges as [from, to] = [U_j, U_i]. The Laplacian
is L = D - A (D the in-degrees). Second-order consensus (9) on one axis, stacked positions and velocities, is
x' = Gamma x with Gamma = [[0, I], [-L, -gamma L]]; it converges (every rho_iF -> a common value,
every velocity -> a common value) iff Gamma has exactly two zero eigenvalues and all others in
the open left half-plane, which needs a directed spanning tree (Ren & Beard 2007); Gamma's
eigenvalues are the roots of mu^2 + gamma lambda mu + lambda = 0 for each eigenvalue lambda of L.
Pure computation (numpy), no state.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from gcs.planners.graphs import reached_from

# Eigenvalues closer to 0 than this are the consensus's own zeros (the common value's two modes).
ZERO_EIGENVALUE_TOLERANCE = 1e-9


def adjacency(
    vehicle_ids: Sequence[str], edges: Iterable[tuple[str, str]], weight: float = 1.0
) -> np.ndarray:
    """A with A[i, j] = a_ij = weight for every edge [j, i] (i receives j), in `vehicle_ids` order."""
    index = {vid: k for k, vid in enumerate(vehicle_ids)}
    a = np.zeros((len(vehicle_ids), len(vehicle_ids)))
    for src, dst in edges:
        if src != dst:
            a[index[dst], index[src]] = weight
    return a


def complete_edges(vehicle_ids: Sequence[str]) -> list[tuple[str, str]]:
    """Every vehicle hears every other (both directions)."""
    return [(j, i) for i in vehicle_ids for j in vehicle_ids if i != j]


def laplacian(a: np.ndarray) -> np.ndarray:
    return np.diag(a.sum(axis=1)) - a


def consensus_matrix(a: np.ndarray, gamma_s: float) -> np.ndarray:
    """Gamma = [[0, I], [-L, -gamma L]] of (9) for one axis (positions then velocities)."""
    n = len(a)
    lap = laplacian(a)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-lap, -gamma_s * lap]])


def consensus_eigenvalues(a: np.ndarray, gamma_s: float) -> np.ndarray:
    """The 2n eigenvalues of Gamma: for each eigenvalue lambda of L, the two roots of
    mu^2 + gamma lambda mu + lambda = 0 (det(mu^2 I + gamma mu L + L) = 0). Computed this way
    rather than by eig(Gamma): Gamma's zero eigenvalue is a 2 x 2 Jordan block, which numerical
    eigensolvers split into +-1e-8 (the sign of it meaningless)."""
    out = []
    for lam in np.linalg.eigvals(laplacian(a)).astype(complex):
        root = np.sqrt((gamma_s * lam) ** 2 - 4.0 * lam)
        out += [0.5 * (-gamma_s * lam + root), 0.5 * (-gamma_s * lam - root)]
    return np.array(out)


def converges(a: np.ndarray, gamma_s: float) -> tuple[bool, float]:
    """(whether (9) reaches consensus, the largest real part of Gamma's other eigenvalues).

    Consensus: L has a simple zero eigenvalue (there is a directed spanning tree), which gives
    Gamma's two zero eigenvalues (the common position and velocity), and every other eigenvalue
    of Gamma has a negative real part."""
    lam = np.linalg.eigvals(laplacian(a)).astype(complex)
    scale = max(1.0, float(np.abs(a).sum()))
    order = np.argsort(np.abs(lam))
    if abs(lam[order[0]]) > ZERO_EIGENVALUE_TOLERANCE * scale or (
        len(lam) > 1 and abs(lam[order[1]]) <= ZERO_EIGENVALUE_TOLERANCE * scale
    ):
        return False, 0.0  # no spanning tree: a repeated zero eigenvalue of L
    others = consensus_eigenvalues(a, gamma_s)
    others = np.delete(others, [2 * order[0], 2 * order[0] + 1])
    worst = float(others.real.max()) if others.size else -np.inf
    return worst < 0.0, worst


def spanning_tree_root(vehicle_ids: Sequence[str], edges: list[tuple[str, str]]) -> tuple[str, list[str]]:
    """(a root whose information reaches every vehicle, []) when the graph has a directed spanning
    tree; otherwise (the vehicle reaching the most others, first in mission order on ties, the
    vehicles it cannot reach)."""
    best, best_missing = vehicle_ids[0], list(vehicle_ids[1:])
    for root in vehicle_ids:
        reached = reached_from(root, edges)
        missing = [vid for vid in vehicle_ids if vid not in reached]
        if not missing:
            return root, []
        if len(missing) < len(best_missing):
            best, best_missing = root, missing
    return best, best_missing
