"""central_mpc's cost: Zhao's (4.13) stacked over the fleet, with the LQR terminal weight
(docs/methods/zhao2012_mpc_ch1-4.md §3.4, §3.6).

  min  sum_{t=0}^{N-1} ( |x_t - x^e_t|^2_Q + |u_t - u^e_t|^2_R ) + |x_N - x^e_N|^2_P

- Zhao's outputs are the whole state (C = I, Q_f = Q_l = I on [p; v]): the target and the
  formation terms weigh positions AND velocities (velocity reference: the leader's).
- A group led by a vehicle: its leader pays target_weight |s_L - s_target|^2 (Zhao's leader,
  who alone knows the target); a group led by the virtual leader: every member pays it towards
  its slot. Vehicles in no group hold their slot behind the mission's virtual leader.
- Formation: EVERY pair of a group pays |s_i - s_j - L_ij|^2 (the complete graph: centralized,
  nothing is lost by using all edges), with the edge weight formation_weight / (n_group - 1)
  (project choice): the Laplacian of K_n scaled so its shape modes sit at ~formation_weight
  whatever the group size. Groups do not couple each other's cost.
- R = input_weight I on u - u^e, u^e the command that holds the formation equilibrium (the
  spec's reconstruction of (4.13); never |u|, which pulls to the origin).
All terms vanish at the equilibrium x^e, so the cost is the quadratic form of e = x - x^e with
Q = W (x) I_2d (W = target indicators + weighted Laplacian); P is the LQR (periodic_lq.dlqr) of
e+ = A e + B w with (Q, R) (spec §3.4 [PROPOSAL]: centralized = a period of one), solved per
axis, and recomputed (OSQP then refactors once) only when the groups or the flown vehicles
change. Its gain K is the fallback terminal law.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planners.central_mpc.layout import CostPattern, QpLayout
from gcs.planners.central_mpc.model import FleetModel
from gcs.planners.periodic_lq import dlqr

# groups as the cost sees them: (leader id or None for the virtual leader, member ids) per group
GroupKey = tuple[tuple[str | None, tuple[str, ...]], ...]
MAX_CACHED_STRUCTURES = 64


@dataclass(frozen=True, eq=False)
class CostStructure:
    """What the cost looks like for one set of groups and flown vehicles."""

    key: tuple
    weights: np.ndarray  # W (M, M): target indicators + weighted Laplacian
    p_terminal: np.ndarray  # (nx, nx)
    k_terminal: np.ndarray  # (nu, nx): w = K e


def formation_weights(
    groups: GroupKey, flown: list[int], index: dict[str, int], target_weight: float, formation_weight: float
) -> np.ndarray:
    """W (M, M): target indicators + the complete-graph Laplacian of each group."""
    m = len(index)
    w = np.zeros((m, m))
    flown_set = set(flown)
    for leader_id, member_ids in groups:
        members = [index[v] for v in member_ids if v in index and index[v] in flown_set]
        if leader_id is None:
            for i in members:
                w[i, i] += target_weight
        elif index.get(leader_id) in flown_set:
            w[index[leader_id], index[leader_id]] += target_weight
        if len(members) > 1:
            we = formation_weight / (len(members) - 1)
            for a_, i in enumerate(members):
                for j in members[a_ + 1 :]:
                    w[i, i] += we
                    w[j, j] += we
                    w[i, j] -= we
                    w[j, i] -= we
    return w


def terminal_weight(
    model: FleetModel, weights: np.ndarray, input_weight: float
) -> tuple[np.ndarray, np.ndarray]:
    """(P, K): the per-axis DARE of the stacked error system, assembled into the stacked order."""
    m, d, ns = model.vehicles, model.dims, model.state_size
    p_full = np.zeros((model.nx, model.nx))
    k_full = np.zeros((model.nu, model.nx))
    eye = np.eye(m)
    for ax in range(d):
        a2 = model.a1[np.ix_([ax, d + ax], [ax, d + ax])]
        b2 = model.b1[[ax, d + ax], ax]
        a_ax = np.kron(a2, eye)
        b_ax = np.kron(b2[:, None], eye)
        q_ax = np.kron(np.eye(2), weights)
        r_ax = input_weight * eye
        k_ax, p_ax = dlqr(a_ax, b_ax, q_ax, r_ax)
        idx = np.concatenate([np.arange(m) * ns + ax, np.arange(m) * ns + d + ax])
        p_full[np.ix_(idx, idx)] = p_ax
        k_full[np.ix_(np.arange(m) * d + ax, idx)] = k_ax
    return p_full, k_full


def stage_weight(weights: np.ndarray, state_size: int) -> np.ndarray:
    """Stage weight on the stacked state: W (x) I_2d (Zhao's outputs are the whole state)."""
    return np.kron(weights, np.eye(state_size))


def cost_values(
    layout: QpLayout, pattern: CostPattern, weights: np.ndarray, p_terminal: np.ndarray, input_weight: float
) -> np.ndarray:
    """Values of the P pattern (upper triangle) in the order of (pattern.rows, pattern.cols)."""
    rows, cols, n_x = pattern.rows, pattern.cols, layout.nx
    vals = np.full(len(rows), input_weight)
    is_x = rows < layout.states_end
    t = rows[is_x] // n_x
    lr, lc = rows[is_x] % n_x, cols[is_x] % n_x
    q_stage = stage_weight(weights, layout.state_size)
    vals[is_x] = np.where(t < layout.horizon, q_stage[lr, lc], p_terminal[lr, lc])
    return vals


def linear_cost(
    layout: QpLayout, structure: CostStructure, xe: np.ndarray, ue: np.ndarray, input_weight: float
) -> np.ndarray:
    """q of the QP: the cross terms of |x - x^e|^2 and |u - u^e|^2 (x_0 is fixed: no term)."""
    n_h, nxs = layout.horizon, layout.nx
    q = np.zeros(layout.nz)
    q_stage = stage_weight(structure.weights, layout.state_size)
    q[nxs : n_h * nxs] = -(xe[1:n_h] @ q_stage).ravel()
    q[n_h * nxs : (n_h + 1) * nxs] = -structure.p_terminal @ xe[n_h]
    q[(n_h + 1) * nxs :] = -input_weight * ue.ravel()
    return q


class CostStructures:
    """The cost structure per (groups, flown vehicles), computed once and cached."""

    def __init__(
        self,
        model: FleetModel,
        index: dict[str, int],
        target_weight: float,
        formation_weight: float,
        input_weight: float,
    ) -> None:
        self._model = model
        self._index = index
        self._target_weight, self._formation_weight = target_weight, formation_weight
        self.input_weight = input_weight
        self._cache: dict[tuple, CostStructure] = {}

    def weights_for(self, groups: GroupKey, flown: list[int]) -> np.ndarray:
        return formation_weights(groups, flown, self._index, self._target_weight, self._formation_weight)

    def structure_for(self, groups: GroupKey, flown: list[int]) -> CostStructure:
        key = (groups, tuple(flown))
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        w = self.weights_for(groups, flown)
        p_term, k_term = terminal_weight(self._model, w, self.input_weight)
        structure = CostStructure(key, w, p_term, k_term)
        if len(self._cache) > MAX_CACHED_STRUCTURES:
            self._cache.clear()
        self._cache[key] = structure
        return structure
