"""What central_mpc flies when a step has no plan it may fly (a failed solve: infeasible, time
limit, bad data; a bad reference), per vehicle (contract; docs/methods/zhao2012_mpc_ch1-4.md
§3.7):
1. "previous_plan": the last good plan's inputs, shifted, while it lasts (N - 1 steps);
2. "terminal_law": u = u^e + K (x - x^e) (the LQR of the cost), with the offset u - p clipped
   so the model's steady speed stays at 0.9 max_speed, only for a vehicle whose next model step
   stays clear of the inflated obstacles and keeps d_safe from the others' next steps;
3. "hold": command the current position (x_0 is the delay-compensated state: its prediction).
The QP is feasible by construction, so a fallback means OSQP's time limit, bad data or a
vehicle inside an obstacle itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.obstacles import step_crosses
from gcs.planners.base import FormationReference
from gcs.planners.central_mpc.constraints import nearest_obstacles, pairs_violated
from gcs.planners.central_mpc.cost import CostStructure
from gcs.planners.central_mpc.model import FleetModel, Plan, rollout
from gcs.planners.central_mpc.reference import Equilibrium

TERMINAL_SPEED_FRACTION = 0.9  # the terminal law's commands keep the steady speed below this


@dataclass(frozen=True, eq=False)
class Fallback:
    """The commands (M, d) of a fallback step, each flown vehicle's kind, the predicted states
    (N+1, M, 2d) it reports."""

    inputs: np.ndarray
    kinds: dict[str, str]
    states: np.ndarray


def terminal_input(
    model: FleetModel, x: np.ndarray, xe: np.ndarray, ue: np.ndarray, st: CostStructure
) -> np.ndarray:
    """u = u^e + K (x - x^e), with the command offset u - p clipped per axis so that the model's
    steady speed (omega / (2 zeta)) |u - p| stays at 0.9 max_speed: the unconstrained law would
    command positions tens of metres away (and speeds far past the limit)."""
    u = ue + st.k_terminal @ (x - xe)
    p = x.reshape(model.vehicles, model.state_size)[:, : model.dims]
    reach = TERMINAL_SPEED_FRACTION * model.vmax[:, None] * model.lag_s[None, :]
    off = np.clip(u.reshape(model.vehicles, model.dims) - p, -reach, reach)
    return (p + off).ravel()


def unsafe_steps(
    model: FleetModel,
    pairs: tuple[np.ndarray, np.ndarray],
    xm: np.ndarray,
    u_cmd: np.ndarray,
    reference: FormationReference,
    flown: list[int],
    d_safe_m: float,
    max_obstacles: int,
) -> np.ndarray:
    """Per vehicle: does its next model step under u_cmd cross an (inflated) obstacle or come
    within d_safe of another's next step?"""
    m, d = model.vehicles, model.dims
    x1 = xm @ model.a1.T + u_cmd @ model.b1.T
    p0, p1 = xm[:, :d], x1[:, :d]
    unsafe = np.zeros(m, dtype=bool)
    flown_mask = np.zeros(m, dtype=bool)
    flown_mask[flown] = True
    for _, _, shape, _ in nearest_obstacles(reference, p0, flown, max_obstacles):
        for k in flown:
            if step_crosses(shape, p0[k], p1[k]):
                unsafe[k] = True
    close = pairs_violated(np.stack([p0, p1]), pairs, d_safe_m)
    for c, i, j in zip(close, *pairs, strict=True):
        if c and flown_mask[i] and flown_mask[j]:
            unsafe[i] = unsafe[j] = True
    return unsafe


def fallback(
    model: FleetModel,
    pairs: tuple[np.ndarray, np.ndarray],
    vehicle_ids: list[str],
    plan: Plan | None,
    t_s: float,
    x0: np.ndarray,
    flown: list[int],
    reference: FormationReference,
    d_safe_m: float,
    max_obstacles: int,
    structure: CostStructure | None = None,
    equilibrium: Equilibrium | None = None,
) -> Fallback:
    """The fallback of this step from x0 (absolute; the delay-compensated state). Without a
    structure and an equilibrium (a bad reference) there is no terminal law: hold."""
    m, d, ns, n_h = model.vehicles, model.dims, model.state_size, model.horizon
    kinds: dict[str, str] = {}
    u_cmd = np.empty((m, d))
    xm = x0.reshape(m, ns)
    shift = 0 if plan is None else int(round((t_s - plan.t_s) / model.sample_time_s))
    previous = plan if plan is not None and 1 <= shift <= n_h - 1 else None  # still being flown
    if previous is not None:
        u_cmd[:] = previous.inputs[shift].reshape(m, d)
        for k in flown:
            kinds[vehicle_ids[k]] = "previous_plan"
    else:
        if structure is not None and equilibrium is not None:
            u_cmd[:] = terminal_input(model, x0, equilibrium.xe[0], equilibrium.ue[0], structure).reshape(
                m, d
            )
            unsafe = unsafe_steps(model, pairs, xm, u_cmd, reference, flown, d_safe_m, max_obstacles)
            u_cmd[unsafe] = xm[unsafe, :d]
            law = "terminal_law"
        else:
            u_cmd[:] = xm[:, :d]
            unsafe = np.ones(m, dtype=bool)
            law = "hold"
        for k in flown:
            kinds[vehicle_ids[k]] = "hold" if unsafe[k] else law
    if not np.all(np.isfinite(u_cmd[flown])):
        u_cmd[flown] = xm[flown, :d]
        for k in flown:
            kinds[vehicle_ids[k]] = "hold"
    if previous is not None:  # the rest of the plan being flown, its last state repeated
        rest = previous.states[shift:]
        xs = np.vstack([rest, np.repeat(rest[-1:], n_h + 1 - len(rest), axis=0)]).reshape(n_h + 1, m, ns)
    else:  # the model under the (held) command
        xs = rollout(model, x0, np.tile(u_cmd.ravel(), (n_h, 1))).reshape(n_h + 1, m, ns)
    return Fallback(u_cmd, kinds, xs)
