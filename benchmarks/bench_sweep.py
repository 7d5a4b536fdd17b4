"""Sweep throughput (issue 18): runs per minute of `gcs sweep` for batch and SITL runs, on the
local process pool against a Ray cluster on this machine, and the per-run overhead Ray adds.

Run: .venv/bin/python benchmarks/bench_sweep.py [--batch-runs K] [--sitl-runs K] [--workers N]
     [--duration S] [--ray ADDRESS]   (needs `pip install '.[cluster]'`)
The sweep is the generated grid mission (gcs/mission/generated.py, 3 quads, S seconds of
formation, GPS noise) over seeds. Each figure is the sweep's wall time from the first run to the
last (planning excluded); Ray's start-up (ray.init of a new local cluster) is given apart, and
its per-run overhead two ways: the wall time difference per run against the local pool, and the
round trip of an empty Ray task (what Ray itself costs a run, without our run's own process).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import yaml

from gcs.sweep.cli import run_sweep
from gcs.sweep.spec import parse_sweep


def spec(simulator: str, runs: int, duration_s: float):
    return parse_sweep(
        yaml.safe_dump(
            {
                "name": f"bench_{simulator}",
                "generated": {"kind": "grid", "duration_s": duration_s},
                "simulator": simulator,
                "set": {"environment.gps_noise": {"horizontal_sigma_m": 0.5, "vertical_sigma_m": 0.5}},
                "seeds": {"start": 0, "count": runs},
                "axes": {"n_vehicles": [3]},
                "timeout_s": 600,
            }
        )
    )


def timed(simulator: str, runs: int, duration_s: float, workers: int, ray: str | None) -> tuple[float, int]:
    with tempfile.TemporaryDirectory() as out:
        start = time.monotonic()
        result = run_sweep(
            spec(simulator, runs, duration_s), Path(out), Path(out), workers, ray, log=lambda m: None
        )
        wall = time.monotonic() - start
    return wall, sum(r["status"] == "ok" for r in result.rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch-runs", type=int, default=8)
    ap.add_argument("--sitl-runs", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of formation per run")
    ap.add_argument("--ray", default="local", help="the Ray cluster (default: a new one on this machine)")
    args = ap.parse_args()

    figures: dict[tuple[str, str], tuple[float, int, int]] = {}
    for simulator, runs in (("batch", args.batch_runs), ("sitl", args.sitl_runs)):
        wall, ok = timed(simulator, runs, args.duration, args.workers, None)
        figures[(simulator, "local")] = (wall, ok, runs)

    import ray

    from gcs.sweep.run_ray import connect

    start = time.monotonic()
    connect(args.ray, args.workers)
    init_s = time.monotonic() - start

    @ray.remote(num_cpus=1)
    def empty() -> None:
        return None

    ray.get(empty.remote())  # a worker up
    start = time.monotonic()
    for _ in range(50):
        ray.get(empty.remote())
    task_ms = (time.monotonic() - start) / 50 * 1e3
    for simulator, runs in (("batch", args.batch_runs), ("sitl", args.sitl_runs)):
        wall, ok = timed(simulator, runs, args.duration, args.workers, args.ray)
        figures[(simulator, "ray")] = (wall, ok, runs)
    ray.shutdown()

    print(f"{args.workers} workers, runs of {args.duration:g} s formation (3 quads, generated grid)")
    print(f"{'simulator':9s} {'runner':6s} {'runs':>4s} {'ok':>3s} {'wall s':>7s} {'runs/min':>8s}")
    for (simulator, runner), (wall, ok, runs) in figures.items():
        print(f"{simulator:9s} {runner:6s} {runs:4d} {ok:3d} {wall:7.1f} {60.0 * runs / wall:8.1f}")
    print(f"Ray: start-up (ray.init, {args.ray}) {init_s:.1f} s; an empty task's round trip {task_ms:.1f} ms")
    for simulator in ("batch", "sitl"):
        (lw, _, n), (rw, _, _) = figures[(simulator, "local")], figures[(simulator, "ray")]
        per_run_s = (rw - lw) / n * args.workers
        print(f"Ray overhead per {simulator} run (wall difference / runs x workers): {per_run_s:+.2f} s")


if __name__ == "__main__":
    main()
