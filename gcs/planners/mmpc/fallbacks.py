"""What an mmpc vehicle flies when its solve fails (never raises): previous plan, terminal law, hold.

In order: the previous plan's next input ("previous_plan", while the plan lasts), then the
terminal law u = u_e + K (x - x_e) ("terminal_law", only from inside its terminal set (4.9), where
it keeps the speed box for good), each only if its N-step model rollout stays
within the speed limit, crosses no known obstacle and keeps, at every predicted point, the
inf-norm separation d_safe (or the current one if already less) from the prediction of every
other vehicle within d_com, the group's leader and wingmen included; then "hold": brake (the
command that zeroes the model's velocity after one step, capped at v_max Ts) and stay, out of
an obstacle's margin and away from any vehicle the brake would come within d_safe of.
Method note: docs/methods/zhao2012_mpc_ch1-4.md, "Implementation notes: how mmpc got here".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.obstacles import Cylinder, Prism
from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.constraints import Faces
from gcs.planners.mmpc.model import PredictionModel
from gcs.planners.mmpc.snapshot import Snapshot, VehicleSolve
from gcs.planners.mmpc.state import Plan

# How far past the tightened band of a safety-margin face the "hold" fallback steps a vehicle out.
ESCAPE_M = 0.2


@dataclass(frozen=True)
class Neighbour:
    """Another vehicle within d_com, and the inf-norm separation a fallback must keep from its
    prediction: d_safe, or what is left now if a disturbance already ate into it (the fallback
    must not make it worse). Noisy estimates: the untightened d_safe, no reach."""

    vehicle_id: str
    need_m: float


@dataclass(frozen=True)
class Fallback:
    kind: str  # "previous_plan" | "terminal_law" | "hold"
    command: np.ndarray  # (d,) commanded position


def vehicles_near(config: MmpcConfig, solve: VehicleSolve, snapshot: Snapshot) -> list[Neighbour]:
    """Every other vehicle within d_com (a leader's own wingmen too: a vehicle that has fallen
    back is not dodging anyone)."""
    near = []
    for j in snapshot.states:
        if j != solve.vehicle_id:
            sep0 = snapshot.separation(solve.vehicle_id, j, config.dims)
            if sep0 <= config.d_com_m:
                near.append(Neighbour(j, min(config.d_safe_m, sep0) - 1e-6))
    return near


def choose_fallback(
    config: MmpcConfig,
    model: PredictionModel,
    solve: VehicleSolve,
    plan: Plan | None,
    known: list[Prism | Cylinder],
    known_faces: list[Faces],
    near: list[Neighbour],
) -> Fallback:
    """The first of previous plan -> terminal law whose rollout is clear, else the hold. The
    non-robust variant (config.robust False) is the thesis's nominal controller of Case 3 b):
    no stabilising feedback and no recovery, so a solve that fails stops the vehicle where it
    is (the brake, no step out of a margin; Zhao: it "stops at the first obstacle")."""
    n = config.horizon_steps
    if not config.robust:
        return Fallback("hold", brake_command(config, model, solve))
    age = int(np.searchsorted(plan.grid, solve.t_s + 1e-9) - 1) if plan is not None else n
    if plan is not None and 1 <= age < n and rollout_is_clear(model, solve, list(plan.u[age:]), known, near):
        return Fallback("previous_plan", plan.u[age])
    u_tl = solve.u_e[0] + solve.role.k @ (solve.x0 - solve.x_ref[0])
    in_terminal_set = solve.role.terminal_set.contains(solve.x0 - solve.x_ref[0])
    if in_terminal_set and rollout_is_clear(model, solve, [], known, near):
        return Fallback("terminal_law", u_tl)
    return Fallback("hold", hold_command(config, model, solve, known, known_faces, near))


def rollout_is_clear(
    model: PredictionModel,
    solve: VehicleSolve,
    inputs: list[np.ndarray],
    known: list[Prism | Cylinder],
    near: list[Neighbour],
) -> bool:
    """Roll the model out over the horizon under `inputs` (then the terminal law): no segment
    may cross a known obstacle, the speed must stay within the limit and every predicted point
    must keep its separation from the others' predictions."""
    d, n = model.dims, len(solve.grid) - 1
    a0, b0 = model.over_slots(solve.gap_slots)
    x, p_prev = solve.x0.copy(), solve.p0_ned.copy()
    for k in range(n):
        a_k, b_k = (a0, b0) if k == 0 else (model.a, model.b)
        u_k = inputs[k] if k < len(inputs) else solve.u_e[k] + solve.role.k @ (x - solve.x_ref[k])
        if not np.all(np.isfinite(u_k)):
            return False
        x = a_k @ x + b_k @ u_k
        p = p_prev.copy()
        p[:d] = x[:d]
        if (
            np.max(np.abs(x[d:])) > solve.max_speed_mps
            or any(sh.segment_intersects(p_prev, p) for sh in known)
            or not _separated(solve, k + 1, x[:d], near)
        ):
            return False
        p_prev = p
    return True


