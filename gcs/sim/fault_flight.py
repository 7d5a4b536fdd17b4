"""Fly a mission over MAVLink through the lossy proxy (gcs/sim/lossy_proxy.py), as a user would
with a fleet launched by hand: the vehicles started with `gcs.launcher.sitl_argv` (sending to
the proxy), then `python -m gcs run MISSION --attach --clock wall` on the GCS's ports (or a
GCS killed mid-formation and a second one resuming the run). Used by tests/test_faults.py and
benchmarks/bench_faults.py."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from pymavlink import mavutil

from gcs.launcher import sitl_argv
from gcs.mission.loader import parse_mission
from gcs.run_state import STATE_FILE
from gcs.sim.lossy_proxy import LossyProxy
from gcs.sim.ports import free_udp_ports
from mavproto.modes import mode_codec

OnLine = Callable[[str, LossyProxy, list[subprocess.Popen]], None]


@dataclass
class _Fleet:
    """Vehicles started by hand behind the proxy, and the GCS command that attaches to them."""

    proxy: LossyProxy
    vehicles: list[subprocess.Popen]
    gcs_base: int
    path: Path
    speedup: float
    signing_key_file: Path | None
    counts: list[dict] = field(default_factory=list)
    current_gcs: subprocess.Popen | None = None  # the GCS running now

    def gcs_argv(self, *extra: str) -> list[str]:
        cmd = [
            sys.executable, "-m", "gcs", "run", str(self.path), "--attach", "--clock", "wall",
            "--speedup", f"{self.speedup:g}", "--headless", "--base-port", str(self.gcs_base), *extra,
        ]  # fmt: skip
        if self.signing_key_file is not None:
            cmd += ["--signing-key-file", str(self.signing_key_file)]
        return cmd

    def run_gcs(self, cmd: list[str], lines: list[str], on_line: OnLine | None, deadline: float) -> int:
        """Run one GCS to its exit, its output into `lines`; killed past `deadline` (monotonic)."""
        gcs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.current_gcs = gcs
        assert gcs.stdout is not None
        for line in gcs.stdout:
            lines.append(line)
            if on_line is not None:
                on_line(line, self.proxy, self.vehicles)
            if time.monotonic() > deadline:
                gcs.kill()
        return gcs.wait(timeout=30)


@contextmanager
def _fleet_through_proxy(
    data: dict, workdir: Path, loss: float, delay_s: float, seed: int, speedup: float, signing_key_file
) -> Iterator[_Fleet]:
    text = yaml.safe_dump(data, sort_keys=False)
    path = workdir / f"{data['name']}.yaml"
    path.write_text(text)
    mission = parse_mission(text)
    n = len(mission.vehicles)
    gcs_base = free_udp_ports(n)
    vehicle_base = free_udp_ports(n)
    while abs(vehicle_base - gcs_base) < n:
        vehicle_base = free_udp_ports(n)
    logs: list = []
    vehicles: list[subprocess.Popen] = []
    with LossyProxy(vehicle_base, gcs_base, n, loss, delay_s, seed) as proxy:
        fleet = _Fleet(proxy, vehicles, gcs_base, path, speedup, signing_key_file)
        try:
            for k in range(n):
                log = tempfile.TemporaryFile(mode="w+")
                logs.append(log)
                argv = sitl_argv(mission, k, vehicle_base, speedup, signing_key_file=signing_key_file)
                vehicles.append(subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT))
            yield fleet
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
            fleet.counts = [dict(lane.counts) for lane in proxy.lanes]


def _read_report(report_path: Path, exit_code: int, output: str, counts: list[dict]) -> dict:
    if not report_path.exists():
        raise RuntimeError(f"the GCS wrote no report (exit {exit_code}):\n{output}")
    report = json.loads(report_path.read_text())
    report["_exit"], report["_output"], report["_proxy_counts"] = exit_code, output, counts
    return report


def fly_through_proxy(
    data: dict,
    workdir: Path,
    loss: float = 0.0,
    delay_s: float = 0.0,
    seed: int = 0,
    speedup: float = 1.0,
    on_line: OnLine | None = None,
    timeout_s: float = 300.0,
    signing_key_file: Path | None = None,
) -> dict:
    """The GCS's report, with its output under _output and its exit code under _exit;
    `on_line(line, proxy, vehicles)` sees each line the GCS prints (to cut a link, kill a
    vehicle at a phase). `signing_key_file`: vehicles and GCS sign with that key."""
    report_path = workdir / f"{data['name']}-report.json"
    lines: list[str] = []
    with _fleet_through_proxy(data, workdir, loss, delay_s, seed, speedup, signing_key_file) as fleet:
        cmd = fleet.gcs_argv("--report", str(report_path), "--log-dir", str(workdir / "logs"))
        code = fleet.run_gcs(cmd, lines, on_line, time.monotonic() + timeout_s)
    return _read_report(report_path, code, "".join(lines), fleet.counts)


def fly_killed_and_resumed(
    data: dict,
    workdir: Path,
    kill_at_mission_s: float,
    orphan_s: float,
    loss: float = 0.0,
    delay_s: float = 0.0,
    seed: int = 0,
    speedup: float = 1.0,
    timeout_s: float = 300.0,
) -> dict:
    """A GCS killed (SIGKILL) once its run state (gcs/run_state.py) says the mission reached
    `kill_at_mission_s`; its fleet orphaned for `orphan_s` wall seconds (the modes each vehicle's
    heartbeat named meanwhile, heard on the dead GCS's ports, go under _orphan_modes), then
    `gcs run --attach --resume RUN_DIR` takes it over. The resumed GCS's report, with
    _killed_state (the state the dead GCS last wrote) and both GCSs' output under _output."""
    run_dir = workdir / "run"
    state_path = run_dir / STATE_FILE
    report_path = workdir / f"{data['name']}-report.json"
    lines: list[str] = []
    killed: dict = {}
    with _fleet_through_proxy(data, workdir, loss, delay_s, seed, speedup, None) as fleet:
        deadline = time.monotonic() + timeout_s
        stop = threading.Event()

        def killer() -> None:
            while not stop.is_set() and time.monotonic() < deadline:
                try:
                    saved = json.loads(state_path.read_text())
                except (OSError, ValueError):
                    saved = None  # not written yet, or caught mid-write
                gcs = fleet.current_gcs
                if gcs is not None and saved and (saved.get("mission_time_s") or 0.0) >= kill_at_mission_s:
                    gcs.send_signal(signal.SIGKILL)
                    killed["at_wall"] = time.monotonic()
                    return
                time.sleep(0.05)

        watcher = threading.Thread(target=killer, daemon=True)
        watcher.start()
        first = fleet.run_gcs(fleet.gcs_argv("--log-dir", str(run_dir)), lines, None, deadline)
        stop.set()
        watcher.join()
        if "at_wall" not in killed:
            raise RuntimeError(f"the GCS ended (exit {first}) before it was killed:\n{''.join(lines)}")
        lines.append(f"--- GCS killed (SIGKILL, exit {first}) ---\n")
        state = json.loads(state_path.read_text())
        orphan_modes = _listen_for_modes(fleet.gcs_base, len(fleet.vehicles), orphan_s)
        lines.append("--- gcs run --attach --resume ---\n")
        cmd = fleet.gcs_argv("--resume", str(run_dir), "--report", str(report_path))
        code = fleet.run_gcs(cmd, lines, None, deadline)
    report = _read_report(report_path, code, "".join(lines), fleet.counts)
    report["_killed_state"], report["_orphan_modes"] = state, orphan_modes
    return report


def _listen_for_modes(gcs_base: int, n: int, seconds: float) -> dict[str, list[str]]:
    """Per vehicle (uav1...), the modes its heartbeats named, in order, on the GCS's ports."""
    ports = [gcs_base + k for k in range(n)]
    links = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=200) for p in ports]
    modes: dict[str, list[str]] = {}
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            for link in links:
                while (msg := link.recv_match(type="HEARTBEAT", blocking=False)) is not None:
                    if msg.type == mavutil.mavlink.MAV_TYPE_GCS:
                        continue
                    codec = mode_codec(msg.autopilot, msg.type)
                    armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    name = codec.name(msg.custom_mode) + ("" if armed else " (disarmed)")
                    seen = modes.setdefault(f"uav{msg.get_srcSystem()}", [])
                    if not seen or seen[-1] != name:
                        seen.append(name)
            time.sleep(0.02)
    finally:
        for link in links:
            link.close()
    return modes
