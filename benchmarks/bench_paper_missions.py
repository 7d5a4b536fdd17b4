"""The papers' missions flown headless over MAVLink in lockstep: each one's criteria and wall time.

Run: .venv/bin/python benchmarks/bench_paper_missions.py [NAME ...] [--speedup K|max] [--keep DIR]
NAME is a mission file's stem in mission_files/ (or a path to a mission file); none: every mission
registered in PAPER_MISSIONS. Each mission is flown as a user flies it,

  python -m gcs run MISSION --headless --clock lockstep --speedup max --base-port P --report R.json

(the vehicles are SITL processes speaking MAVLink over UDP loopback; the GCS is their clock), then
its report is read: every criterion with its limit, value and whether it held, the metrics the
paper's claims are about, the wall time of the process and the simulated time. These flights are
too long for the test suite (tests/ flies the batch simulator and one short MAVLink mission per
planner); the lead runs this after merging. Lockstep runs are deterministic: a loaded machine
changes the wall time, not the outcome.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSION_DIR = ROOT / "mission_files"

# mission stem -> (paper, what it shows, the metrics worth printing besides the criteria)
PAPER_MISSIONS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "dmpc2022_case1_straight": (
        "seed 001 DMPC (2022)", "case 1: 4 planes, straight; distances settle after about 4.3 s",
        ("pair_distance_settle_s", "formation_error_settle_s", "max_speed_fleet_mps", "planner_counters"),
    ),
    "dmpc2022_case1_straight_quads": (
        "seed 001 DMPC (2022)", "case 1 with 4 quads",
        ("pair_distance_settle_s", "formation_error_settle_s", "max_speed_fleet_mps", "planner_counters"),
    ),
    "dmpc2022_case2_turn": (
        "seed 001 DMPC (2022)", "case 2: fixed 100 m radius; slower than case 1",
        ("pair_distance_settle_s", "max_speed_fleet_mps", "leader_tracking_error_m", "planner_counters"),
    ),
    "dmpc2022_case3_spiral": (
        "seed 001 DMPC (2022)", "case 3: spiral past 20 m/s; saturation, growing tracking error",
        ("pair_distance_settle_s", "max_speed_fleet_mps", "leader_tracking_error_m", "planner_counters"),
    ),
    "dmpc2022_case4_eight": (
        "seed 001 DMPC (2022)", "case 4: 8 planes on a changing-radius stretch of a figure eight",
        ("pair_distance_settle_s", "max_speed_fleet_mps", "leader_tracking_error_m", "planner_counters"),
    ),
}  # fmt: skip


def free_base_port(count: int) -> int:
    """A base port with `count` free UDP ports above it (and their lockstep ports, +1000)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        if base + 1000 + count >= 65535:
            continue
        try:
            socks = []
            for port in [*range(base, base + count), *range(base + 1000, base + 1000 + count)]:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return base
    raise RuntimeError("no free UDP port range")


def mission_path(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path
    candidate = MISSION_DIR / f"{name}.yaml"
    if not candidate.exists():
        known = ", ".join(sorted(PAPER_MISSIONS))
        raise SystemExit(f"no mission {name!r} (mission_files/{name}.yaml); registered: {known}")
    return candidate


def fly(path: Path, speedup: str, out_dir: Path) -> tuple[dict | None, float, str, int]:
    import yaml

    n = len(yaml.safe_load(path.read_text(encoding="utf-8"))["vehicles"])
    report = out_dir / f"{path.stem}.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(path), "--headless", "--clock", "lockstep",
        "--speedup", speedup, "--base-port", str(free_base_port(n)), "--report", str(report),
        "--log-dir", str(out_dir / f"{path.stem}-logs"),
    ]  # fmt: skip
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=3600)
    wall_s = time.perf_counter() - t0
    data = json.loads(report.read_text()) if report.exists() else None
    return data, wall_s, run.stdout + run.stderr, run.returncode


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.3f}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    return str(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("missions", nargs="*", help="mission stems (default: every registered mission)")
    parser.add_argument("--speedup", default="max", help="lockstep speed-up cap (default: max)")
    parser.add_argument("--keep", type=Path, help="keep the reports and logs in this directory")
    args = parser.parse_args()
    names = args.missions or list(PAPER_MISSIONS)
    print(f"python {platform.python_version()}  nproc {os.cpu_count()}  load {os.getloadavg()[0]:.2f}")
    out_dir = args.keep or Path(tempfile.mkdtemp(prefix="paper-missions-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = []
    for name in names:
        path = mission_path(name)
        paper, what, extras = PAPER_MISSIONS.get(path.stem, ("", "", ()))
        report, wall_s, output, code = fly(path, args.speedup, out_dir)
        print(f"\n== {path.stem}  {paper}: {what}")
        if report is None:
            print(f"   no report (exit {code}); last output:\n" + "\n".join(output.splitlines()[-15:]))
            summary.append((path.stem, False, wall_s, float("nan")))
            continue
        m = report["metrics"]
        print(f"   ok {report['ok']}  exit {code}  wall {wall_s:.1f} s  sim {report['sim_duration_s']:.1f} s"
              f"  error {report['error']}")  # fmt: skip
        for key, c in m.get("criteria", {}).items():
            state = "held" if c["held"] else "FAILED"
            print(f"   {state:6s} {key}: {_fmt(c['value'])} (limit {_fmt(c['limit'])})")
        for key in extras:
            if key in m:
                print(f"   {key}: {_fmt(m[key])}")
        timing = report.get("timing", {}).get("planner_solve_ms")
        if timing:
            print(f"   planner_solve_ms (OSQP, summed over the fleet per step): {_fmt(timing)}")
        summary.append((path.stem, bool(report["ok"]), wall_s, report["sim_duration_s"]))
    print("\nmission                              ok     wall_s  sim_s")
    for stem, ok, wall_s, sim_s in summary:
        print(f"{stem:36s} {str(ok):6s} {wall_s:7.1f} {sim_s:6.1f}")
    if not args.keep:
        print(f"(reports in {out_dir})")
    ok = sum(1 for _, good, _, _ in summary if good)
    print(f"missions {len(summary)} ok {ok} wall_s {sum(w for _, _, w, _ in summary):.1f}")


if __name__ == "__main__":
    main()
