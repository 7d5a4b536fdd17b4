"""hold_mpc's fallback law: the Table 5.1 LQR on the linear model towards the slot.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §10.8 (the fallbacks). When no horizon is
feasible and the previous plan has run out, the follower flies this law's path for
TERMINAL_LAW_S (refused when that path would enter an obstacle: the law knows nothing of
obstacles, so the planner holds position instead). The same law, its input held per block, is
the warm start of a QP without a plan to shift.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.model import NU, NX, POS, HoldModel
from gcs.planners.hold_mpc.plan import Plan

Halfspaces = tuple[np.ndarray, np.ndarray]

TERMINAL_LAW_CLIP_M = 0.5  # the position error per axis, so the fallback's own speed stays moderate
TERMINAL_LAW_S = 2.0


def terminal_law_steps(config: HoldMpcConfig) -> int:
    return max(1, int(round(TERMINAL_LAW_S / config.model_step_s)))


def terminal_law_input(
    model: HoldModel, input_limits: np.ndarray, x: np.ndarray, ref: np.ndarray
) -> np.ndarray:
    """u = K (x - x_ref), the position error clipped to TERMINAL_LAW_CLIP_M per axis, u clipped to
    the input bounds."""
    err = x - ref
    err[POS] = np.clip(err[POS], -TERMINAL_LAW_CLIP_M, TERMINAL_LAW_CLIP_M)
    return np.clip(model.k_lqr @ err, -input_limits, input_limits)


def terminal_law_plan(
    model: HoldModel,
    input_limits: np.ndarray,
    config: HoldMpcConfig,
    x0,
    refs: np.ndarray,
    t0_s: float,
    obstacles: Sequence[Halfspaces] = (),
) -> Plan | None:
    """The law flown on the linear model along refs (terminal_law_steps + 1 reference states, the
    slot pushed out of the obstacles); None when that path would enter an (inflated) obstacle."""
    steps = len(refs) - 1
    xs = np.empty((steps + 1, NX))
    us = np.empty((steps, NU))
    x = np.asarray(x0, float).copy()
    xs[0] = x
    for j in range(steps):
        u = terminal_law_input(model, input_limits, x, refs[j])
        x = model.a @ x + model.b @ u
        xs[j + 1] = x
        us[j] = u
    for a, b in obstacles:
        if np.any(np.all(xs[:, POS] @ a.T < b, axis=1)):
            return None
    return Plan(t0_s, config.model_step_s, xs, us, 1, 0, float("nan"), source="terminal_law")


def held_terminal_law_start(
    model: HoldModel, input_limits: np.ndarray, x0, refs: np.ndarray, blocks: int, nb: int
) -> np.ndarray:
    """A QP's primal warm start [U_0..U_{H-1}; X_0..X_H]: the law's input at each block start,
    held over the block (dynamically consistent, so ADMM starts on the equality rows)."""
    u = np.empty((blocks, NU))
    xb = np.empty((blocks + 1, NX))
    x = xb[0] = np.asarray(x0, float)
    for i in range(blocks):
        u[i] = terminal_law_input(model, input_limits, x, refs[i * nb])
        x = xb[i + 1] = model.apow[nb] @ x + model.gsum[nb] @ u[i]
    return np.concatenate([u.ravel(), xb.ravel()])
