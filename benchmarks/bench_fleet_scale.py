"""How many pid quads the GCS flies in formation on this machine, and how fast.

For each fleet size N it writes a potential-field grid mission for N quads (gcs.mission.generated,
90 s of formation behind a virtual leader) and flies it with `python -m gcs run MISSION --headless`:

- lockstep, uncapped: simulated seconds per wall second (the formation phase, and the whole run),
  CPU per vehicle and of the GCS (from /proc, over the formation phase), memory (resident sets
  of the GCS and every vehicle), failsafes tripped (the vehicles' status texts), the outcome;
- lockstep capped at 1x: whether the outcome is identical (metrics and trajectory digest), and
  whether the machine kept up with 1x;
- the wall clock, at increasing speed-ups, up to the largest one the run stays faithful at (the
  report's clock.faithful: no vehicle fell behind, no planner tick ran late).

    .venv/bin/python benchmarks/bench_fleet_scale.py [--sizes 10,30,100] [--duration S]
        [--no-wall] [--no-capped] [--vehicles-per-process K|auto] [--repeat R] [--quick]

Last line: `rtf_lockstep_N X cpu_per_vehicle_ms_N Y ...` (simulated s per wall s, and CPU ms per
vehicle per simulated second, per size).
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gcs.mission.generated import grid_mission  # noqa: E402
from gcs.sim.ports import free_udp_ports  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")
WALL_SPEEDUPS = (1, 2, 4, 8, 12, 16, 24, 32)
HEADER = (
    "run", "ok", "rtf_formation", "rtf_run", "cpu_per_vehicle_ms", "gcs_cpu_ms", "gcs_share", "rss_mb",
    "failsafes", "min_separation_m", "faithful", "digest",
)  # fmt: skip


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its finished children."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            parts = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(parts[11]) + int(parts[12])) / TICK


def rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(x) for x in out]


def fly(mission: Path, n: int, workdir: Path, label: str, *args: str) -> dict:
    """One `gcs run`; the report plus what was measured around the formation phase."""
    report_path = workdir / f"{label}.json"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(mission), "--headless", "--base-port", str(free_udp_ports(n)),
        "--report", str(report_path), "--log-dir", str(workdir / f"{label}-logs"), *args,
    ]  # fmt: skip
    wall0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    marks: dict[str, tuple[float, float, float, float]] = {}
    rss = 0.0
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if "phase: formation" in line or "formation phase complete" in line:
            kids = children(proc.pid)
            vehicles_cpu = sum(cpu_s(k) for k in kids)
            rss = max(rss, rss_mb(proc.pid) + sum(rss_mb(k) for k in kids))
            marks["start" if "phase:" in line else "end"] = (
                time.monotonic(),
                cpu_s(proc.pid),
                vehicles_cpu,
                len(kids),
            )
    proc.wait()
    total_wall = time.monotonic() - wall0
    if not report_path.exists():
        return {"label": label, "failed": "".join(lines[-20:])}
    report = json.loads(report_path.read_text())
    out = {"label": label, "report": report, "total_wall_s": total_wall, "rss_mb": rss}
    if "start" in marks and "end" in marks:
        (w0, g0, v0, k), (w1, g1, v1, _) = marks["start"], marks["end"]
        sim = report["phases"]["formation"]["sim_s"]
        out.update(
            formation_wall_s=w1 - w0,
            formation_sim_s=sim,
            gcs_cpu_s=g1 - g0,
            vehicles_cpu_s=v1 - v0,
            processes=k,
        )
    texts = [t for v in report["vehicles"] for t in v["status_texts"]]
    out["failsafes"] = sum("Failsafe" in t for t in texts)
    return out


def describe(run: dict, n: int) -> dict:
    if "failed" in run:
        return {"run": run["label"], "failed": run["failed"][-300:]}
    r = run["report"]
    sim_total = sum(p["sim_s"] for p in r["phases"].values())
    row = {
        "run": run["label"],
        "ok": r["ok"],
        "error": r["error"],
        "rtf_formation": run.get("formation_sim_s", 0) / max(run.get("formation_wall_s", 1e-9), 1e-9),
        "rtf_run": sim_total / sum(p["wall_s"] for p in r["phases"].values()),
        "cpu_per_vehicle_ms": 1000
        * run.get("vehicles_cpu_s", 0)
        / n
        / max(run.get("formation_sim_s", 1), 1e-9),
        "gcs_cpu_ms": 1000 * run.get("gcs_cpu_s", 0) / max(run.get("formation_sim_s", 1), 1e-9),
        "gcs_share": run.get("gcs_cpu_s", 0)
        / max(run.get("gcs_cpu_s", 0) + run.get("vehicles_cpu_s", 0), 1e-9),
        "rss_mb": run["rss_mb"],
        "failsafes": run["failsafes"],
        "min_separation_m": (r["metrics"] or {}).get("min_separation_m"),
        "digest": r["trajectory_digest"][:16],
        "faithful": r["clock"].get("faithful"),
        "phases": {k: (round(v["sim_s"], 1), round(v["wall_s"], 1)) for k, v in r["phases"].items()},
    }
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10,30,100")
    ap.add_argument("--duration", type=float, default=90.0, help="formation phase, simulated s")
    ap.add_argument("--no-wall", action="store_true", help="skip the wall-clock runs")
    ap.add_argument("--no-capped", action="store_true", help="skip the lockstep run capped at 1x")
    ap.add_argument("--quick", action="store_true", help="sizes 3 and 5, 10 s: checks the script works")
    ap.add_argument("--vehicles-per-process", default="auto", help="passed to gcs run (default auto)")
    ap.add_argument("--repeat", type=int, default=1, help="uncapped lockstep runs per size (median reported)")
    args = ap.parse_args()
    sizes = [3, 5] if args.quick else [int(x) for x in args.sizes.split(",")]
    duration = 10.0 if args.quick else args.duration
    print(f"python {platform.python_version()}, nproc {os.cpu_count()}, load {os.getloadavg()[0]:.2f}")
    summary = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for n in sizes:
            mission = work / f"grid{n}.yaml"
            mission.write_text(yaml.safe_dump(grid_mission(n, duration_s=duration), sort_keys=False))
            rows = []
            per = ("--vehicles-per-process", args.vehicles_per_process)
            uncapped = [
                describe(fly(mission, n, work, f"lockstep-uncapped-{n}-{r}", *per), n)
                for r in range(args.repeat)
            ]
            ok_runs = sorted((r for r in uncapped if "failed" not in r), key=lambda r: r["rtf_formation"])
            rows.extend(uncapped)
            if len(uncapped) > 1 and ok_runs:
                median = ok_runs[len(ok_runs) // 2]
                print(
                    f"  median of {len(ok_runs)} uncapped runs: rtf_formation {median['rtf_formation']:.2f}"
                )
                rows = [median] + [r for r in rows if r is not median]
            if not args.no_capped:
                rows.append(describe(fly(mission, n, work, f"lockstep-1x-{n}", "--speedup", "1", *per), n))
            best_wall = None
            if not args.no_wall:
                for k in WALL_SPEEDUPS:
                    wall_args = ("--clock", "wall", "--speedup", str(k), *per)
                    row = describe(fly(mission, n, work, f"wall-{k}x-{n}", *wall_args), n)
                    rows.append(row)
                    if not (row.get("ok") and row.get("faithful")):
                        break
                    best_wall = row
            print(f"\n== {n} quads, {duration:g} s formation ==")
            header = HEADER
            print(" | ".join(header))
            for row in rows:
                if "failed" in row:
                    print(f"{row['run']} | FAILED: {row['failed']!r}")
                    continue
                cells = []
                for h in header:
                    v = row.get(h)
                    cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
                print(" | ".join(cells))
            for row in rows:
                if "phases" in row:
                    print(f"  {row['run']} phases (sim s, wall s): {row['phases']}")
            first = rows[0]
            same = [
                r["run"]
                for r in rows[1:]
                if r.get("run", "").startswith("lockstep") and r.get("digest") == first.get("digest")
            ]
            print(f"  lockstep runs with the uncapped run's outcome: {same or 'none'}")
            print(f"  largest faithful wall-clock speed-up: {best_wall['run'] if best_wall else 'none'}")
            summary.append((n, first.get("rtf_formation", 0.0), first.get("cpu_per_vehicle_ms", 0.0)))
    print("\n" + " ".join(f"rtf_lockstep_{n} {r:.2f} cpu_per_vehicle_ms_{n} {c:.1f}" for n, r, c in summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
