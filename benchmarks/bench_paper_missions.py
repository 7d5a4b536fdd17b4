"""The papers' missions flown over MAVLink as a user flies them: each one's criteria and wall time.

Run: .venv/bin/python benchmarks/bench_paper_missions.py MISSION [MISSION ...] [--duration S]
         [--base-port P] [--timeout S]

MISSION is a file in mission_files/ by name (`zhu2017_consensus`) or a path. Each is flown with
  python -m gcs run MISSION --headless --clock lockstep --base-port P --report TMP/r.json
      --log-dir TMP/logs
(lockstep, uncapped: the outcome depends on the mission only), one after the other. For each it
prints every criterion (limit, value, held), the settling times and the top speed, the planner's
solve time, the simulated and wall seconds and whether a vehicle process was left behind. These
are the long flights the test suite leaves out (the 1000 s Zhu 2017 mission, ...). `--duration`
flies a copy with its formation phase cut to S seconds (a check that the script works).
Summary line: `missions N ok K wall_s W` (W: the sum of the processes' wall times).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "mission_files"


def mission_path(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path.resolve()
    path = MISSIONS / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in MISSIONS.glob("*.yaml")))
        raise SystemExit(f"no mission {name!r}: give a file or one of {known}")
    return path


def _left_behind(base_port: int, count: int) -> list[int]:
    """Pids of SITL processes still streaming to the run's ports (a leak)."""
    wanted = {f"127.0.0.1:{base_port + k}" for k in range(count)}
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            args = Path(f"/proc/{entry}/cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if "sitl" in args and wanted & {part for a in args for part in a.split(",")}:
            pids.append(int(entry))
    return pids


def fly(path: Path, base_port: int, duration_s: float | None, timeout_s: float, tmp: Path) -> dict:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    if duration_s is not None:
        data["duration_s"] = min(float(data["duration_s"]), duration_s)
        path = tmp / path.name
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    report_path = tmp / f"{path.stem}.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(path), "--headless", "--clock", "lockstep",
        "--base-port", str(base_port), "--report", str(report_path), "--log-dir", str(tmp / "logs"),
    ]  # fmt: skip
    started = time.perf_counter()
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)
    wall_s = time.perf_counter() - started
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    return {
        "name": path.stem,
        "exit": run.returncode,
        "wall_s": wall_s,
        "report": report,
        "output": (run.stdout + run.stderr)[-3000:],
        "left_behind": _left_behind(base_port, len(data.get("vehicles", []))),
    }


def show(result: dict) -> None:
    r = result["report"]
    print(f"\n== {result['name']}: exit {result['exit']}, wall {result['wall_s']:.1f} s")
    if not r:
        print("no report; the run's output:\n" + result["output"])
        return
    m = r.get("metrics") or {}
    print(f"ok {r.get('ok')}  error {r.get('error')}  sim {r.get('sim_duration_s')} s  "
          f"wall (runner) {r.get('wall_duration_s')} s")  # fmt: skip
    for name, c in (m.get("criteria") or {}).items():
        mark = "held  " if c["held"] else "FAILED"
        print(f"  {mark} {name:32s} limit {c['limit']!s:>12}  value {c['value']}")
    keys = (
        "pair_distance_settle_s", "formation_error_settle_s", "min_separation_m", "slot_error_rms_m",
        "slot_error_max_m", "max_speed_mps", "leader_tracking_error_m",
    )  # fmt: skip
    for key in keys:
        if key in m:
            print(f"  {key:32s} {m[key]}")
    timing = (r.get("timing") or {}).get("planner_solve_ms")
    if timing:
        print(f"  planner_solve_ms                 {timing}")
    if result["left_behind"]:
        print(f"  LEFT BEHIND: vehicle processes {result['left_behind']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("missions", nargs="+", help="mission names (mission_files/NAME.yaml) or files")
    parser.add_argument("--duration", type=float, default=None, help="cut each formation phase to S s")
    parser.add_argument("--base-port", type=int, default=17540)
    parser.add_argument("--timeout", type=float, default=3600.0, help="wall seconds per mission")
    args = parser.parse_args()
    paths = [mission_path(n) for n in args.missions]
    print(f"python {platform.python_version()}, nproc {os.cpu_count()}, load {os.getloadavg()}")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in paths:
            result = fly(path, args.base_port, args.duration, args.timeout, Path(tmp))
            show(result)
            results.append(result)
    ok = sum(1 for r in results if r["exit"] == 0 and r["report"].get("ok") and not r["left_behind"])
    print(f"\nmissions {len(results)} ok {ok} wall_s {sum(r['wall_s'] for r in results):.1f}")


if __name__ == "__main__":
    main()
