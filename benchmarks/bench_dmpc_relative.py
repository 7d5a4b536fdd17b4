"""Per-vehicle solve time of the dmpc_relative planner (seed 001, 2022) for 4 and 8 UAVs.

Run: .venv/bin/python benchmarks/bench_dmpc_relative.py [--quick]
Flies mission_files/dmpc2022_case1_straight.yaml (4 planes), dmpc2022_case1_straight_quads.yaml
(4 quads) and dmpc2022_case4_eight.yaml (8 planes) in the batch simulator (gcs/sim/batch.py, the
vehicle models, no sockets) and reads every UAV's own OSQP solve time from the planner's step
info (each UAV solves its own QP every 0.1 s step): "solve" is OSQP's solve call, "UAV" the
whole agent step of one UAV (bounds, plane rows and their refactorisation, warm start, solve,
cost check): what one UAV's computer would spend. "step" is the whole planner.step for the
fleet (sensing, references, every agent, the setpoints): what the GCS loop pays every 0.1 s.
The first solve of each UAV (OSQP cold) is reported apart. --quick flies the first 5 s.

The plane missions are written for planes that fly on for 10 s before t = 0 (plane_start:
airborne); where the batch simulator's warm-up is longer the trajectory is moved along with the
fleet, as tests/test_dmpc_relative.py does (see its module docstring).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path
from unittest import mock

import numpy as np

from gcs.mission.loader import load_mission
from gcs.mission.schema import Mission
from gcs.mission.vehicle_config import gps_spec
from gcs.planners import make_planner
from gcs.sim import batch
from vehicles.fixed_wing import FixedWingParams

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ("dmpc2022_case1_straight", "dmpc2022_case1_straight_quads", "dmpc2022_case4_eight")
PLANE_FLY_ON_S = 10.0


def as_batch_flies_it(mission: Mission) -> Mission:
    if any(v.type != "plane" for v in mission.vehicles):
        return mission
    warmup = getattr(batch, "warmup_s", None)
    warmup_s = (
        warmup(mission)
        if warmup is not None
        else gps_spec(mission).fix_delay_s + mission.takeoff_alt_m / batch.CLIMB_MPS + batch.HOVER_SETTLE_S
    )
    yaw = mission.vehicles[0].spawn_yaw_rad
    extra_m = FixedWingParams().cruise_airspeed_mps * (warmup_s - PLANE_FLY_ON_S)
    data = mission.model_dump()
    trajectory = data["leader"]["trajectory"]
    key = "start_ned_m" if trajectory["type"] == "line" else "center_ned_m"
    n, e, d = trajectory[key]
    trajectory[key] = [n + extra_m * math.cos(yaw), e + extra_m * math.sin(yaw), d]
    return Mission.model_validate(data)


class Timed:
    """The planner the batch simulator builds, its whole step timed and its step infos kept."""

    def __init__(self, planner) -> None:
        self.planner, self.step_ms, self.infos = planner, [], []

    def __getattr__(self, name):
        return getattr(self.planner, name)

    def step(self, t_s, observations, reference):
        t0 = time.perf_counter()
        out = self.planner.step(t_s, observations, reference)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)
        self.infos.append(self.planner.last_info)
        return out


def run(name: str, duration_s: float | None):
    mission = as_batch_flies_it(load_mission(ROOT / "mission_files" / f"{name}.yaml"))
    built: list[Timed] = []

    def timed(context, config):
        built.append(Timed(make_planner(context, config)))
        return built[-1]

    with mock.patch.object(batch, "make_planner", timed):
        _trace, metrics = batch.simulate(mission, duration_s=duration_s)
    planner = built[0]
    solve, agent, cold, iterations = [], [], [], []
    for k, info in enumerate(planner.infos):
        for vid in mission.vehicle_ids:
            entry = info.extra.get(vid, {})
            if "solve_ms" not in entry:
                continue
            if k == 0:
                cold.append(entry["solve_ms"])
                continue
            solve.append(entry["solve_ms"])
            agent.append(entry["agent_ms"])
            iterations.append(entry["iterations"])
    step = np.array(planner.step_ms[1:])
    return mission, np.array(solve), np.array(agent), np.array(cold), step, np.array(iterations), metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the first 5 s of each mission")
    args = parser.parse_args()
    print(f"python {platform.python_version()}  nproc {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")
    print(
        f"{'mission':30s} {'UAVs':>4s} {'solves':>6s} {'solve med':>9s} {'p95':>6s} {'max':>6s} "
        f"{'UAV med':>7s} {'p95':>6s} {'cold':>6s} {'iters':>5s} {'step med':>8s} {'p95':>6s}  (ms)"
    )
    summary = []
    for name in MISSIONS:
        mission, solve, agent, cold, step, its, _ = run(name, 5.0 if args.quick else None)
        if name != "dmpc2022_case1_straight_quads":
            summary.append(f"solve_ms_median_{len(mission.vehicles)} {np.median(solve):.3f} "
                           f"p95 {np.percentile(solve, 95):.3f}")  # fmt: skip
        print(
            f"{name:30s} {len(mission.vehicles):4d} {len(solve):6d} {np.median(solve):9.3f} "
            f"{np.percentile(solve, 95):6.3f} {solve.max():6.3f} {np.median(agent):7.3f} "
            f"{np.percentile(agent, 95):6.3f} {np.median(cold):6.3f} {np.median(its):5.0f} "
            f"{np.median(step):8.3f} {np.percentile(step, 95):6.3f}"
        )
    print(" ".join(summary))


if __name__ == "__main__":
    main()
