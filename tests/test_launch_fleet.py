"""scripts/launch_fleet.sh + `gcs run --attach` with the dashboard, as a user drives them."""

import json
import os
import re
import subprocess
import sys
import time
import urllib.request

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to

pytestmark = pytest.mark.integration


def short_mission(tmp_path) -> str:
    """The Liao mission cut to its first 85 s (triangle, first leg): enough to fly a formation."""
    data = yaml.safe_load(open("mission_files/liao2014_reconfiguration.yaml"))
    data["name"] = "liao2014_first_leg"
    data["duration_s"] = 85.0
    data["events"] = [e for e in data["events"] if e["t_s"] <= 85.0]
    path = tmp_path / "first_leg.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_launch_fleet_then_attach_with_the_dashboard(tmp_path):
    mission = short_mission(tmp_path)
    base = free_udp_ports(3)
    env = dict(os.environ, FLEET_DIR=str(tmp_path / "fleet"))
    started = subprocess.run(
        ["scripts/launch_fleet.sh", mission, "--speedup", "10", "--base-port", str(base)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert started.returncode == 0, started.stderr
    for k, name in enumerate(("uav1", "uav2", "uav3")):
        assert f"{name}: sysid {k + 1}" in started.stdout and f"udp 127.0.0.1:{base + k}" in started.stdout
    try:
        dash_port = free_udp_ports(1)  # a free TCP port in practice too
        report_path = tmp_path / "r.json"
        gcs = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gcs",
                "run",
                mission,
                "--attach",
                "--speedup",
                "10",
                "--base-port",
                str(base),
                "--dashboard-port",
                str(dash_port),
                "--report",
                str(report_path),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        url = None
        lines = []
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = gcs.stdout.readline()
            lines.append(line)
            found = re.search(r"dashboard at (http://127\.0\.0\.1:\d+)", line)
            if found:
                url = found.group(1)
        assert url is not None, "".join(lines)
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        out, _ = gcs.communicate(timeout=300)
        assert gcs.returncode == 0, "".join(lines) + out
    finally:
        stopped = subprocess.run(
            ["scripts/launch_fleet.sh", "--stop"], capture_output=True, text=True, env=env
        )
    assert stopped.stdout.count("stopped") == 3
    assert vehicle_processes_streaming_to(base, 3) == []  # really gone, not just signalled
    report = json.loads(report_path.read_text())
    assert report["ok"] and report["metrics"]["shapes_reached"] == ["triangle"]
    assert report["metrics"]["min_separation_m"] > 3.5


def test_vehicles_die_with_the_ground_station_that_started_them(tmp_path):
    base = free_udp_ports(3)
    gcs = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs",
            "run",
            short_mission(tmp_path),
            "--headless",
            "--speedup",
            "5",
            "--base-port",
            str(base),
            "--log-dir",
            str(tmp_path / "logs"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    for line in gcs.stdout:
        if "phase: formation" in line:
            break
    assert len(vehicle_processes_streaming_to(base, 3)) == 3
    gcs.kill()  # not even a chance to clean up
    gcs.wait()
    deadline = time.monotonic() + 10
    while vehicle_processes_streaming_to(base, 3) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert vehicle_processes_streaming_to(base, 3) == []


def test_a_wall_clock_fleet_launched_by_hand_flies_with_attach_and_says_it_does_not_repeat(tmp_path):
    # The wall clock, for tools that cannot take part in lockstep: launch_fleet.sh --clock wall,
    # then `gcs run --attach --clock wall` at the same speed-up.
    mission = short_mission(tmp_path)
    base = free_udp_ports(3)
    env = dict(os.environ, FLEET_DIR=str(tmp_path / "fleet"))
    started = subprocess.run(
        ["scripts/launch_fleet.sh", mission, "--clock", "wall", "--speedup", "5", "--base-port", str(base)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert started.returncode == 0, started.stderr
    assert "lockstep" not in started.stdout
    report_path = tmp_path / "wall.json"
    try:
        run = subprocess.run(
            [sys.executable, "-m", "gcs", "run", mission, "--attach", "--clock", "wall", "--speedup", "5",
             "--headless", "--base-port", str(base), "--report", str(report_path)],
            capture_output=True,
            text=True,
            timeout=300,
        )  # fmt: skip
    finally:
        subprocess.run(["scripts/launch_fleet.sh", "--stop"], capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stdout + run.stderr
    report = json.loads(report_path.read_text())
    assert report["ok"] and report["metrics"]["shapes_reached"] == ["triangle"]
    clock = report["clock"]
    assert clock["mode"] == "wall" and clock["speedup"] == 5.0 and not clock["deterministic"]
    assert "use --clock lockstep" in clock["note"]
    assert vehicle_processes_streaming_to(base, 3) == []


def test_run_refuses_to_start_a_fleet_on_ports_another_fleet_uses(tmp_path):
    base = free_udp_ports(3)
    stale = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl",
            "--ephemeral",
            "--sysid",
            "1",
            "--speedup",
            "5",
            "--out",
            f"127.0.0.1:{base}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(2.0)  # let it boot and talk
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "gcs",
                "run",
                short_mission(tmp_path),
                "--headless",
                "--base-port",
                str(base),
                "--log-dir",
                str(tmp_path / "logs"),
            ],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        stale.terminate()
        stale.wait(timeout=10)
    assert r.returncode == 2
    assert "already talking" in r.stdout and "--attach" in r.stdout
    assert vehicle_processes_streaming_to(base, 3) == []
    assert not (tmp_path / "logs").exists()


def test_run_refuses_a_lockstep_fleet_left_waiting_on_its_clock_ports(tmp_path):
    # A lockstep vehicle left from an earlier session sends no MAVLink while it waits for a
    # master, only its hello on the clock port: that is enough to refuse to start another fleet.
    base = free_udp_ports(3)
    stale = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl",
            "--ephemeral",
            "--sysid",
            "2",
            "--lockstep",
            "--out",
            f"127.0.0.1:{base + 1}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        time.sleep(2.0)
        r = subprocess.run(
            [sys.executable, "-m", "gcs", "run", short_mission(tmp_path), "--headless",
             "--base-port", str(base), "--log-dir", str(tmp_path / "logs")],
            capture_output=True,
            text=True,
            timeout=60,
        )  # fmt: skip
    finally:
        stale.terminate()
        stale.wait(timeout=10)
    assert r.returncode == 2
    assert "already talking" in r.stdout and "uav2" in r.stdout
