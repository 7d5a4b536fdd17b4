"""The papers' missions flown headless over MAVLink in lockstep: each one's criteria and wall time.

Run: .venv/bin/python benchmarks/bench_paper_missions.py [MISSION ...] [--quick] [--base-port P]

Each MISSION is a file of mission_files/ by name (chen2023_helix_wind) or a path; none: every
mission of mission_files/. Each is flown as a user flies it,
  python -m gcs run MISSION --headless --clock lockstep --speedup max --base-port P
      --report TMP/r.json --log-dir TMP/logs
(bench_mission_wall.run_mission: its own session, every process it started accounted for), one
after the other. Per mission: the exit code, whether the report is ok, the simulated formation
phase, the wall time of the whole process (launch, connect, takeoff, formation, landing), the
achieved speed-up over the formation phase, and every criterion with its value and limit.
--quick cuts every formation phase to 30 s (the criteria are then evaluated on that part only).
Summary line: `missions N ok K wall_s W` (W the sum of the wall times).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path

import yaml
from bench_mission_wall import run_mission, trimmed_copy

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "mission_files"
QUICK_DURATION_S = 30.0
# What the papers' claims are about, printed for every mission besides its criteria.
CLAIM_METRICS = (
    "pair_distance_settle_s", "formation_error_settle_s", "max_speed_fleet_mps",
    "leader_tracking_error_m", "slot_error_rms_m", "min_separation_m", "planner_counters",
)  # fmt: skip


def resolve(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path.resolve()
    candidate = MISSIONS / f"{name}.yaml"
    if candidate.is_file():
        return candidate
    known = ", ".join(sorted(p.stem for p in MISSIONS.glob("*.yaml")))
    raise SystemExit(f"bench_paper_missions: no mission {name!r}; mission_files has: {known}")


def _value(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("missions", nargs="*", help="mission names (files of mission_files/) or paths; none: all")
    ap.add_argument(
        "--quick", action="store_true", help=f"cut every formation phase to {QUICK_DURATION_S:g} s"
    )
    ap.add_argument("--base-port", type=int, default=17540, help="UDP port of vehicle 0")
    args = ap.parse_args()
    paths = [resolve(m) for m in args.missions] or sorted(MISSIONS.glob("*.yaml"))
    print(
        f"python {platform.python_version()}, nproc {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; "
        f"lockstep, speed-up max, {len(paths)} mission(s)"
    )
    total_wall, n_ok = 0.0, 0
    for path in paths:
        with tempfile.TemporaryDirectory(prefix="bench_paper_missions-") as tmp_name:
            tmp = Path(tmp_name)
            mission = trimmed_copy(path, QUICK_DURATION_S, tmp) if args.quick else path
            duration = float(yaml.safe_load(mission.read_text(encoding="utf-8")).get("duration_s", 0.0))
            timeout_s = 300.0 + 2.0 * duration
            try:
                wall_s, code, out, report, leftovers = run_mission(
                    mission, "max", "lockstep", args.base_port, tmp, timeout_s
                )
            except RuntimeError as err:
                print(f"\n{path.stem}: FAILED to finish: {err}")
                continue
        total_wall += wall_s
        print(f"\n{path.stem}  ({duration:g} s formation phase)")
        if report is None:
            print(f"  exit {code}, no report:\n{out[-2000:]}")
            continue
        ok = bool(report.get("ok"))
        n_ok += ok
        sim_s = float(report.get("sim_duration_s") or 0.0)
        print(
            f"  exit {code}, ok {ok}, wall {wall_s:.1f} s, formation {sim_s:.1f} s simulated "
            f"({sim_s / wall_s:.1f}x the whole process), error {report.get('error')}"
            + (", processes left behind (ended)" if leftovers else "")
        )
        metrics = report.get("metrics") or {}
        shown = {k: metrics[k] for k in CLAIM_METRICS if k in metrics}
        print("    " + ", ".join(f"{k} {_value(v)}" for k, v in shown.items()))
        criteria = metrics.get("criteria") or {}
        for name, c in criteria.items():
            mark = "held  " if c.get("held") else "FAILED"
            print(f"    {mark} {name}: {_value(c.get('value'))} (limit {_value(c.get('limit'))})")
    print(f"\nmissions {len(paths)} ok {n_ok} wall_s {total_wall:.1f}")
    return 0 if n_ok == len(paths) else 1


if __name__ == "__main__":
    sys.exit(main())
