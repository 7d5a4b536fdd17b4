"""Fly a mission over MAVLink through the lossy proxy (gcs/sim/lossy_proxy.py), as a user would
with a fleet launched by hand: the vehicles started with `gcs.launcher.sitl_argv` (sending to
the proxy), then `python -m gcs run MISSION --attach --clock wall` on the GCS's ports. Used by
tests/test_faults.py and benchmarks/bench_faults.py."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import yaml

from gcs.launcher import sitl_argv
from gcs.mission.loader import parse_mission
from gcs.sim.lossy_proxy import LossyProxy
from gcs.sim.ports import free_udp_ports

OnLine = Callable[[str, LossyProxy, list[subprocess.Popen]], None]


def fly_through_proxy(
    data: dict,
    workdir: Path,
    loss: float = 0.0,
    delay_s: float = 0.0,
    seed: int = 0,
    speedup: float = 1.0,
    on_line: OnLine | None = None,
    timeout_s: float = 300.0,
) -> dict:
    """The GCS's report, with its output under _output and its exit code under _exit;
    `on_line(line, proxy, vehicles)` sees each line the GCS prints (to cut a link, kill a
    vehicle at a phase)."""
    text = yaml.safe_dump(data, sort_keys=False)
    path = workdir / f"{data['name']}.yaml"
    path.write_text(text)
    mission = parse_mission(text)
    n = len(mission.vehicles)
    gcs_base = free_udp_ports(n)
    vehicle_base = free_udp_ports(n)
    while abs(vehicle_base - gcs_base) < n:
        vehicle_base = free_udp_ports(n)
    report_path = workdir / f"{data['name']}-report.json"
    logs: list = []
    vehicles: list[subprocess.Popen] = []
    lines: list[str] = []
    with LossyProxy(vehicle_base, gcs_base, n, loss, delay_s, seed) as proxy:
        try:
            for k in range(n):
                log = tempfile.TemporaryFile(mode="w+")
                logs.append(log)
                vehicles.append(
                    subprocess.Popen(
                        sitl_argv(mission, k, vehicle_base, speedup), stdout=log, stderr=subprocess.STDOUT
                    )
                )
            cmd = [
                sys.executable, "-m", "gcs", "run", str(path), "--attach", "--clock", "wall",
                "--speedup", f"{speedup:g}", "--headless", "--base-port", str(gcs_base),
                "--report", str(report_path), "--log-dir", str(workdir / "logs"),
            ]  # fmt: skip
            gcs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            deadline = time.monotonic() + timeout_s
            assert gcs.stdout is not None
            for line in gcs.stdout:
                lines.append(line)
                if on_line is not None:
                    on_line(line, proxy, vehicles)
                if time.monotonic() > deadline:
                    gcs.kill()
            gcs.wait(timeout=30)
        finally:
            for p in vehicles:
                if p.poll() is None:
                    p.terminate()
            for p in vehicles:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            for log in logs:
                log.close()
        counts = [dict(lane.counts) for lane in proxy.lanes]
    output = "".join(lines)
    if not report_path.exists():
        raise RuntimeError(f"the GCS wrote no report (exit {gcs.returncode}):\n{output}")
    report = json.loads(report_path.read_text())
    report["_exit"], report["_output"], report["_proxy_counts"] = gcs.returncode, output, counts
    return report
