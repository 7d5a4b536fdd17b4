"""central_mpc's deadlock breakers (project choice; docs/methods/zhao2012_mpc_ch1-4.md §3.8):
a convexification that follows its reference never changes its mind by itself.

- A plan pressed against a side face with its goal behind it is pushed along the face towards
  the shorter way round (the direction: gcs.obstacles.detour_direction).
- Two vehicles pressed together on the axis that separates them while their goals lie the other
  way round are pushed apart on another axis.
Both are linear cost terms only, added to q: no refactor, never infeasibility.
"""

from __future__ import annotations

import numpy as np

from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.central_mpc.cost import CostStructure
from gcs.planners.central_mpc.layout import QpLayout

UNBLOCK_M = 0.3  # a reference point this close to its face (or to d_safe) is "pressed against it"


def add_detour_forces(
    q: np.ndarray,
    layout: QpLayout,
    detours: np.ndarray,
    goals: np.ndarray,
    ends: np.ndarray,
    st: CostStructure,
) -> None:
    """A linear cost -F dir . p_t on every predicted point of a blocked vehicle (detours (M, d):
    its summed detour directions), F larger than the goal's pull along the face (weight x
    (tangential distance + 1 m)): the plan slides along the face."""
    n_h, d, ns, nxs = layout.horizon, layout.dims, layout.state_size, layout.nx
    for i in np.nonzero(np.any(detours != 0.0, axis=1))[0]:
        direction = detours[i] / np.linalg.norm(detours[i])
        # beat the goal's pull along the face (its tangential part) by a 1 m spring
        reach = abs(float((goals[i] - ends[i]) @ direction)) + 1.0
        w_stage = st.weights[i, i]
        w_term = st.p_terminal[i * ns, i * ns]
        for t in range(1, n_h + 1):
            w = w_stage if t < n_h else w_term
            q[t * nxs + i * ns : t * nxs + i * ns + d] -= w * reach * direction


def add_pair_pushes(
    q: np.ndarray,
    layout: QpLayout,
    config: CentralMpcConfig,
    margin: np.ndarray,
    sides: dict[int, tuple[int, float]],
    goals: np.ndarray,
    ends: np.ndarray,
    st: CostStructure,
) -> int:
    """For each pair with rows (sides: its axis and sign at the last step) whose reference end
    keeps it within UNBLOCK_M of d_safe on that axis while its goals lie on opposite sides of
    it: push the two apart along the other axis on which they are farthest apart (a linear cost
    of (d_safe + 1 m) x their weight); once that axis separates them more, the rows pick it and
    they can pass. Returns the number of pairs pushed."""
    n_h, d, ns, nxs = layout.horizon, layout.dims, layout.state_size, layout.nx
    pushes = 0
    for k, (axis, sign) in sides.items():
        i, j = layout.pairs[k]
        rel_end = ends[i] - ends[j]
        rel_goal = goals[i] - goals[j]
        tight = 2.0 * margin[-1, axis]  # the rows at the horizon end are tightened by it
        if sign * rel_end[axis] > config.d_safe_m + config.constraint_margin_m + tight + UNBLOCK_M:
            continue
        if sign * rel_goal[axis] >= config.d_safe_m or np.max(np.abs(rel_goal)) < config.d_safe_m:
            continue  # not in each other's way, or goals that conflict anyway
        others = [a for a in range(d) if a != axis]
        alt = max(others, key=lambda a: abs(rel_end[a]))
        side = 1.0 if rel_end[alt] >= 0.0 else -1.0
        for t in range(1, n_h + 1):
            for v, sgn in ((i, side), (j, -side)):
                w = st.weights[v, v] if t < n_h else st.p_terminal[v * ns, v * ns]
                q[t * nxs + v * ns + alt] -= sgn * w * (config.d_safe_m + 1.0)
        pushes += 1
    return pushes
