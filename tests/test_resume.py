"""`gcs run --attach --resume`: a GCS killed (kill -9) mid-formation, its fleet taken back from
the failsafe it flew meanwhile, and the mission flown on from the mission time it had reached
(gcs/run_state.py, gcs/resume.py). The refusals: no --attach, another mission, a finished run,
no state."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

from gcs.__main__ import main as gcs_main
from gcs.launcher import start_fleet
from gcs.mission.generated import grid_mission
from gcs.mission.loader import load_mission
from gcs.run_state import STATE_FILE, RunStateWriter
from mavproto.modes import FlightMode, mode_codec

SPEEDUP = 5.0
KILL_AT_MISSION_S = 12.0
DURATION_S = 40.0


def resume_mission(tmp_path, name: str = "resume", duration_s: float = DURATION_S):
    """grid_mission(3) with a 3 m take-off and no link-loss action: orphaned, the vehicles hold
    where they are (PX4's offboard-loss rule). With `return` they would be home and landed before
    a resumed GCS on a loaded machine is up at 5x (about 28 simulated s = 6 wall s), and a landed
    vehicle stays out."""
    data = grid_mission(3, duration_s=duration_s, seed=3, name=name)
    data["takeoff_alt_m"] = 3.0
    for wp in data["leader"]["waypoints"]:
        wp["ned_m"][2] = -3.0
    data["failsafe"] = {"link_loss": "none"}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def gcs_argv(path, base: int, *extra: str, clock: str = "lockstep") -> list[str]:
    return [sys.executable, "-m", "gcs", "run", str(path), "--attach", "--headless", "--clock", clock] + [
        "--speedup",
        f"{SPEEDUP:g}",
        "--base-port",
        str(base),
        *extra,
    ]


def watch_until_all_hold(ports: list[int], deadline_wall_s: float) -> dict[int, list[FlightMode]]:
    """Listen where the dead GCS listened until every vehicle's heartbeat says HOLD: per sysid,
    the modes it named, in order (then the port is left for the resumed GCS)."""
    links = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=200) for p in ports]
    modes: dict[int, list[FlightMode]] = {}
    try:
        while time.monotonic() < deadline_wall_s:
            for link in links:
                while (msg := link.recv_match(type="HEARTBEAT", blocking=False)) is not None:
                    if msg.type == mavutil.mavlink.MAV_TYPE_GCS:
                        continue
                    mode = mode_codec(msg.autopilot, msg.type).mode_from_custom_mode(msg.custom_mode)
                    seen = modes.setdefault(msg.get_srcSystem(), [])
                    if not seen or seen[-1] is not mode:
                        seen.append(mode)
            if len(modes) == len(ports) and all(m[-1] is FlightMode.HOLD for m in modes.values()):
                return modes
            time.sleep(0.02)
        return modes
    finally:
        for link in links:
            link.close()


def refusal(capsys, *argv: str) -> str:
    """Run `gcs run ...` in process; it must refuse (exit 2) before anything flies."""
    assert gcs_main(["run", *argv, "--headless"]) == 2
    return capsys.readouterr().err


def test_resume_is_refused_clearly_without_attach_state_or_the_same_mission(tmp_path, capsys):
    path = resume_mission(tmp_path)
    run_dir = tmp_path / "run"
    err = refusal(capsys, str(path), "--resume", str(run_dir))
    assert "cannot resume" in err and "--attach" in err, err
    err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir))
    assert "no such file" in err and STATE_FILE in err, err
    # A state written by a run of another mission (same name, other content), then a finished run.
    (tmp_path / "other").mkdir()
    other = load_mission(resume_mission(tmp_path / "other", duration_s=35.0))
    RunStateWriter(run_dir, other, "lockstep").write("formation", 30.0, 12.0, {})
    err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir))
    assert "with another content" in err and "same mission file" in err, err
    mission = load_mission(path)
    RunStateWriter(run_dir, mission, "lockstep").write("takeoff", 9.0, None, {})
    err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir))
    assert "before its formation started" in err, err
    RunStateWriter(run_dir, mission, "lockstep").write("formation", 50.0, 40.0, {}, ended="completed")
    err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir))
    assert "the run has ended (completed)" in err, err
    RunStateWriter(run_dir, mission, "wall").write("formation", 30.0, 12.0, {})
    err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir))
    assert "--clock wall" in err, err


@pytest.mark.faults
@pytest.mark.integration
@pytest.mark.parametrize("clock", ["lockstep", "wall"])
def test_a_killed_gcs_is_resumed_where_its_mission_stood_and_the_fleet_finishes_and_lands(
    tmp_path, capsys, clock
):
    # Lockstep: the new GCS's clock master takes over vehicles running on alone (after 3 s
    # without their master); wall: vehicles that never had one.
    path = resume_mission(tmp_path)
    mission = load_mission(path)
    base = free_udp_ports(3)
    run_dir = tmp_path / "run"
    state_path = run_dir / STATE_FILE
    fleet = start_fleet(mission, base, SPEEDUP, tmp_path / "fleet", lockstep=clock == "lockstep")
    gcs = None
    try:
        gcs = subprocess.Popen(
            gcs_argv(path, base, "--log-dir", str(run_dir), clock=clock),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 60.0
        saved = None
        while time.monotonic() < deadline and gcs.poll() is None:
            if state_path.exists():
                saved = json.loads(state_path.read_text())
                if (saved["mission_time_s"] or 0.0) >= KILL_AT_MISSION_S:
                    break
            time.sleep(0.05)
        assert saved is not None and saved["mission_time_s"] >= KILL_AT_MISSION_S, saved
        gcs.send_signal(signal.SIGKILL)
        gcs.wait(timeout=10)
        saved = json.loads(state_path.read_text())  # the last state the dead GCS wrote
        # Orphaned, the vehicles leave OFFBOARD and hold by themselves (offboard loss).
        seen = watch_until_all_hold([base + k for k in range(3)], time.monotonic() + 10.0)
        assert sorted(seen) == [1, 2, 3] and all(m[-1] is FlightMode.HOLD for m in seen.values()), seen

        report_path = tmp_path / "report.json"
        resumed = subprocess.run(
            gcs_argv(path, base, "--resume", str(run_dir), "--report", str(report_path), clock=clock),
            capture_output=True,
            text=True,
            timeout=120,
        )
        out = resumed.stdout + resumed.stderr
        assert resumed.returncode == 0, out
        report = json.loads(report_path.read_text())
        # From where the mission stood, not from t = 0, to its end, without a take-off.
        assert report["mission_time_start_s"] == pytest.approx(saved["mission_time_s"]), out
        assert report["resumed"]["mission_time_s"] == pytest.approx(saved["mission_time_s"])
        assert report["sim_duration_s"] == pytest.approx(DURATION_S)
        assert "takeoff" not in report["phases"] and "resume" in report["phases"], report["phases"]
        assert report["vehicles_lost"] == [], out
        assert report["ok"] and report["metrics"]["criteria"], out
        assert all(c["held"] for c in report["metrics"]["criteria"].values()), report["metrics"]["criteria"]
        assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
        # The run is over now: a second resume is refused.
        err = refusal(capsys, str(path), "--attach", "--resume", str(run_dir), "--clock", clock)
        assert "the run has ended (completed)" in err, err
    finally:
        if gcs is not None and gcs.poll() is None:
            gcs.kill()
            gcs.wait()
        fleet.stop()
    assert not vehicle_processes_streaming_to(base, 3)
