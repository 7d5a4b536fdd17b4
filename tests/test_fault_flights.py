"""Per-vehicle faults flown end to end (issue 14), as a user runs them (`python -m gcs run
MISSION --headless`, lockstep unless said): `min_vehicles` of 3 with one vehicle killed lands
the fleet; a stranger's mode change takes one vehicle out of OFFBOARD and the mission's
`vehicle_failsafe` (hold, return) is what it then does; the landing waits for a vehicle whose
link is cut when it begins and comes back, and reports one that never comes back as lost.

What they guard: gcs/degradation.py (min_vehicles, the outcomes), gcs/recovery.py (the
failsafe commanded), gcs/phases.py land_vehicle (the landing retries until its deadline).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

from gcs.mission.generated import grid_mission
from gcs.sim.fault_flight import fly_through_proxy

pytestmark = [pytest.mark.integration, pytest.mark.faults]


def short_grid(name: str, duration_s: float = 10.0) -> dict:
    """grid_mission(3) with a 3 m take-off: the faults, not the formation, are the point."""
    data = grid_mission(3, duration_s=duration_s, seed=3, name=name)
    data["takeoff_alt_m"] = 3.0
    for wp in data["leader"]["waypoints"]:
        wp["ned_m"][2] = -3.0
    return data


def run_with(data: dict, tmp_path: Path, at_line: str, act: Callable[[int, Path], None], *args: str) -> dict:
    """Fly `data` with `gcs run`; when the GCS prints `at_line`, `act(base_port, log_dir)`.
    The report, with the output under _output and the exit code under _exit."""
    path = tmp_path / f"{data['name']}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    base = free_udp_ports(len(data["vehicles"]))
    report_path, log_dir = tmp_path / "report.json", tmp_path / "logs"
    cmd = [
        sys.executable, "-m", "gcs", "run", str(path), "--headless", "--base-port", str(base),
        "--report", str(report_path), "--log-dir", str(log_dir), *args,
    ]  # fmt: skip
    gcs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert gcs.stdout is not None
    lines = []
    for line in gcs.stdout:
        lines.append(line)
        if at_line in line:
            act(base, log_dir)
            break
    out, _ = gcs.communicate(timeout=300)
    output = "".join(lines) + out
    assert report_path.exists(), output
    report = json.loads(report_path.read_text())
    report["_output"], report["_exit"] = output, gcs.returncode
    assert vehicle_processes_streaming_to(base, len(data["vehicles"])) == [], "vehicle processes left behind"
    return report


def kill(k: int) -> Callable[[int, Path], None]:
    def act(base: int, _log_dir: Path) -> None:
        (victim,) = vehicle_processes_streaming_to(base + k, 1)
        os.kill(victim, signal.SIGKILL)

    return act


def vehicle_address(log: Path, timeout_s: float = 20.0) -> tuple[str, int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = log.read_text() if log.exists() else ""
        m = re.search(r"^sitl: sysid \d+ .* on ([\d.]+):(\d+) ->", text, re.M)
        if m:
            return m.group(1), int(m.group(2))
        time.sleep(0.1)
    raise AssertionError(f"no address in {log}")


def strangers_posctl(k: int, after_wall_s: float) -> Callable[[int, Path], None]:
    """A stranger (sysid 254) switches vehicle k to POSCTL, addressed to it (no signing)."""

    def act(_base: int, log_dir: Path) -> None:
        host, port = vehicle_address(log_dir / f"uav{k + 1}.log")
        time.sleep(after_wall_s)
        stranger = mavutil.mavlink_connection(
            f"udpout:{host}:{port}", source_system=254, source_component=190
        )
        try:
            base_mode = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            # Once (loopback loses nothing): a repeat would undo the failsafe the GCS commands.
            stranger.mav.command_long_send(
                k + 1, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0, base_mode, 3, 0, 0, 0, 0, 0
            )
        finally:
            stranger.close()

    return act


def outcomes(report: dict) -> dict[str, dict]:
    return {o["id"]: o for o in report["vehicle_outcomes"]}


def horizontal_m(a: list[float], b: list[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_min_vehicles_3_of_3_and_one_killed_lands_the_fleet_and_says_why(tmp_path):
    data = short_grid("min3", duration_s=30.0)
    data["min_vehicles"] = 3
    report = run_with(data, tmp_path, "phase: formation", kill(1))
    output = report["_output"]
    assert "fewer than min_vehicles = 3: landing the fleet" in (report["error"] or ""), output
    assert report["sim_duration_s"] < 10.0, "the fleet landed instead of flying the 30 s"
    by_id = {v["id"]: v for v in report["vehicles"]}
    for vid in ("uav1", "uav3"):
        assert not by_id[vid]["armed"], f"{vid} landed and disarmed"
        assert outcomes(report)[vid]["ended"] == "landed and disarmed"
    lost = outcomes(report)["uav2"]
    assert lost["ended"].startswith("lost (last heard armed in"), lost
    assert lost["last_mode"] == "OFFBOARD" and lost["last_position_ned_m"] is not None, lost
    assert lost["last_position_ned_m"][2] < -2.0, "last heard in the air"
    errors = [e["error"] for e in report["errors"]]
    assert errors[0].startswith("uav2: no lockstep report"), errors
    assert any("uav2: could not be landed: uav2: its process exited" in e for e in errors), errors
    assert "min_vehicles = 3" in errors[-1], errors
    assert report["_exit"] != 0


@pytest.mark.parametrize("action", ["hold", "return"])
def test_a_vehicle_a_stranger_takes_out_of_offboard_does_what_vehicle_failsafe_says(tmp_path, action):
    # 35 s of formation at 8x; about 12 s in (the leader walks north at 2 m/s from 3.3 s), a
    # stranger switches uav3 to POSCTL. Returns fly at 5 m (failsafe.return_alt_m, our choice:
    # PX4's default 60 m would take most of a minute to climb and come down).
    data = short_grid(f"failsafe_{action}", duration_s=35.0)
    data["vehicle_failsafe"] = action
    data["rejoin"] = False
    data["failsafe"] = {"return_alt_m": 5.0}
    report = run_with(data, tmp_path, "phase: formation", strangers_posctl(2, 2.0), "--speedup", "8")
    output = report["_output"]
    out = outcomes(report)["uav3"]
    assert out["why"].startswith("left offboard control (now POSCTL"), output
    assert out["failsafe"] == action and out["failsafe_result"] == "accepted", out
    assert report["error"] is None and report["sim_duration_s"] == pytest.approx(35.0), output
    uav3 = {v["id"]: v for v in report["vehicles"]}["uav3"]
    left_at = out["last_position_ned_m"]
    at_end = out["at_landing"]  # when the mission ended, 30-odd s later
    if action == "hold":
        assert at_end["mode"] == "AUTO.LOITER", at_end  # PX4's HOLD
        assert horizontal_m(at_end["position_ned_m"], left_at) < 1.0, (at_end, left_at)
        assert abs(at_end["position_ned_m"][2] - left_at[2]) < 0.5
        assert not uav3["armed"], "then landed with the fleet"
    else:
        # RTL: climbs, flies home, lands and disarms by itself before the mission ends (the
        # landing finds it disarmed: it is not in at_landing).
        assert at_end is None, at_end
        texts = uav3["status_texts"]
        assert texts.index("Mode AUTO.RTL") < texts.index("Disarmed (landed)"), texts
        assert not uav3["armed"], uav3
        assert horizontal_m(uav3["position_ned_m"], uav3["home_ned_m"]) < 1.0, uav3
        assert horizontal_m(left_at, uav3["home_ned_m"]) > 3.0, "it had left home: it flew back"
    for vid in ("uav1", "uav2"):
        assert not outcomes(report)[vid]["history"], f"{vid} never left the formation"


def test_the_landing_waits_for_a_vehicle_back_within_its_deadline_and_reports_one_that_never_is(tmp_path):
    # Wall clock at 6x through the proxy (a cut link needs real sockets between GCS and vehicles).
    # When the landing begins, uav2's link is cut for 6 wall s (36 simulated s, past one land
    # try of ~4 wall s, inside phases.LAND_REACH_DEADLINE_S = 60 simulated s) and uav3's for
    # good. failsafe.link_loss: none, so no vehicle lands by itself: uav2 holds until our land
    # command reaches it; uav3 holds until the test ends it.
    data = short_grid("land_cut")
    data["failsafe"] = {"link_loss": "none"}

    def on_line(line, proxy, vehicles) -> None:
        if "phase: landing" in line:
            proxy.cut(1, 6.0)
            proxy.cut(2, 1e6)

    report = fly_through_proxy(data, tmp_path, speedup=6.0, on_line=on_line, timeout_s=200)
    output = report["_output"]
    assert "Traceback" not in output, output
    assert report["error"] is None, output  # the formation was flown; the faults came after
    assert report["sim_duration_s"] == pytest.approx(10.0)
    by_id = {v["id"]: v for v in report["vehicles"]}
    got = outcomes(report)
    assert got["uav1"]["ended"] == "landed and disarmed" and not by_id["uav1"]["armed"]
    back = got["uav2"]
    assert back["ended"] == "landed and disarmed" and not by_id["uav2"]["armed"], (back, output)
    assert back["failsafe"] is None, "lost during the landing: the landing is its action"
    assert "uav2: out of reach; asking it to land again" in output
    gone = got["uav3"]
    assert gone["ended"] == "lost (last heard armed in OFFBOARD)", gone
    assert gone["last_mode"] == "OFFBOARD" and gone["last_position_ned_m"][2] < -2.0, gone
    assert by_id["uav3"]["armed"], "last heard armed in the air"
    errors = report["errors"]
    assert [e["sim_time_s"] for e in errors] == sorted(e["sim_time_s"] for e in errors), "in order"
    texts = [e["error"] for e in errors]
    # Lost as soon as its silence is noticed, or at the deadline (which comes first depends on
    # where the landing was waiting).
    assert texts[0].startswith(("uav3: link lost", "uav3: out of reach during the landing")), texts
    assert texts[-1].startswith("uav3: could not be landed: uav3: MAV_CMD_NAV_LAND failed: no COMMAND_ACK")
    assert texts[-1].startswith("uav3: could not be landed") and len(texts) == 2, texts
    assert errors[-1]["sim_time_s"] > 60.0, "it was asked until the deadline"
    assert "landed and disarmed: uav1, uav2; not landed: uav3" in output
    assert report["not_landed"] == ["uav3"] and not report["ok"], "a vehicle left in the air: not ok"
    assert report["_exit"] == 1, output  # flown, not ok; no crash


def test_a_vehicle_paused_off_the_lockstep_clock_is_taken_back_and_rejoins_the_formation(tmp_path):
    # uav3 is stopped (SIGSTOP) for 4 wall s when the formation begins: the barrier drops it
    # after 3 s (the fleet goes on), then it reports again and is taken back on the clock
    # (gcs/link/lockstep_master.py _readmit), its link is heard, and it rejoins the formation.
    data = short_grid("paused", duration_s=20.0)
    # Hold, not the default land: a land failsafe that gets through before the rejoin would put
    # it down (a landed vehicle stays out), and which comes first depends on the wall clock.
    data["vehicle_failsafe"] = "hold"

    def pause(base: int, _log_dir: Path) -> None:
        (victim,) = vehicle_processes_streaming_to(base + 2, 1)
        os.kill(victim, signal.SIGSTOP)
        time.sleep(4.0)
        os.kill(victim, signal.SIGCONT)

    # At most 2x: the two others must not finish the 20 s formation before uav3 is back (4 wall s;
    # uncapped on a quiet machine they would).
    report = run_with(data, tmp_path, "phase: formation", pause, "--speedup", "2")
    output = report["_output"]
    assert "uav3 dropped from the clock" in output, output
    assert "uav3 reports again; back on the clock" in output, output
    assert report["clock"]["readmitted"] == 1 and not report["clock"]["deterministic"], report["clock"]
    got = outcomes(report)["uav3"]
    events = [h["event"] for h in got["history"]]
    assert got["rejoins"] == 1 and not got["out_of_formation"], (events, output)
    assert got["ended"] == "landed and disarmed", got
    for vid in ("uav1", "uav2"):
        assert not outcomes(report)[vid]["history"], f"{vid} never left the formation"
    assert report["error"] is None and report["sim_duration_s"] == pytest.approx(20.0), output
    assert all(not v["armed"] for v in report["vehicles"]), "every vehicle landed and disarmed"
    assert report["metrics"]["min_separation_m"] > 3.0
