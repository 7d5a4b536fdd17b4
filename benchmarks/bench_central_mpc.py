"""Solve time of the centralized formation MPC for 10 quads over a closed-loop run.

Run: .venv/bin/python benchmarks/bench_central_mpc.py [--repeats K]
The scenario is the one of tests/test_central_mpc.py: 10 quads from scattered starts acquire a
V behind uav1 and fly 40 m to its target around a 4 x 6 m box, on the planner's own linear
model (the PX4 position loop with the command acting model_delay_s late, exact over 10 ms
sub-steps). The same mission on the real quad physics: mission_files/central_mpc_vee10.yaml
(gcs.sim.batch.simulate, or `python -m gcs run` over MAVLink). Reported per scenario:
`solve` = PlannerStepInfo.solve_ms (the OSQP solves of a step plus the updates that refactor
its KKT matrix), `step` = the whole planner.step (convexification, vectors, commands), and the
OSQP iteration count (deterministic, unlike times on a shared machine). Target (issue 5):
solve <= 5 ms median, <= 20 ms p95 on the 2-core machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gcs.obstacles import Prism
from gcs.planners.base import ActiveObstacle, FormationReference, Group, PlannerContext, VehicleObservation
from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.central_mpc.planner import CentralMpcPlanner
from gcs.planners.quad_model import position_command_model

SUBSTEPS = 20  # 10 ms


def scenario(n: int, obstacle: bool, seed: int):
    rng = np.random.default_rng(seed)
    ids = [f"uav{k + 1}" for k in range(n)]
    slots = {}
    for k, vid in enumerate(ids):
        rank, side = (k + 1) // 2, (1 if k % 2 else -1)
        slots[vid] = np.array([-1.5 * rank, side * 1.5 * rank, 0.0])
    starts = []
    while len(starts) < n:
        p = np.array([rng.uniform(-8, 0), rng.uniform(-8, 8), rng.uniform(-6, -4)])
        if all(np.max(np.abs(p - q)) > 1.0 for q in starts):
            starts.append(p)
    target = np.array([40.0, 0.0, -5.0])
    obstacles = ()
    if obstacle:
        box = Prism(np.array([[18.0, -3.0], [22.0, -3.0], [22.0, 3.0], [18.0, 3.0]]), 0.0, 30.0)
        obstacles = (ActiveObstacle("box", box, False, 0.3),)
    ref = FormationReference(
        target, 0.0, slots, np.zeros(3), groups=(Group(ids[0], tuple(ids), target),), obstacles=obstacles
    )
    return ids, np.array(starts), ref


def closed_loop(n: int, obstacle: bool, seed: int, steps: int = 120, **values):
    ids, starts, ref = scenario(n, obstacle, seed)
    values.setdefault("horizon_steps", 10)  # the figures of benchmarks/README.md: N = 10 unless given
    config = CentralMpcConfig(type="central_mpc", **values)
    planner = CentralMpcPlanner(PlannerContext.for_vehicles(ids), config)
    a, b = position_command_model(config.sample_time_s / SUBSTEPS, 3)
    x = np.zeros((n, 6))
    x[:, :3] = starts
    sub_s = config.sample_time_s / SUBSTEPS
    h_delay, v_delay = (round(t / sub_s) for t in config.model_delay_s)
    delay = np.array([h_delay, h_delay, v_delay])
    u_prev = starts.copy()
    solve_ms, step_ms, iters, fallbacks = [], [], [], 0
    for k in range(steps):
        obs = {vid: VehicleObservation(x[i, :3].copy(), x[i, 3:].copy(), 0.0) for i, vid in enumerate(ids)}
        t0 = time.perf_counter()
        cmd = planner.step(k * config.sample_time_s, obs, ref)
        step_ms.append((time.perf_counter() - t0) * 1e3)
        solve_ms.append(planner.last_info.solve_ms)
        iters.append(planner.last_info.extra.get("iterations", 0))
        fallbacks += bool(planner.last_info.fallbacks)
        u = np.array([cmd[vid].position_ned_m for vid in ids])
        for j in range(SUBSTEPS):
            x = x @ a.T + np.where(j < delay, u_prev, u) @ b.T
        u_prev = u
    return np.array(solve_ms), np.array(step_ms), np.array(iters), fallbacks


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3, help="seeds per scenario")
    args = parser.parse_args()
    print(
        f"{'scenario':<26} {'solve med':>9} {'p95':>7} {'max':>7}   {'step med':>8} {'p95':>7}"
        f" {'max':>7}  {'iter p95':>8} {'max':>5} {'fallbacks':>9}   (ms)"
    )
    rows = [
        ("10 quads, box, N=10", 10, True, {}),
        ("10 quads, no obstacle", 10, False, {}),
        ("10 quads, box, N=8", 10, True, {"horizon_steps": 8}),
        ("10 quads, box, dims=2", 10, True, {"dims": 2}),
        ("3 quads, box, N=10", 3, True, {}),
    ]
    for name, n, obstacle, values in rows:
        solve, step, it, fb = [], [], [], 0
        for seed in range(args.repeats):
            s_ms, st_ms, iters, fbs = closed_loop(n, obstacle, seed + 1, **values)
            solve.append(s_ms)
            step.append(st_ms)
            it.append(iters)
            fb += fbs
        solve, step, it = np.concatenate(solve), np.concatenate(step), np.concatenate(it)
        print(
            f"{name:<26} {np.median(solve):9.2f} {np.percentile(solve, 95):7.2f} {solve.max():7.2f}"
            f"   {np.median(step):8.2f} {np.percentile(step, 95):7.2f} {step.max():7.2f}"
            f"  {np.percentile(it, 95):8.0f} {it.max():5d} {fb:>9}"
        )


if __name__ == "__main__":
    main()
