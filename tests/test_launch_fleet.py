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


def six_dof_pair_mission(tmp_path, **changes) -> str:
    """Zhao's heading step flown by two 6-DOF Aerosondes of the ArduPilot dialect, airborne at 100
    m: the case scaled from 15 m/s to their 39 m/s cruise (lengths x 2.6) with the NDI plane's
    measured time constants (tests/test_fixed_wing_fleets.py::six_dof_pair)."""
    from test_fixed_wing_fleets import six_dof_pair

    data = six_dof_pair(dialect="ardupilot", **changes)
    path = tmp_path / "six_dof_pair.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def test_launch_fleet_starts_a_mission_of_planes_in_flight_and_attach_flies_them(tmp_path):
    # What gcs run would start: the mission's plane_model and the airborne start (sitl_argv).
    mission = six_dof_pair_mission(tmp_path, duration_s=20.0)
    base = free_udp_ports(2)
    env = dict(os.environ, FLEET_DIR=str(tmp_path / "fleet"))
    started = subprocess.run(
        ["scripts/launch_fleet.sh", mission, "--base-port", str(base)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert started.returncode == 0, started.stderr
    for name in ("lead", "wing"):
        log = (tmp_path / "fleet" / f"{name}.log").read_text()
        assert "plane ardupilot 6dof airborne at 100 m lockstep" in log, log
    report_path = tmp_path / "planes.json"
    try:
        run = subprocess.run(
            [sys.executable, "-m", "gcs", "run", mission, "--attach", "--headless", "--base-port", str(base),
             "--report", str(report_path)],
            capture_output=True,
            text=True,
            timeout=300,
        )  # fmt: skip
    finally:
        stopped = subprocess.run(
            ["scripts/launch_fleet.sh", "--stop"], capture_output=True, text=True, env=env
        )
    assert stopped.stdout.count("stopped") == 2
    assert vehicle_processes_streaming_to(base, 2) == []
    assert run.returncode in (0, 1), run.stdout + run.stderr  # the run itself did not fail
    report = json.loads(report_path.read_text())
    assert report["error"] is None and report["clock"]["deterministic"]
    start = report["plane_start"]
    assert start["mode"] == "airborne" and start["formation_after_boot_s"] == 10.0
    assert start["handed_back_to_rtl"] == ["lead", "wing"]  # ArduPlane: RTL, not a landing
    assert [v["mode"] for v in report["vehicles"]] == ["RTL", "RTL"] and all(
        v["armed"] for v in report["vehicles"]
    )
    # Booted at 100 m, 39 m/s north (the Aerosonde's cruise): 390 m on at t = 0.
    for vid, spawn in (("lead", (0.0, 0.0)), ("wing", (-39.0, -39.0))):
        p, v = start["at_t0"][vid]["position_ned_m"], start["at_t0"][vid]["velocity_ned_mps"]
        assert p == pytest.approx([spawn[0] + 390.0, spawn[1], -100.0], abs=0.05)
        assert v == pytest.approx([39.0, 0.0, 0.0], abs=0.01)
