"""reach_mpc's compute cost with and without the reachability envelope (thesis 6.6: about 3x).

Flies mission_files/zhao_ch6_reach.yaml and its comparison zhao_ch6_noreach.yaml in the batch
simulator and prints, per run, the planner's solve time per step (median / p95 / max, ms) and
the share spent in the envelope, then the ratio of the means. Figures depend on the machine;
record them in benchmarks/README.md with the machine's load.
Run: PYTHONPATH=$PWD python benchmarks/bench_reach_mpc.py
"""

from __future__ import annotations

import numpy as np

from gcs.mission.loader import load_mission
from gcs.sim.batch import simulate


def measure(path: str) -> tuple[np.ndarray, np.ndarray, dict]:
    solve, reach = [], []

    def on_step(t_s, commands, reference, info) -> None:
        solve.append(info.solve_ms)
        reach.append(info.extra.get("reach_ms", 0.0))

    _, metrics = simulate(load_mission(path), on_step=on_step)
    return np.array(solve), np.array(reach), metrics


def main() -> None:
    means = {}
    for name in ("zhao_ch6_reach", "zhao_ch6_noreach"):
        solve, reach, metrics = measure(f"mission_files/{name}.yaml")
        means[name] = solve.mean()
        print(
            f"{name}: steps {len(solve)} solve_ms median {np.median(solve):.2f} p95 "
            f"{np.percentile(solve, 95):.2f} max {solve.max():.2f} envelope_ms mean {reach.mean():.2f} "
            f"fallbacks {metrics['planner_fallbacks']['total']} "
            f"final_error_m {metrics['formation_error_final_m']:.3f}"
        )
    print(f"cost_ratio_mean {means['zhao_ch6_reach'] / means['zhao_ch6_noreach']:.1f} (thesis: about 3)")


if __name__ == "__main__":
    main()
