"""Orphan safety: the mission's `failsafe:` section becomes each dialect's own parameters, the
vehicle reads them as the intended actions, and a fleet whose GCS is killed (kill -9) mid-flight
returns, lands and disarms by itself (watched with pymavlink)."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import pytest
import yaml
from conftest import free_udp_ports, vehicle_processes_streaming_to
from pymavlink import mavutil

from gcs.launcher import start_fleet
from gcs.mission.failsafe import failsafe_params
from gcs.mission.loader import MissionError, load_mission, parse_mission
from mavproto.modes import FlightMode, mode_codec
from sitl.autopilot.param_sets import param_definitions
from sitl.autopilot.params import ParamTable
from sitl.autopilot.settings import Action, settings_from_params

pytestmark = pytest.mark.faults  # the fault tier: ./scripts/test.sh -m faults

MISSION = "mission_files/liao2014_reconfiguration.yaml"  # 3 quads
PLANES = "mission_files/zhu2017_consensus.yaml"  # uav1, uav2 PX4 planes, uav3 an ArduPilot plane


def mission_with(failsafe: dict | None, dialects=("px4", "ardupilot", "px4"), path=MISSION):
    data = yaml.safe_load(open(path))
    if path == MISSION:
        for v, dialect in zip(data["vehicles"], dialects):
            v["dialect"] = dialect
    if failsafe is not None:
        data["failsafe"] = failsafe
    return data


def onboard_settings(mission, index: int):
    """What vehicle `index`'s autopilot makes of the parameters the runner sets in preflight."""
    vehicle = mission.vehicles[index]
    table = ParamTable(param_definitions(vehicle.dialect, vehicle.type))
    for name, value in failsafe_params(mission, vehicle).items():
        table.set(name, value)  # raises on a name the dialect lacks or a value out of its range
    return settings_from_params(table, vehicle.dialect, vehicle.type)


@pytest.mark.parametrize(
    ("failsafe", "link", "critical"),
    [
        (None, Action.RTL, Action.LAND),  # the defaults: return on link loss, land on low battery
        ({"link_loss": "land", "low_battery": "return"}, Action.LAND, None),
        ({"link_loss": "none", "low_battery": "warn"}, Action.NONE, Action.WARN),
    ],
)
def test_the_failsafe_section_is_what_each_copter_autopilot_does(failsafe, link, critical):
    mission = parse_mission(yaml.safe_dump(mission_with(failsafe)))
    for k in range(3):
        s = onboard_settings(mission, k)
        assert s.gcs_loss_action is link and s.gcs_loss_s == 10.0
        if critical is not None:
            assert s.battery.critical_action is critical
    if failsafe and failsafe["low_battery"] == "return":  # RTL first, land when it gets worse
        assert onboard_settings(mission, 0).battery.critical_action is Action.RTL  # PX4
        assert onboard_settings(mission, 0).battery.emergency_action is Action.LAND
        assert onboard_settings(mission, 1).battery.low_action is Action.RTL  # ArduCopter
        assert onboard_settings(mission, 1).battery.critical_action is Action.LAND


def test_timeout_return_altitude_and_planes():
    failsafe = {"link_loss_timeout_s": 7, "return_alt_m": 12.5}
    quads = parse_mission(yaml.safe_dump(mission_with(failsafe, dialects=("px4", "ardupilot", "px4"))))
    planes = parse_mission(yaml.safe_dump(mission_with(failsafe, path=PLANES)))
    px4, copter = onboard_settings(quads, 0), onboard_settings(quads, 1)
    px4_plane, plane = onboard_settings(planes, 0), onboard_settings(planes, 2)
    assert {s.gcs_loss_s for s in (px4, copter, px4_plane, plane)} == {7.0}
    assert all(math.isclose(s.rtl_alt_m, 12.5) for s in (px4, copter, px4_plane, plane))
    assert px4_plane.gcs_loss_action is Action.RTL and plane.gcs_loss_action is Action.RTL
    assert plane.battery.low_action is Action.LAND  # ArduPlane: BATT_FS_LOW_ACT 2 (AUTO land)
    assert px4_plane.battery.critical_action is Action.LAND


@pytest.mark.parametrize(
    ("failsafe", "path", "expected"),
    [
        ({"link_loss": "hold"}, MISSION, "failsafe.link_loss"),
        ({"link_loss_timeout_s": 2}, MISSION, "failsafe.link_loss_timeout_s"),
        ({"low_battery": "explode"}, MISSION, "failsafe.low_battery"),
        ({"return_alt_m": 1e6}, MISSION, "failsafe.return_alt_m"),
        ({"link_loss": "land"}, PLANES, "vehicles.2 is an ArduPilot plane"),
    ],
)
def test_bad_failsafe_sections_are_refused_by_field(failsafe, path, expected):
    data = mission_with(failsafe, path=path)
    with pytest.raises(MissionError) as caught:
        parse_mission(yaml.safe_dump(data))
    assert any(expected in p for p in caught.value.problems), caught.value.problems


