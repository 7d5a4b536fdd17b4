"""Zhao 2012 Case 4 (the pop-up pole) over MAVLink in lockstep, over many seeds, under the position
noise of a motion-capture lab: does every run keep d_safe?

Run: .venv/bin/python benchmarks/bench_case4_mavlink.py [--seeds 20] [--noise-m 0.003] [--duration-s 12]
     [--base-port P]

mission_files/zhao_ch4_case4.yaml flown as a user flies it (bench_mission_wall.run_mission:
`python -m gcs run ... --headless --clock lockstep --speedup max`), once per seed, with the
mission's `seed` set and a position fix of `--noise-m` (sigma, white, 50 Hz: the thesis flew
under Vicon, millimetres; the environment's gps_noise is the project's stand-in for it, project
choice) so the seeds differ. The formation phase is cut to --duration-s (the pole is passed by
~5 s; the criteria that need the 20 s settling are then not meaningful and are not counted).
Per seed: the closest approach of every pair (report's min_separation_m, segment-wise, metres),
the pole's clearance, the fallbacks and the wall time. Summary line:
`runs N at_or_above_d_safe K min_separation_m M` (d_safe from the mission's planner).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path

import yaml
from bench_mission_wall import run_mission

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "mission_files" / "zhao_ch4_case4.yaml"
COUNTED = ("min_separation_m", "no_obstacle_violations", "no_collisions", "waypoints_reached")


def noisy_copy(seed: int, noise_m: float, duration_s: float, out_dir: Path) -> Path:
    data = yaml.safe_load(MISSION.read_text(encoding="utf-8"))
    data["seed"] = seed
    data["duration_s"] = duration_s
    data["criteria"].pop("slot_error_rms_max_m", None)  # measured after the 20 s settling
    if noise_m > 0:
        data["environment"]["gps_noise"] = {
            "horizontal_sigma_m": noise_m,
            "vertical_sigma_m": noise_m,
            "velocity_sigma_mps": 0.01,
            "rate_hz": 50.0,
        }
    path = out_dir / f"case4_seed{seed}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--noise-m", type=float, default=0.003, help="position noise sigma (m)")
    ap.add_argument("--duration-s", type=float, default=12.0, help="formation phase (s)")
    ap.add_argument("--base-port", type=int, default=17640, help="UDP port of vehicle 0")
    args = ap.parse_args()
    d_safe = float(yaml.safe_load(MISSION.read_text(encoding="utf-8"))["planner"]["d_safe_m"])
    print(
        f"python {platform.python_version()}, nproc {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; "
        f"lockstep, {args.seeds} seeds, noise {args.noise_m * 1000:g} mm, d_safe {d_safe:g} m"
    )
    ok, worst = 0, float("inf")
    for seed in range(args.seeds):
        with tempfile.TemporaryDirectory(prefix="bench_case4-") as tmp_name:
            tmp = Path(tmp_name)
            mission = noisy_copy(seed, args.noise_m, args.duration_s, tmp)
            try:
                wall_s, code, out, report, _left = run_mission(
                    mission, "max", "lockstep", args.base_port, tmp, 300.0 + 4.0 * args.duration_s
                )
            except RuntimeError as err:
                print(f"seed {seed}: FAILED to finish: {err}")
                continue
        if report is None or report.get("error"):
            print(f"seed {seed}: exit {code}, error {report and report.get('error')}\n{out[-1500:]}")
            continue
        m = report["metrics"]
        sep = float(m["min_separation_m"])
        worst = min(worst, sep)
        held = all(m["criteria"][k]["held"] for k in COUNTED if k in m["criteria"])
        ok += sep >= d_safe and held
        pairs = ", ".join(f"{k} {v:.3f}" for k, v in m["min_separation_by_pair_m"].items())
        print(
            f"seed {seed:2d}  min_separation {sep:.3f} m ({pairs}); pole clearance "
            f"{m['obstacle_clearance_min_m']:.3f} m; fallbacks {m['planner_fallbacks']['total']}; "
            f"criteria held {held}; wall {wall_s:.1f} s"
        )
    print(f"\nruns {args.seeds} at_or_above_d_safe {ok} min_separation_m {worst:.3f}")
    return 0 if ok == args.seeds else 1


if __name__ == "__main__":
    sys.exit(main())
