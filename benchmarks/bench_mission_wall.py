"""Wall time of the full integration scenario: `gcs run` on a mission, SITL fleet and all.

Run: .venv/bin/python benchmarks/bench_mission_wall.py [--quick] [--mission FILE] [--speedup K|max]
         [--clock wall|lockstep]

Runs, as a subprocess (its own session, so every vehicle it starts can be accounted for):
  python -m gcs run MISSION --headless --clock CLOCK --speedup K --base-port 16540
      --report TMP/r.json --log-dir TMP/logs
(default: the wall clock at 20x, as this benchmark has always measured; --clock lockstep
--speedup max is the lockstep run as fast as the machine allows)
times it, reads the JSON report and prints what the run cost and what it achieved.

- wall (process): start to exit of the `gcs run` process, Python start-up and fleet launch
  included: what a user or the test suite waits.
- wall (report): the runner's own wall_duration_s (from connecting to the fleet until landed).
- sim (report): sim_duration_s, the formation phase on the mission clock (takeoff and landing
  are not in it), so "achieved speed-up" = sim / wall (report) is below the asked factor by
  the time spent connecting, taking off and landing.
- GCS clock at exit: the last `gcs [  t s]` stamp of the run's log, the whole run in simulated s.
- vehicle_clock_lag_max_s: how far the slowest vehicle's simulated time fell behind the GCS
  clock; near 0 means every vehicle kept up with the speed-up.

--quick flies a trimmed copy of the mission: formation phase cut to 85 s (for the Liao mission:
the triangle behind the first two waypoints, before the first reshaping at 90 s), events,
waypoints and yaw entries after that dropped; the criteria are evaluated on that part only.
Summary line: `wall_s X sim_s Y ok Z` (wall = the process's wall time).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_MISSION = ROOT / "mission_files" / "liao2014_reconfiguration.yaml"
QUICK_DURATION_S = 85.0
STAMP = re.compile(r"^gcs \[\s*([0-9.]+)s\]", re.MULTILINE)


def trimmed_copy(mission: Path, duration_s: float, out_dir: Path) -> Path:
    """The mission with its formation phase cut to `duration_s` (timed entries after it dropped)."""
    data = yaml.safe_load(mission.read_text(encoding="utf-8"))
    if float(data.get("duration_s", math.inf)) <= duration_s:
        return mission
    data["duration_s"] = duration_s

    def keep(entries):
        return [e for e in entries if not isinstance(e, dict) or float(e.get("t_s", 0.0)) <= duration_s]

    if isinstance(data.get("events"), list):
        data["events"] = keep(data["events"])
    leader = data.get("leader")
    if isinstance(leader, dict):
        for key in ("waypoints", "yaw"):
            if isinstance(leader.get(key), list):
                leader[key] = keep(leader[key])
    out = out_dir / f"{mission.stem}_first{duration_s:g}s.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return out


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _end_group(pgid: int) -> None:
    """SIGTERM the run's process group, then SIGKILL whatever is left after 10 s."""
    if not _group_alive(pgid):
        return
    os.killpg(pgid, signal.SIGTERM)
    deadline = time.monotonic() + 10.0
    while _group_alive(pgid) and time.monotonic() < deadline:
        time.sleep(0.1)
    if _group_alive(pgid):
        os.killpg(pgid, signal.SIGKILL)


