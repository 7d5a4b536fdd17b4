"""End to end over UDP loopback: three SITL processes and the GCS fly Liao 2014's whole mission.

`python -m gcs run MISSION --headless --report FILE`, exactly as a user runs it: on the lockstep
clock, as fast as the machine allows (the outcome does not depend on how fast that is); the
assertions are the issue's: all four shapes, steady-state inter-vehicle distance error, minimum
separation, the virtual leader's path, and everyone landed.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

pytestmark = pytest.mark.integration
SHAPES = ["alongside", "extended_triangle", "tandem", "triangle"]


def fly(mission: str | Path, tmp_path) -> dict:
    base = free_udp_ports(3)
    report_path = tmp_path / "report.json"
    cmd = [
        sys.executable,
        "-m",
        "gcs",
        "run",
        str(mission) if isinstance(mission, Path) else f"mission_files/{mission}",
        "--headless",
        "--base-port",
        str(base),
        "--report",
        str(report_path),
        "--log-dir",
        str(tmp_path / "logs"),
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=400)
    assert report_path.exists(), run.stdout + run.stderr
    report = json.loads(report_path.read_text())
    report["_exit"] = run.returncode
    assert vehicle_processes_streaming_to(base, 3) == [], "the GCS left vehicle processes behind"
    report["_output"] = run.stdout + run.stderr
    return report


def assert_flew_the_whole_mission(report: dict) -> dict:
    assert report["error"] is None, report["_output"]
    m = report["metrics"]
    assert report["sim_duration_s"] == pytest.approx(400.0)
    assert m["truth_source"] == "SIM_STATE"  # metrics on the simulator's truth, not on estimates
    assert m["shapes_reached"] == SHAPES
    assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
    assert m["collisions"] == 0
    # Lockstep: every vehicle and the planner ran on one simulated clock, nothing was lost or
    # late, so the run repeats exactly (tests/test_lockstep.py checks that it does).
    assert report["clock"]["mode"] == "lockstep" and report["clock"]["deterministic"], report["clock"]
    return m


def test_liao2014_reconfiguration_over_mavlink(tmp_path):
    report = fly("liao2014_reconfiguration.yaml", tmp_path)
    m = assert_flew_the_whole_mission(report)
    for shape, entry in m["steady_state_by_formation"].items():
        assert entry["distance_error_max_m"] < 0.5, shape
    assert m["steady_distance_error_max_m"] < 0.5
    assert m["min_separation_m"] >= 3.5
    assert m["waypoint_miss_max_m"] < 1.0  # uav2, on the leader's slot, reaches every waypoint
    assert m["leader_path_deviation_max_m"] < 5.5  # measured 4.6 m: the turn at 130-150 s
    assert m["max_speed_fleet_mps"] < 5.5  # Table I cruise speed, plus tracking overshoot
    assert report["ok"] and report["_exit"] == 0


def _tlog_types(path: Path) -> set[str]:
    log = mavutil.mavlink_connection(str(path))
    types = set()
    while (msg := log.recv_match(blocking=False)) is not None:
        types.add(msg.get_type())
    return types


def test_liao2014_flight_test_with_gps_noise_and_wind_on_a_mixed_px4_ardupilot_fleet(tmp_path):
    # The same GCS code flies PX4 and ArduCopter vehicles side by side (uav1, uav3: ArduPilot).
    data = yaml.safe_load(Path("mission_files/liao2014_flight_test.yaml").read_text())
    for v in data["vehicles"]:
        if v["id"] in ("uav1", "uav3"):
            v["dialect"] = "ardupilot"
    mission = tmp_path / "mixed_flight_test.yaml"
    mission.write_text(yaml.safe_dump(data))
    report = fly(mission, tmp_path)
    # Every vehicle and the GCS kept a telemetry log that pymavlink reads.
    logs = tmp_path / "logs"
    gcs_types = _tlog_types(logs / "gcs.tlog")
    assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "COMMAND_ACK"} <= gcs_types
    for vid in ("uav1", "uav2", "uav3"):
        (tlog,) = (logs / vid).glob("*.tlog")
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "SET_POSITION_TARGET_LOCAL_NED"} <= _tlog_types(tlog)
    m = assert_flew_the_whole_mission(report)
    # The paper's flight-test figures: 2.5 m horizontal, 3 m vertical steady-state error.
    assert m["steady_horizontal_distance_error_max_m"] < 2.5
    assert m["steady_vertical_distance_error_max_m"] < 3.0
    assert m["min_separation_m"] >= 3.0
    assert m["waypoint_miss_max_m"] < 2.0
    assert m["leader_path_deviation_max_m"] < 6.0
    # Noise is real: the errors are clearly above the noise-free run's.
    assert m["steady_vertical_distance_error_max_m"] > 0.3
    assert report["ok"] and report["_exit"] == 0