def _separated(solve: VehicleSolve, k: int, p_k: np.ndarray, near: list[Neighbour]) -> bool:
    d = len(p_k)
    return all(float(np.max(np.abs(p_k - solve.predict(nb.vehicle_id)[k, :d]))) >= nb.need_m for nb in near)


def hold_command(
    config: MmpcConfig,
    model: PredictionModel,
    solve: VehicleSolve,
    known: list[Prism | Cylinder],
    known_faces: list[Faces],
    near: list[Neighbour],
) -> np.ndarray:
    """Stop as fast as the position loop allows, then stay: the command that zeroes the model's
    velocity after the first step (u = p + c v per axis), rather than u = p, which lets a
    vehicle at 5 m/s coast ~2 m on (into what made the solve fail); the offset capped at
    v_max Ts per axis (a hard stop from above the limit must not command a reversal faster than
    the limit). Then out of obstacle margins and away from the others (below)."""
    a0, b0 = model.over_slots(solve.gap_slots)
    hold = brake_command(config, model, solve)
    hold = _escape_obstacle_margins(config, solve, hold, known_faces)
    return _step_away_from_vehicles(config, solve, hold, a0, b0, known, near)


def brake_command(config: MmpcConfig, model: PredictionModel, solve: VehicleSolve) -> np.ndarray:
    """u = p + c v per axis: zeroes the model's velocity after the first step (offset capped at
    v_max Ts per axis)."""
    d, x0 = config.dims, solve.x0
    a0, b0 = model.over_slots(solve.gap_slots)
    c = -np.diag(a0[d:, d:]) / np.diag(b0[d:, :])
    cap = solve.max_speed_mps * config.sample_time_s
    return x0[:d] + np.clip(c * x0[d:], -cap, cap)


def _escape_obstacle_margins(
    config: MmpcConfig, solve: VehicleSolve, hold: np.ndarray, known_faces: list[Faces]
) -> np.ndarray:
    """Inside an obstacle's safety margin (the real vehicle strayed over it), or in the band
    just outside it that the tightening keeps the plan out of, every solve stays infeasible
    until the vehicle is clear: step out along the face it is least inside of / closest outside
    of, to ESCAPE_M past the band (the command's offset along that normal is at least that
    much; a brake that already points out harder is kept, the rest of the brake too)."""
    p0 = solve.x0[: config.dims]
    for a_h, b_h in known_faces:
        m = a_h @ p0 - b_h  # > 0 outside that face
        j = int(np.argmax(m))
        need = solve.face_margin(a_h[j], config.horizon_steps) + ESCAPE_M
        if m[j] < need:
            out = float(a_h[j] @ (hold - p0))
            hold = hold + a_h[j] * max(0.0, need - m[j] + ESCAPE_M - out)
    return hold


def _step_away_from_vehicles(
    config: MmpcConfig,
    solve: VehicleSolve,
    hold: np.ndarray,
    a0: np.ndarray,
    b0: np.ndarray,
    known: list[Prism | Cylinder],
    near: list[Neighbour],
) -> np.ndarray:
    """Where the brake's first predicted point comes within d_safe of another vehicle's
    prediction, also step away from it along the axis that separates them most (the brake is
    what the others expect: they predict a vehicle without a plan from its held command, so they
    see the step too), unless the step would cut through a known obstacle's margin (getting out
    of a margin comes first: the step is then left out)."""
    d, x0 = config.dims, solve.x0
    for nb in near:
        p1 = (a0 @ x0 + b0 @ hold)[:d]
        rel = p1 - solve.predict(nb.vehicle_id)[1, :d]
        k = int(np.argmax(np.abs(rel)))
        gap = abs(float(rel[k]))
        if gap < config.d_safe_m:
            side = 1.0 if rel[k] >= 0.0 else -1.0
            cand = hold.copy()
            cand[k] += side * (config.d_safe_m - gap + ESCAPE_M)
            q0, q1 = solve.p0_ned.copy(), solve.p0_ned.copy()
            q1[:d] = cand
            if not any(sh.segment_intersects(q0, q1) for sh in known):
                hold = cand
    return hold