def run_mission(mission: Path, speedup: str, clock: str, base_port: int, tmp: Path, timeout_s: float):
    report_path = tmp / "r.json"
    argv = [
        sys.executable,
        "-m",
        "gcs",
        "run",
        str(mission),
        "--headless",
        "--clock",
        clock,
        "--speedup",
        speedup,
    ]
    argv += ["--base-port", str(base_port), "--report", str(report_path), "--log-dir", str(tmp / "logs")]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        argv,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    leftovers = False
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _end_group(proc.pid)
        out, _ = proc.communicate()
        raise RuntimeError(f"gcs run did not finish within {timeout_s:g} s wall:\n{out[-3000:]}") from None
    finally:
        wall_s = time.perf_counter() - t0
        if proc.poll() is None:  # interrupted (Ctrl-C) before it ended
            _end_group(proc.pid)
            proc.wait()
        if _group_alive(proc.pid):
            leftovers = True
            _end_group(proc.pid)
    report = json.loads(report_path.read_text(encoding="utf-8")) if report_path.exists() else None
    return wall_s, proc.returncode, out, report, leftovers


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"fly only the first {QUICK_DURATION_S:g} s")
    ap.add_argument("--mission", type=Path, default=DEFAULT_MISSION, help="mission YAML file")
    ap.add_argument("--speedup", default="20", help="simulated seconds per wall second, or max (lockstep)")
    ap.add_argument("--clock", choices=["wall", "lockstep"], default="wall")
    ap.add_argument("--base-port", type=int, default=16540, help="UDP port of vehicle 0")
    ap.add_argument("--timeout", type=float, default=None, help="wall seconds before the run is killed")
    args = ap.parse_args()
    pace = 20.0 if args.speedup == "max" else float(args.speedup)
    if not pace > 0:
        ap.error("--speedup must be > 0 or max")
    mission_path = args.mission.resolve()
    if not mission_path.is_file():
        ap.error(f"no mission file {args.mission}")

    with tempfile.TemporaryDirectory(prefix="bench_mission_wall-") as tmp_name:
        tmp = Path(tmp_name)
        mission = trimmed_copy(mission_path, QUICK_DURATION_S, tmp) if args.quick else mission_path
        duration = float(yaml.safe_load(mission.read_text(encoding="utf-8")).get("duration_s", 400.0))
        timeout_s = args.timeout or 120.0 + 3.0 * (duration + 120.0) / pace
        print(
            f"python {platform.python_version()}, nproc {os.cpu_count()}; "
            f"mission {mission.name} ({duration:g} s formation phase), speedup {args.speedup}, "
            f"clock {args.clock}, "
            f"base port {args.base_port}; load average {os.getloadavg()[0]:.2f}"
        )
        try:
            wall_s, code, out, report, leftovers = run_mission(
                mission, args.speedup, args.clock, args.base_port, tmp, timeout_s
            )
        except RuntimeError as err:
            print(f"bench_mission_wall: {err}", file=sys.stderr)
            return 1

    if report is None:
        print(f"gcs run exited {code} without a report:\n{out[-3000:]}", file=sys.stderr)
        return 1
    stamps = STAMP.findall(out)
    gcs_clock_s = float(stamps[-1]) if stamps else math.nan
    m = report.get("metrics") or {}
    timing = report.get("timing") or {}
    clock = report.get("clock") or {}
    solve = timing.get("planner_solve_ms") or {}
    sim_s = float(report.get("sim_duration_s") or 0.0)
    report_wall = float(report.get("wall_duration_s") or math.nan)

    def num(x, fmt: str = ".3f") -> str:
        return "n/a" if x is None else format(x, fmt)

    rows = [
        ("wall (process)", f"{wall_s:.2f}", "s"),
        ("wall (report)", num(report_wall, ".2f"), "s"),
        ("sim (report, formation phase)", num(sim_s, ".1f"), "s"),
        ("GCS clock at exit (whole run)", num(gcs_clock_s, ".1f"), "s"),
        ("asked speed-up", args.speedup, "x"),
        ("achieved speed-up sim/wall(report)", num(sim_s / report_wall if report_wall else None, ".2f"), "x"),
        ("achieved speed-up sim/wall(process)", f"{sim_s / wall_s:.2f}", "x"),
        ("exit code", str(code), ""),
        ("report ok", str(report.get("ok")), ""),
        ("min_separation_m", num(m.get("min_separation_m")), "m"),
        ("steady_distance_error_max_m", num(m.get("steady_distance_error_max_m")), "m"),
        ("planner_solve_ms median", num(solve.get("median")), "ms"),
        ("planner_solve_ms p95", num(solve.get("p95")), "ms"),
        ("planner_solve_ms max", num(solve.get("max")), "ms"),
        ("vehicle_clock_lag_max_s", num(timing.get("vehicle_clock_lag_max_s")), "s"),
        ("clock", f"{clock['mode']}, deterministic {clock.get('deterministic')}", ""),
        ("faithful to the mission", str(clock.get("faithful")), ""),
        ("processes left behind", "yes (killed)" if leftovers else "none", ""),
    ]
    failed = [name for name, c in (m.get("criteria") or {}).items() if not c.get("held")]
    rows.insert(9, ("criteria failed", ", ".join(failed) or "none", ""))
    if report.get("error"):
        rows.append(("error", str(report["error"]), ""))
    print()
    for label, value, unit in rows:
        print(f"{label:36s}  {value:>12}  {unit}")
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")
    print(f"\nwall_s {wall_s:.2f} sim_s {sim_s:.1f} ok {report.get('ok')}")
    return 0 if code in (0, 1) and not leftovers else 1


if __name__ == "__main__":
    sys.exit(main())
