"""Step time of the potential-field planner for n = 3, 10, 50 vehicles.

Run: .venv/bin/python benchmarks/bench_potential_field.py
Reports the whole `step` (including packing observations and building commands) and the
planner's own solve_ms (the math of (15), (17), (24) only).
"""

from __future__ import annotations

import time

import numpy as np

from gcs.planners.base import FormationReference, PlannerContext, VehicleObservation
from gcs.planners.potential_field.config import PotentialFieldConfig
from gcs.planners.potential_field.planner import PotentialFieldPlanner

REPEATS = 2000


def bench(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(n)
    ids = [f"uav{k + 1}" for k in range(n)]
    config = PotentialFieldConfig(type="potential_field")  # the paper's gains, the complete graph
    planner = PotentialFieldPlanner(PlannerContext.for_vehicles(ids), config)
    # A packed crowd so that many pairs are inside R_a and the avoidance term does real work.
    side_m = 4.0 * np.sqrt(n)
    slots = {vid: rng.uniform(-side_m, side_m, 3) for vid in ids}
    ref = FormationReference(np.zeros(3), 0.0, slots, slots[ids[0]])
    step_ms, solve_ms = [], []
    for k in range(REPEATS):
        obs = {
            vid: VehicleObservation(rng.uniform(-side_m, side_m, 3), rng.normal(size=3), rng.uniform(-3, 3))
            for vid in ids
        }
        t0 = time.perf_counter()
        planner.step(k * 0.1, obs, ref)
        step_ms.append((time.perf_counter() - t0) * 1e3)
        solve_ms.append(planner.last_info.solve_ms)
    return np.array(step_ms), np.array(solve_ms)


def main() -> None:
    print(f"{'n':>3}  {'step median':>12}  {'step p95':>9}  {'solve median':>13}  {'solve p95':>10}   (ms)")
    for n in (3, 10, 50):
        step_ms, solve_ms = bench(n)
        print(
            f"{n:>3}  {np.median(step_ms):12.3f}  {np.percentile(step_ms, 95):9.3f}"
            f"  {np.median(solve_ms):13.3f}  {np.percentile(solve_ms, 95):10.3f}"
        )


if __name__ == "__main__":
    main()
