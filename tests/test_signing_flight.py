"""`gcs run` against strangers, end to end as a user runs it: a signed lockstep flight of a
small quad mission completes (every frame each way signed and checked), and an unsigned flight
during which a stranger streams setpoints to one vehicle, another station's heartbeat reaches
the GCS and a spoofed heartbeat claims a vehicle's sysid from a new address: the GCS notices
and warns about all three (log and the report's `warnings`) and the mission is not aborted."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

from gcs.mission.generated import grid_mission

pytestmark = [pytest.mark.integration, pytest.mark.faults]


def _mission(tmp_path: Path, duration_s: float, name: str) -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        yaml.safe_dump(grid_mission(2, duration_s=duration_s, seed=3, name=name), sort_keys=False)
    )
    return path


def _cmd(mission: Path, tmp_path: Path, base: int, *args: str) -> list[str]:
    return [
        sys.executable, "-m", "gcs", "run", str(mission), "--headless", "--base-port", str(base),
        "--report", str(tmp_path / "report.json"), "--log-dir", str(tmp_path / "logs"), *args,
    ]  # fmt: skip


def test_a_signed_gcs_run_flies_a_small_quad_mission_to_the_end(tmp_path):
    key_file = tmp_path / "fleet.key"
    key_file.write_text("a fleet passphrase\n")
    base = free_udp_ports(2)
    mission = _mission(tmp_path, 10.0, "signed")
    run = subprocess.run(
        _cmd(mission, tmp_path, base, "--signing-key-file", str(key_file)),
        capture_output=True,
        text=True,
        timeout=300,
    )
    output = run.stdout + run.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["error"] is None, output
    assert report["sim_duration_s"] == pytest.approx(10.0)
    assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
    assert report["warnings"] == [], report["warnings"]
    assert run.returncode == 0, output
    assert vehicle_processes_streaming_to(base, 2) == []


def _vehicle_address(log: Path, timeout_s: float = 20.0) -> tuple[str, int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = (
            re.search(r"^sitl: sysid \d+ .* on ([\d.]+):(\d+) ->", log.read_text(), re.M)
            if log.exists()
            else None
        )
        if m:
            return m.group(1), int(m.group(2))
        time.sleep(0.1)
    raise AssertionError(f"no address in {log}")


def test_a_strangers_setpoints_and_heartbeats_are_noticed_and_do_not_abort_the_mission(tmp_path):
    base = free_udp_ports(2)
    mission = _mission(tmp_path, 16.0, "strangers")
    gcs = subprocess.Popen(
        _cmd(mission, tmp_path, base, "--speedup", "4"),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    for line in gcs.stdout:
        lines.append(line)
        if "phase: formation" in line:
            break
    host, port = _vehicle_address(tmp_path / "logs" / "uav1.log")
    stranger = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=254, source_component=190)
    spoofer = mavutil.mavlink_connection(f"udpout:127.0.0.1:{base}", source_system=1, source_component=1)
    station = mavutil.mavlink_connection(f"udpout:127.0.0.1:{base}", source_system=253, source_component=190)
    rest: list[str] = []
    reader = threading.Thread(target=lambda: rest.extend(gcs.stdout), daemon=True)
    reader.start()
    try:
        spoofer.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_QUADROTOR, mavutil.mavlink.MAV_AUTOPILOT_PX4, 0, 0, 4
        )
        station.mav.heartbeat_send(
            mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4
        )
        for _ in range(
            100
        ):  # 2 s (8 s simulated) of a stranger's position setpoints at 50 Hz: 6 m up, 3 m aside
            stranger.mav.set_position_target_local_ned_send(0, 1, 1, 1, 0b110111111000, 0, 3, -6, *[0] * 8)
            time.sleep(0.02)
    finally:
        for c in (stranger, spoofer, station):
            c.close()
    gcs.wait(timeout=300)
    reader.join(timeout=10)
    output = "".join(lines + rest)
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["error"] is None, output  # not aborted
    assert report["sim_duration_s"] == pytest.approx(16.0)
    warnings = "\n".join(report["warnings"])
    assert "uav1: the vehicle is tracking setpoints this GCS did not send" in warnings, output
    assert "uav2" not in warnings  # only the vehicle the stranger commanded
    assert "uav1: a second address claims sysid 1" in warnings, output
    assert "another ground station (sysid 253" in warnings, output
    assert "WARNING uav1: the vehicle is tracking setpoints" in output
    assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
    assert vehicle_processes_streaming_to(base, 2) == []
