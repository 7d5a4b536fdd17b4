"""Closed-loop simulation of a fleet of Zhao's linear vehicles (2012 ch. 4, Assumption 1), no I/O.

Each vehicle is the position-command quad of gcs.planners.quad_model in 3-D (state [p; v] NED, input
the commanded position), integrated exactly (zero-order hold over sim_dt_s, during which the
command is constant). A planner is driven through the planner interface exactly as the mission
runner drives it: `step(t, observations, reference)` every 1/rate_hz seconds, commands held in
between. The plant may differ from the planner's model (pass other AxisLoops: robustness tests).

Disturbance (Zhao §4.6 Case 3, "disturbances |w| <= 1 m randomly injected to the x and y
position"): every `disturbance_period_s` a fresh w, uniform in the box |w_k| <= disturbance_m on N
and E, is either added to the vehicles' positions ("position", the contract's reading) or added to
the commanded N, E position held until the next draw ("command": Zhao's §4 intro speaks of bounded
INPUT disturbances, and the input is the commanded x, y position). Seeded: runs are reproducible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gcs.planners.base import FormationReference, VehicleObservation
from gcs.planners.quad_model import PX4_HORIZONTAL, PX4_VERTICAL, AxisLoop, continuous_model, zoh


@dataclass
class FleetRun:
    """Truth every sim_dt_s (t_s, positions, velocities) and what the planner did every step."""

    t_s: np.ndarray
    positions_ned_m: dict[str, np.ndarray]
    velocities_ned_mps: dict[str, np.ndarray]
    plan_t_s: np.ndarray
    commands_ned_m: dict[str, np.ndarray]  # (steps, 3) commanded position at each planner step
    infos: list = field(default_factory=list)  # PlannerStepInfo copies, one per planner step


def simulate_fleet(
    planner,
    reference_at: Callable[[float], FormationReference],
    initial_ned_m: dict[str, np.ndarray],
    duration_s: float,
    *,
    sim_dt_s: float = 0.02,
    horizontal: AxisLoop = PX4_HORIZONTAL,
    vertical: AxisLoop = PX4_VERTICAL,
    disturbance_m: float = 0.0,
    disturbance_period_s: float = 0.3,
    disturbance_channel: str = "position",
    seed: int = 0,
) -> FleetRun:
    if disturbance_channel not in ("position", "command"):
        raise ValueError("disturbance_channel must be 'position' or 'command'")
    if not (duration_s > 0 and sim_dt_s > 0 and disturbance_m >= 0):
        raise ValueError("duration_s, sim_dt_s must be > 0 and disturbance_m >= 0")
    plan_dt = 1.0 / planner.rate_hz
    sub = max(1, round(plan_dt / sim_dt_s))
    dt = plan_dt / sub
    dist_every = max(1, round(disturbance_period_s / plan_dt))
    a, b = zoh(*continuous_model([horizontal, horizontal, vertical]), dt)
    ids = list(initial_ned_m)
    x = {i: np.concatenate([np.asarray(initial_ned_m[i], dtype=float), np.zeros(3)]) for i in ids}
    held = {i: x[i][:3].copy() for i in ids}
    offset = {i: np.zeros(3) for i in ids}
    rng = np.random.default_rng(seed)
    n_plan = int(np.ceil(duration_s / plan_dt - 1e-9))
    t_hist, pos_hist, vel_hist = (
        [0.0],
        {i: [x[i][:3].copy()] for i in ids},
        {i: [x[i][3:].copy()] for i in ids},
    )
    cmd_hist: dict[str, list] = {i: [] for i in ids}
    plan_t, infos = [], []
    for k in range(n_plan):
        t = k * plan_dt
        if disturbance_m > 0 and k % dist_every == 0 and k > 0:
            for i in ids:
                w = np.zeros(3)
                w[:2] = rng.uniform(-disturbance_m, disturbance_m, size=2)
                if disturbance_channel == "position":
                    x[i][:3] += w
                else:
                    offset[i] = w
        obs = {i: VehicleObservation(x[i][:3].copy(), x[i][3:].copy(), 0.0) for i in ids}
        commands = planner.step(t, obs, reference_at(t))
        for i in ids:
            c = commands.get(i)
            if c is not None and c.position_ned_m is not None:
                p = np.asarray(c.position_ned_m, dtype=float)
                if p.shape == (3,) and np.all(np.isfinite(p)):
                    held[i] = p.copy()
            cmd_hist[i].append(held[i].copy())
        plan_t.append(t)
        infos.append(planner.last_info)
        for s in range(sub):
            for i in ids:
                x[i] = a @ x[i] + b @ (held[i] + offset[i])
            t_hist.append(t + (s + 1) * dt)
            for i in ids:
                pos_hist[i].append(x[i][:3].copy())
                vel_hist[i].append(x[i][3:].copy())
    return FleetRun(
        np.array(t_hist),
        {i: np.array(v) for i, v in pos_hist.items()},
        {i: np.array(v) for i, v in vel_hist.items()},
        np.array(plan_t),
        {i: np.array(v) for i, v in cmd_hist.items()},
        infos,
    )
