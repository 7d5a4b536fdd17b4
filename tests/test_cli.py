"""The command lines a user types: validate, schema, fleet-commands, and run on a broken file."""

import json
import subprocess
import sys
import time


def gcs(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "gcs", *args], capture_output=True, text=True, timeout=timeout
    )


def test_validate_good_files():
    for name in ("liao2014_reconfiguration.yaml", "liao2014_flight_test.yaml"):
        r = gcs("validate", f"mission_files/{name}")
        assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


BROKEN = """\
name: broken
origin: {lat_deg: 91, lon_deg: 0, alt_m: 0}
duration_s: -5
vehicles:
  - {id: uav1, type: quad, spawn_ned_m: [0, 0, 0]}
  - {id: uav2, type: quad, spawn_ned_m: [0, 0]}
formations:
  line: {slots_m: {uav1: [0, 0, 0], uav9: [5, 0, 0]}}
leader: {type: virtual, slot_of: uav1, waypoints: [{t_s: 0, ned_m: [0, 0, -5]}], yaw: [{t_s: 0, yaw_rad: 0}]}
planner: {type: potential_field, k_f: 0.1}
events: [{type: formation, t_s: 0, formation: circle}]
"""


def test_run_refuses_a_broken_file_listing_every_problem_and_flies_nothing(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text(BROKEN)
    start = time.monotonic()
    r = gcs("run", str(path), "--headless", "--log-dir", str(tmp_path / "logs"))
    assert r.returncode == 2
    assert time.monotonic() - start < 30
    for field in ("origin.lat_deg", "duration_s", "vehicles.1.spawn_ned_m", "planner.k_f"):
        assert field in r.stderr, (field, r.stderr)
    assert "nothing flies" in r.stderr
    assert not (tmp_path / "logs").exists()  # no vehicle was started
    v = gcs("validate", str(path))
    assert v.returncode == 1 and "origin.lat_deg" in v.stderr


def test_schema_is_json_for_editors():
    r = gcs("schema")
    schema = json.loads(r.stdout)
    assert "vehicles" in schema["properties"] and "planner" in schema["properties"]


def test_fleet_commands_match_the_port_layout():
    r = gcs(
        "fleet-commands", "mission_files/liao2014_flight_test.yaml", "--speedup", "5", "--base-port", "15000"
    )
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 3
    for k, line in enumerate(lines):
        assert f"--sysid {k + 1}" in line and f"--out 127.0.0.1:{15000 + k}" in line
        assert "--speedup 5" in line and "--gps-noise 1,3,0.1" in line and "--wind-ned=-2.828,2.828,0" in line


def test_clock_and_speedup_values_that_make_no_sense_are_refused_with_the_accepted_ones(tmp_path):
    mission = "mission_files/liao2014_reconfiguration.yaml"
    cases = [
        (["--clock", "fast"], "invalid choice: 'fast' (choose from 'lockstep', 'wall')"),
        (["--speedup", "0"], "'0': give a number > 0 or 'max'"),
        (["--speedup", "-3"], "'-3': give a number > 0 or 'max'"),
        (["--speedup", "nan"], "'nan': give a number > 0 or 'max'"),
        (["--speedup", "inf"], "'inf': give a number > 0 or 'max'"),
        (["--speedup", "quick"], "'quick': give a number > 0 or 'max'"),
        (["--clock", "wall", "--speedup", "max"], "--speedup max needs --clock lockstep"),
        (["--vehicles-per-process", "0"], "'0': give a whole number >= 1 or 'auto'"),
    ]
    for args, message in cases:
        r = gcs("run", mission, "--headless", "--log-dir", str(tmp_path / "logs"), *args)
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
    assert not (tmp_path / "logs").exists()  # nothing was started


def test_fleet_commands_in_lockstep_point_every_vehicle_at_its_clock_port():
    r = gcs("fleet-commands", "mission_files/liao2014_reconfiguration.yaml", "--base-port", "15000")
    lines = r.stdout.strip().splitlines()
    assert r.returncode == 0 and len(lines) == 3
    for k, line in enumerate(lines):
        assert f"--out 127.0.0.1:{15000 + k}" in line and f"--lockstep 127.0.0.1:{16000 + k}" in line
    wall = gcs("fleet-commands", "mission_files/liao2014_reconfiguration.yaml", "--clock", "wall")
    assert "--lockstep" not in wall.stdout


def test_a_vehicle_refuses_a_lockstep_master_it_cannot_read():
    r = subprocess.run(
        [sys.executable, "-m", "sitl", "--sysid", "1", "--ephemeral", "--lockstep", "nowhere"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2 and "--lockstep: endpoint 'nowhere' must look like HOST:PORT" in r.stderr
