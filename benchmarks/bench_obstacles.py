"""Obstacle methods side by side: `convexified` (faces fixed from the shifted plan, one QP) against
`miqp` (Zhao 2012's big-M face binaries, branch and bound over DAQP relaxations; gcs/planners/miqp.py)
on the thesis's obstacle missions, flown in the batch simulator (gcs/sim/batch.py, full quad physics).

    .venv/bin/python benchmarks/bench_obstacles.py [--missions case1 case4 case6 wand] [--wand-nodes K]

Per mission and method: the planner's solve time per step (PlannerStepInfo.solve_ms: every QP and
MIQP of the step; median / p95 / max, ms), success (every criterion of the mission held), the mean
path length of the vehicles (m), the closest approach to an obstacle (report's
obstacle_clearance_min_m) and the planner counters (miqp_solves, miqp_improved, miqp_timeouts) and
fallbacks. The wand mission's MIQP (hold_mpc: binaries at every fine step of up to 20 blocks) is
slow: its node limit is --wand-nodes (default 20). Wall times are this machine's, as measured.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.mission.loader import load_mission  # noqa: E402
from gcs.sim.batch import simulate  # noqa: E402

MISSIONS = {
    "case1": "zhao_ch4_case1.yaml",
    "case4": "zhao_ch4_case4.yaml",
    "case6": "zhao_ch4_case6.yaml",
    "wand": "zhao_ch5_wand_obstacle.yaml",
}


def run(name: str, method: str, wand_nodes: int) -> dict:
    mission = load_mission(ROOT / "mission_files" / MISSIONS[name])
    update: dict = {"obstacle_method": method}
    if name == "wand":
        update["miqp_max_nodes"] = wand_nodes
    mission = mission.model_copy(update={"planner": mission.planner.model_copy(update=update)})
    t0 = time.perf_counter()
    trace, metrics = simulate(mission)
    wall = time.perf_counter() - t0
    truth = np.array(trace.truth_ned_m)  # (samples, vehicles, 3)
    path = float(np.mean(np.sum(np.linalg.norm(np.diff(truth, axis=0), axis=2), axis=0)))
    ms = np.array(trace.solve_ms) if trace.solve_ms else np.zeros(1)
    return {
        "median": float(np.median(ms)),
        "p95": float(np.percentile(ms, 95)),
        "max": float(np.max(ms)),
        "success": all(c["held"] for c in metrics["criteria"].values()),
        "path_m": path,
        "clearance_m": metrics["obstacle_clearance_min_m"],
        "fallbacks": metrics["planner_fallbacks"]["total"],
        "counters": metrics["planner_counters"],
        "wall_s": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--missions", nargs="+", choices=sorted(MISSIONS), default=list(MISSIONS))
    ap.add_argument("--wand-nodes", type=int, default=20)
    args = ap.parse_args(argv)
    print(
        f"{'mission':>7} {'method':>11} {'med ms':>7} {'p95 ms':>7} {'max ms':>8} {'success':>7} "
        f"{'path m':>7} {'clear m':>7} {'fallb':>5} {'wall s':>6} | counters"
    )
    for name in args.missions:
        for method in ("convexified", "miqp"):
            r = run(name, method, args.wand_nodes)
            print(
                f"{name:>7} {method:>11} {r['median']:7.2f} {r['p95']:7.2f} {r['max']:8.2f} "
                f"{'yes' if r['success'] else 'NO':>7} {r['path_m']:7.2f} {r['clearance_m']:7.2f} "
                f"{r['fallbacks']:5d} {r['wall_s']:6.1f} | {r['counters']}",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