def test_shipped_missions_keep_the_defaults():
    assert load_mission(MISSION).failsafe.link_loss == "return"
    assert load_mission(PLANES).failsafe.low_battery == "land"


# ---------------------------------------------------------------------------------------------
# The GCS killed mid-flight.

SPEEDUP = 10.0  # the vehicles' pace once their lockstep master (the GCS) is gone
ORPHAN_FAILSAFE = {"link_loss": "return", "link_loss_timeout_s": 5, "return_alt_m": 7.0}


def watch_until_all_disarmed(ports: list[int], deadline_wall_s: float) -> dict[int, dict]:
    """Listen where the dead GCS listened; per sysid: the modes its heartbeats named (in order),
    whether it is armed, its last height above home (GLOBAL_POSITION_INT) and position (NED)."""
    links = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=200) for p in ports]
    seen: dict[int, dict] = {}
    try:
        while time.monotonic() < deadline_wall_s:
            for link in links:
                while (msg := link.recv_match(blocking=False)) is not None:
                    state = seen.setdefault(
                        msg.get_srcSystem(), {"modes": [], "armed": True, "up_m": math.nan, "ned_m": None}
                    )
                    kind = msg.get_type()
                    if kind == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
                        mode = mode_codec(msg.autopilot, msg.type).mode_from_custom_mode(msg.custom_mode)
                        if not state["modes"] or state["modes"][-1] is not mode:
                            state["modes"].append(mode)
                        state["armed"] = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                    elif kind == "GLOBAL_POSITION_INT":
                        state["up_m"] = msg.relative_alt / 1000.0
                        state.setdefault("first_up_m", state["up_m"])
                    elif kind == "LOCAL_POSITION_NED":
                        state["ned_m"] = (msg.x, msg.y, msg.z)
            if len(seen) == len(ports) and not any(s["armed"] for s in seen.values()):
                return seen
            time.sleep(0.02)
        return seen
    finally:
        for link in links:
            link.close()


@pytest.mark.integration
def test_a_fleet_whose_gcs_is_killed_returns_lands_and_disarms_by_itself(tmp_path):
    data = mission_with(ORPHAN_FAILSAFE, dialects=("px4", "ardupilot", "px4"))
    data["duration_s"] = 120.0
    data["events"] = [e for e in data["events"] if e["t_s"] <= 120.0]
    path = tmp_path / "orphan.yaml"
    path.write_text(yaml.safe_dump(data))
    mission = load_mission(path)
    base = free_udp_ports(3)
    # Started here, as scripts/launch_fleet.sh does: vehicles a GCS launches die with it.
    fleet = start_fleet(mission, base, SPEEDUP, tmp_path / "fleet", lockstep=True)
    gcs = None
    try:
        gcs = subprocess.Popen(
            [sys.executable, "-m", "gcs", "run", str(path), "--attach", "--headless"]
            + ["--speedup", f"{SPEEDUP:g}", "--base-port", str(base), "--log-dir", str(tmp_path / "run")],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        lines = []
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            line = gcs.stdout.readline()
            lines.append(line)
            if "phase: formation" in line or not line:
                break
        assert "phase: formation" in lines[-1], "".join(lines)
        time.sleep(1.0)  # some 10 s into the formation: everyone airborne, streaming setpoints
        gcs.send_signal(signal.SIGKILL)
        gcs.wait(timeout=10)
        seen = watch_until_all_disarmed([base + k for k in range(3)], time.monotonic() + 40.0)
        assert sorted(seen) == [1, 2, 3], seen
        for sysid, state in seen.items():
            modes = state["modes"]
            why = f"uav{sysid}: {state} | {fleet.log_tail(sysid - 1, 8)}"
            # It was flying the formation when the GCS died, then returned on its own.
            assert modes[0] is FlightMode.OFFBOARD and state["first_up_m"] > 3.0, why  # ArduCopter: GUIDED
            assert FlightMode.RTL in modes, why
            assert not state["armed"] and abs(state["up_m"]) < 0.5, why
            assert math.hypot(*state["ned_m"][:2]) < 2.0, why  # landed at its home (its NED origin)
    finally:
        if gcs is not None and gcs.poll() is None:
            gcs.kill()
            gcs.wait()
        fleet.stop()
    assert not vehicle_processes_streaming_to(base, 3)
