"""Solve time of the Zhao 2012 ch. 3 pair MPC (gcs/planners/pair_mpc/) over closed-loop runs.

Run: .venv/bin/python benchmarks/bench_pair_mpc.py [--quick]
Issue-5 target: <= 1 ms median, <= 3 ms p95 per solve on the project's 2-core machine.

Cases (each a closed loop, every sample's solve timed):
- thesis: section 3.2.5 on the nonlinear pair ((3.6)-(3.7) + (3.13)-(3.14), RK4), the 60 deg step,
  30 s; PairMpc.solve called directly. Rows: the OSQP solve alone (QpResult.solve_ms) and the
  whole solve() call (state, bounds, update, solve, unpacking).
- 60 deg + terminal: the same with the terminal constraint, under which every solve of this
  turn is infeasible (the command is then held here): the cost of OSQP proving infeasibility.
- offset + terminal: the terminal constraint on a feasible case (tests' claim 5: the wingman
  starts at x, y = 2.05, 1.97 m, the leader flies straight).
- mission: mission_files/zhao_ch3_heading_step.yaml flown by two SimPlaneVehicles in-process
  (gcs/sim/plane.py), 60 s; the planner's step (measurements, solve, setpoints, predictions).
Last line: `solve_ms_median X p95 Y max Z` (OSQP solve, thesis case).
OSQP 1.1 prints "Polishing not needed..." on stdout from C even with verbose off; the script
silences file descriptor 1 while it measures and prints the table afterwards.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs.mission.loader import load_mission  # noqa: E402
from gcs.mission.vehicle_config import planner_context  # noqa: E402
from gcs.planners.base import FormationReference, Group  # noqa: E402
from gcs.planners.pair_mpc.config import PairMpcConfig  # noqa: E402
from gcs.planners.pair_mpc.model import PairState, pair_step  # noqa: E402
from gcs.planners.pair_mpc.mpc import PairMeasurement, PairMpc  # noqa: E402
from gcs.planners.pair_mpc.planner import PairMpcPlanner  # noqa: E402
from gcs.sim.plane import SimPlaneVehicle  # noqa: E402
from gcs.sim.vehicle import to_setpoint  # noqa: E402

MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "zhao_ch3_heading_step.yaml"


@contextlib.contextmanager
def quiet_stdout():
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)


def thesis_loop(
    params: PairMpcConfig,
    duration_s: float,
    start: tuple = (2.0, 2.0),
    leader_heading_rad: float = math.radians(60.0),
) -> tuple[list[float], list[float], int]:
    mpc = PairMpc(params, 2.0, 2.0, 2.0)
    state = PairState(start[0], start[1], 2.0, 2.0, 0.0, 0.0)
    leader = (2.0, leader_heading_rad)
    cmd = (2.0, 0.0)
    qp_ms, call_ms, failed = [], [], 0
    for _ in range(int(round(duration_s / params.sample_time_s))):
        meas = PairMeasurement(
            state.x_m,
            state.y_m,
            state.wing_speed_mps,
            state.leader_speed_mps,
            state.wing_heading_rad,
            state.leader_heading_rad,
        )
        t0 = time.perf_counter()
        sol = mpc.solve(meas, cmd, leader)
        call_ms.append((time.perf_counter() - t0) * 1e3)
        qp_ms.append(sol.solve_ms)
        if sol.ok:
            cmd = (float(sol.commands[0, 0]), float(sol.commands[0, 1]))
        else:
            failed += 1
        for _ in range(20):
            state = pair_step(state, cmd, leader, params.tau_v_s, params.tau_psi_s, params.sample_time_s / 20)
    return qp_ms, call_ms, failed


def mission_loop(duration_s: float | None) -> tuple[list[float], list[float], int]:
    mission = load_mission(MISSION)
    planes = {v.id: SimPlaneVehicle(v, mission, k) for k, v in enumerate(mission.vehicles)}
    planner = PairMpcPlanner(planner_context(mission), mission.planner)
    slots = {i: np.array(s) for i, s in mission.formations["pair"].slots_m.items()}
    heading = [(h.t_s, h.yaw_rad) for h in mission.leader.heading]
    target = np.array([0.0, 0.0, -mission.takeoff_alt_m])
    dt = 1.0 / 400.0
    per_plan = int(round(400.0 / planner.rate_hz))
    solve_ms, step_ms, fallbacks = [], [], 0
    duration = mission.duration_s if duration_s is None else duration_s
    for k in range(int(round(duration / dt))):
        t = k * dt
        if k % per_plan == 0:
            yaw = [y for ts, y in heading if ts <= t + 1e-9][-1]
            c, s = math.cos(yaw), math.sin(yaw)
            rot = {i: np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]) for i, v in slots.items()}
            ref = FormationReference(
                target, yaw, rot, np.zeros(3), leader_speed_mps=mission.leader.speed_mps,
                groups=(Group(mission.leader.vehicle, tuple(slots), target),),
            )  # fmt: skip
            obs = {i: p.observation() for i, p in planes.items()}
            t0 = time.perf_counter()
            cmds = planner.step(t, obs, ref)
            step_ms.append((time.perf_counter() - t0) * 1e3)
            solve_ms.append(planner.last_info.solve_ms)
            fallbacks += len(planner.last_info.fallbacks)
            for i, p in planes.items():
                p.setpoint = to_setpoint(cmds[i], p.home_ned_m)
        for p in planes.values():
            p.tick(dt)
    return solve_ms, step_ms, fallbacks


def row(name: str, values: list[float], note: str = "") -> str:
    a = np.asarray(values)
    return f"{name:<34} {len(a):>6} {np.median(a):>9.3f} {np.percentile(a, 95):>9.3f} {a.max():>9.3f}  {note}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (checks the script works)")
    args = parser.parse_args()
    repeats = 1 if args.quick else 5
    thesis_s = 6.0 if args.quick else 30.0
    results = {}
    with quiet_stdout():
        t_qp, t_call, t_fail = [], [], 0
        for _ in range(repeats):
            q, c, f = thesis_loop(PairMpcConfig(type="pair_mpc"), thesis_s)
            t_qp += q
            t_call += c
            t_fail += f
        results["thesis"] = (t_qp, t_call, t_fail)
        terminal = PairMpcConfig(type="pair_mpc", terminal_constraint=True)
        results["terminal"] = thesis_loop(terminal, thesis_s)
        results["terminal_ok"] = thesis_loop(terminal, thesis_s, start=(2.05, 1.97), leader_heading_rad=0.0)
        results["mission"] = mission_loop(10.0 if args.quick else None)
    load = os.getloadavg()
    loads = " ".join(f"{v:.2f}" for v in load)
    print(f"python {platform.python_version()}  nproc {os.cpu_count()}  load {loads}")
    print(f"{'case (ms per sample)':<34} {'n':>6} {'median':>9} {'p95':>9} {'max':>9}")
    qp, call, fail = results["thesis"]
    print(row("thesis: OSQP solve", qp, f"{fail} infeasible"))
    print(row("thesis: PairMpc.solve call", call))
    tq, tc, tf = results["terminal"]
    print(row("60 deg + terminal: OSQP solve", tq, f"{tf} infeasible (the cost of proving it)"))
    print(row("60 deg + terminal: solve call", tc))
    oq, oc, of = results["terminal_ok"]
    print(row("offset + terminal: OSQP solve", oq, f"{of} infeasible (claim-5 case: x, y = 2.05, 1.97 m)"))
    print(row("offset + terminal: solve call", oc))
    ms, st, fb = results["mission"]
    print(row("mission planes: planner solve_ms", ms, f"{fb} fallbacks"))
    print(row("mission planes: planner step", st))
    a = np.asarray(qp)
    print(f"solve_ms_median {np.median(a):.3f} p95 {np.percentile(a, 95):.3f} max {a.max():.3f}")


if __name__ == "__main__":
    main()
