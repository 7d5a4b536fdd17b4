"""The vehicle's MAVLink surface beyond flying: parameters that survive a restart, a live
SYSID_THISMAV change, MAVProxy's REQUEST_DATA_STREAM, battery/HUD/time streams and tlogs."""

import subprocess
import sys
import time

import pytest
from conftest import running_vehicle
from pymavlink.dialects.v20 import common as M


def _param(v, name: str, timeout_s: float = 3.0):
    v.conn.mav.param_request_read_send(v.sysid, 1, name.encode(), -1)
    return v.recv("PARAM_VALUE", timeout_s, lambda m: m.param_id == name)


@pytest.mark.parametrize(
    "dialect,name,value", [("px4", "RTL_RETURN_ALT", 33.0), ("ardupilot", "FS_GCS_TIMEOUT", 9.0)]
)
def test_parameters_persist_across_a_restart(tmp_path, dialect, name, value):
    state = ["--dialect", dialect, "--state-dir", str(tmp_path / "v1")]
    with running_vehicle(speedup=2.0, extra=state) as v:
        v.conn.param_set_send(name, value)
        assert v.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == name and m.param_value == value)
    assert f"{name} {value!r}" in (tmp_path / "v1" / "params.parm").read_text()
    with running_vehicle(speedup=2.0, extra=state) as v:
        assert _param(v, name).param_value == value
    with running_vehicle(speedup=2.0, extra=["--dialect", dialect]) as v:  # --ephemeral: defaults
        assert _param(v, name).param_value != value


def test_sysid_thismav_takes_effect_at_once():
    with running_vehicle(speedup=2.0, extra=["--dialect", "ardupilot"]) as v:
        v.conn.param_set_send("SYSID_THISMAV", 7.0)
        assert v.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "SYSID_THISMAV" and m.param_value == 7.0)
        hb = v.recv("HEARTBEAT", 3.0, lambda m: m.get_srcSystem() == 7)
        assert hb is not None and hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA
        # It now answers to system 7, not 1.
        v.sysid = 7
        assert v.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
        assert v.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, target=1) is None


def _drain(v) -> None:
    """Drop what queued up in the socket, so the next message is a fresh one."""
    while v.conn.recv_match(blocking=False) is not None:
        pass


def _rate(v, kind: str, wall_s: float) -> float:
    end = time.monotonic() + wall_s
    n = 0
    while time.monotonic() < end:
        if v.conn.recv_match(type=kind, blocking=True, timeout=0.1) is not None:
            n += 1
    return n / wall_s / v.speedup


def test_request_data_stream_sets_the_rates_mavproxy_asks_for():
    with running_vehicle(speedup=2.0, extra=["--dialect", "ardupilot"]) as v:
        v.conn.mav.request_data_stream_send(v.sysid, 1, M.MAV_DATA_STREAM_POSITION, 2, 1)
        time.sleep(0.3)
        _drain(v)
        assert _rate(v, "GLOBAL_POSITION_INT", 2.0) == pytest.approx(2.0, rel=0.3)
        v.conn.mav.request_data_stream_send(v.sysid, 1, M.MAV_DATA_STREAM_EXTRA1, 0, 0)  # stop
        time.sleep(0.3)
        _drain(v)
        assert _rate(v, "ATTITUDE", 1.0) == 0.0


def test_battery_hud_and_system_time_make_sense():
    with running_vehicle(speedup=4.0) as v:
        b = v.recv("BATTERY_STATUS", 5.0)
        cells = [mv for mv in b.voltages if mv != 65535]
        assert len(cells) == 3 and all(4100 <= mv <= 4200 for mv in cells)  # a full 3S LiPo
        assert b.battery_remaining == 100
        s = v.recv("SYS_STATUS", 3.0)
        assert 12_300 <= s.voltage_battery <= 12_600 and s.battery_remaining == 100
        v.wait_fix()
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, 493.0)
        time.sleep(2.0)
        _drain(v)
        hud = v.recv("VFR_HUD", 3.0)
        assert 20 <= hud.throttle <= 60 and hud.alt > 488.0  # hovering: about half the thrust
        loaded = v.recv("BATTERY_STATUS", 5.0)
        assert 300 <= loaded.current_battery <= 900  # 3-9 A hover current (cA)
        assert max(loaded.voltages[:3]) < max(cells)  # sag under load
        t = v.recv("SYSTEM_TIME", 3.0)
        assert abs(t.time_unix_usec / 1e6 - time.time()) < 3600 and t.time_boot_ms > 3000


def test_every_vehicle_writes_a_tlog_that_mavlogdump_reads(tmp_path):
    with running_vehicle(speedup=4.0, extra=["--state-dir", str(tmp_path)]) as v:
        v.wait_fix()
        v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    (tlog,) = tmp_path.glob("flight-*.tlog")
    dump = subprocess.run(
        [
            sys.executable,
            "-m",
            "pymavlink.tools.mavlogdump",
            "--types",
            "HEARTBEAT,COMMAND_LONG,COMMAND_ACK",
            str(tlog),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert dump.returncode == 0, dump.stderr
    out = dump.stdout
    assert "HEARTBEAT" in out and "COMMAND_LONG" in out and "COMMAND_ACK" in out  # both directions
