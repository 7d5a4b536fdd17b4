"""Step time of the consensus planner (Zhu 2017) for the mission's 3 planes and for 10 and 30.

Run: .venv/bin/python benchmarks/bench_consensus.py [--quick]
The planner of mission_files/zhu2017_consensus.yaml (its route, graph and gains; n > 3: the
complete graph, slots on a line) stepped on observations scattered about the first leg at
39 m/s. Reports the whole `step` and the planner's own solve_ms, median and p95 in ms.
Summary line: `step_ms_3 X p95_3 Y step_ms_30 Z`.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from gcs.mission.loader import load_mission
from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import planner_context
from gcs.planners import make_planner
from gcs.planners.base import VehicleObservation

MISSION = Path(__file__).resolve().parent.parent / "mission_files" / "zhu2017_consensus.yaml"


def fleet_of(n: int) -> Mission:
    base = load_mission(MISSION)
    if n == 3:
        return base
    data = base.model_dump()
    ids = [f"uav{k + 1}" for k in range(n)]
    data["vehicles"] = [
        {"id": vid, "type": "plane", "spawn_ned_m": [-20.0 * k, 0.0, 0.0], "spawn_yaw_rad": 0.6}
        for k, vid in enumerate(ids)
    ]
    data["formations"] = {"triangle": {"slots_m": {vid: [-4.0 * k, 0.0, 0.0] for k, vid in enumerate(ids)}}}
    data["leader"]["vehicle"] = ids[0]
    data["planner"]["graph"] = "complete"
    return Mission.model_validate(data)


def bench(n: int, repeats: int) -> tuple[np.ndarray, np.ndarray]:
    mission = fleet_of(n)
    timeline = MissionTimeline(mission)
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    rng = np.random.default_rng(n)
    course = np.array([9600.0, 6400.0, 0.0]) / np.hypot(9600.0, 6400.0)
    step_ms, solve_ms = [], []
    for k in range(repeats):
        t = k / planner.rate_hz
        centre = course * 39.0 * t + np.array([0.0, 0.0, -100.0])
        obs = {
            vid: VehicleObservation(
                centre + rng.normal(0.0, 20.0, 3), course * 39.0 + rng.normal(0, 1, 3), 0.6
            )
            for vid in mission.vehicle_ids
        }
        ref = timeline.reference(t)
        t0 = time.perf_counter()
        planner.step(t, obs, ref)
        step_ms.append((time.perf_counter() - t0) * 1e3)
        solve_ms.append(planner.last_info.solve_ms)
    return np.array(step_ms), np.array(solve_ms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="200 steps per size instead of 5000")
    args = parser.parse_args()
    repeats = 200 if args.quick else 5000
    print(f"python {platform.python_version()}, nproc {os.cpu_count()}, load {os.getloadavg()}")
    print(f"{'planes':>6} {'step ms median':>15} {'p95':>8} {'solve ms median':>16} {'p95':>8}")
    summary = {}
    for n in (3, 10, 30):
        step, solve = bench(n, repeats)
        summary[n] = (np.median(step), np.percentile(step, 95))
        print(
            f"{n:6d} {np.median(step):15.3f} {np.percentile(step, 95):8.3f} "
            f"{np.median(solve):16.3f} {np.percentile(solve, 95):8.3f}"
        )
    print(f"step_ms_3 {summary[3][0]:.3f} p95_3 {summary[3][1]:.3f} step_ms_30 {summary[30][0]:.3f}")


if __name__ == "__main__":
    main()
