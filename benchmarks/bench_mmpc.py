"""Per-vehicle solve time of the mmpc planner (Zhao 2012 ch. 4) over its six mission files.

Run: .venv/bin/python benchmarks/bench_mmpc.py [--quick]
Each mission_files/zhao_ch4_case*.yaml is flown through its own MissionTimeline on the linear
fleet (gcs.sim.linear_fleet, no sockets). Per slot one vehicle re-solves (MMPC), so a step's
solve_ms is one vehicle's OSQP time; "step" is the whole planner.step (reference handling,
convexification, the QP, the fallbacks), which is what the GCS loop pays every 0.1 s slot.
The first solve of every vehicle (OSQP's cold start) is reported apart. Target: solve <= 1 ms
median, <= 3 ms p95. --quick flies the first 5 s of each mission.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from gcs.mission.loader import load_mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import planner_context
from gcs.planners.mmpc.planner import MmpcPlanner
from gcs.sim.linear_fleet import simulate_fleet

ROOT = Path(__file__).resolve().parents[1]


class Timed:
    """Wraps a planner and times its whole step."""

    def __init__(self, planner):
        self.planner, self.rate_hz, self.step_ms = planner, planner.rate_hz, []

    @property
    def last_info(self):
        return self.planner.last_info

    def step(self, t, observations, reference):
        t0 = time.perf_counter()
        out = self.planner.step(t, observations, reference)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)
        return out


def run(path: Path, duration_s: float | None):
    mission = load_mission(path)
    timeline = MissionTimeline(mission)
    planner = MmpcPlanner(planner_context(mission, timeline), mission.planner)
    planner.prepare()
    timed = Timed(planner)
    start = {
        v.id: np.array([v.spawn_ned_m[0], v.spawn_ned_m[1], -mission.takeoff_alt_m]) for v in mission.vehicles
    }
    fleet = simulate_fleet(timed, timeline.reference, start, duration_s or mission.duration_s)
    solve, step, cold, seen = [], [], [], set()
    for info, step_ms in zip(fleet.infos, timed.step_ms, strict=True):
        solved = info.extra["solved"]
        if not solved:
            continue
        if len(solved) == 1 and solved[0] not in seen:
            cold.append(info.solve_ms)
            seen.add(solved[0])
            continue
        solve.append(info.solve_ms / len(solved))
        step.append(step_ms)
    fallbacks = sum(len(info.fallbacks) for info in fleet.infos)
    return mission, np.array(solve), np.array(step), np.array(cold), fallbacks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    print(f"python {platform.python_version()}  nproc {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")
    print(
        f"{'mission':34s} {'veh':>3s} {'solves':>6s} {'solve med':>9s} {'p95':>6s} {'max':>6s}"
        f" {'step med':>8s} {'p95':>6s} {'max':>6s} {'cold':>6s} {'fallb':>5s}   (ms)"
    )
    all_solve, all_step = [], []
    for path in sorted((ROOT / "mission_files").glob("zhao_ch4_case*.yaml")):
        mission, solve, step, cold, fallbacks = run(path, 5.0 if args.quick else None)
        all_solve.append(solve)
        all_step.append(step)
        print(
            f"{path.name:34s} {len(mission.vehicles):3d} {len(solve):6d} {np.median(solve):9.3f} "
            f"{np.percentile(solve, 95):6.3f} {solve.max():6.3f} {np.median(step):8.3f} "
            f"{np.percentile(step, 95):6.3f} {step.max():6.3f} {cold.max():6.2f} {fallbacks:5d}"
        )
    solve, step = np.concatenate(all_solve), np.concatenate(all_step)
    print(
        f"solve_ms_median {np.median(solve):.3f} solve_ms_p95 {np.percentile(solve, 95):.3f} "
        f"solve_ms_max {solve.max():.3f} step_ms_median {np.median(step):.3f} "
        f"step_ms_p95 {np.percentile(step, 95):.3f}"
    )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
