"""Setpoint sanity on the vehicle (issue 14, item 6): a setpoint beyond the documented range
(sitl/autopilot/setpoint_limits.py: 100 km from home, 10 km height, 200 m/s, 100 m/s^2) is
refused with a STATUSTEXT naming the field, like a NaN one; the vehicle keeps its previous
setpoint. A pymavlink client against a quad SITL, both dialects, local and global setpoints."""

import math
import time

import pytest
from conftest import running_vehicle
from pymavlink import mavutil

from sitl.autopilot.setpoint_limits import MAX_SETPOINT_DISTANCE_M, setpoint_problem

M = mavutil.mavlink
POSITION_ONLY = 0b110111111000
VELOCITY_ONLY = 0b110111000111
NAN3 = (math.nan, math.nan, math.nan)


def _local(v, mask, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0)):
    v.conn.mav.set_position_target_local_ned_send(
        0, v.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask, *pos, *vel, 0, 0, 0, 0, 0
    )


def _global(v, lat_int, lon_int, alt_m):
    v.conn.mav.set_position_target_global_int_send(
        0, v.sysid, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY, lat_int, lon_int, alt_m,
        0, 0, 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def _fly(v, seconds_sim, send, texts):
    """Send `send()` at 10 Hz (simulated) for a while; collect STATUSTEXTs; return the last
    LOCAL_POSITION_NED and POSITION_TARGET_LOCAL_NED."""
    latest = {}
    end = time.monotonic() + v.wall(seconds_sim)
    while time.monotonic() < end:
        send()
        tick = time.monotonic() + v.wall(0.1)
        while time.monotonic() < tick:
            msg = v.conn.recv_match(blocking=True, timeout=max(0.0, tick - time.monotonic()))
            if msg is None:
                continue
            latest[msg.get_type()] = msg
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
    return latest["LOCAL_POSITION_NED"], latest["POSITION_TARGET_LOCAL_NED"]


def _airborne_offboard(v, dialect, hold):
    v.wait_fix()
    if dialect == "ardupilot":  # ArduCopter: GUIDED, then takeoff param7 above home
        v.conn.set_mode("GUIDED")
        v.conn.arducopter_arm()
        assert v.recv("HEARTBEAT", 3.0, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, -hold[2]).result == 0
    else:  # PX4: takeoff param7 AMSL, then the setpoint stream, then OFFBOARD
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        amsl = v.recv("GLOBAL_POSITION_INT", 3.0).alt * 1e-3 - hold[2]
        assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, amsl).result == 0
    texts: list[str] = []
    _fly(v, 6.0, lambda: _local(v, POSITION_ONLY, hold), texts)
    if dialect == "px4":
        mode = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED, 6, 0)
        assert v.command(M.MAV_CMD_DO_SET_MODE, *mode).result == 0
    _fly(v, 4.0, lambda: _local(v, POSITION_ONLY, hold), texts)


@pytest.mark.sitl
@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_huge_setpoints_are_refused_and_the_vehicle_holds_its_previous_one(dialect):
    hold = (2.0, 1.0, -5.0)
    with running_vehicle(speedup=5.0, extra=["--dialect", dialect]) as v:
        _airborne_offboard(v, dialect, hold)
        texts: list[str] = []
        here = v.recv("GLOBAL_POSITION_INT", 3.0)
        hostile = [
            lambda: _local(v, POSITION_ONLY, (1e9, 0.0, -5.0)),
            lambda: _local(v, POSITION_ONLY, (0.0, 3e38, -5.0)),
            lambda: _local(v, POSITION_ONLY, (0.0, 0.0, -3e38)),
            lambda: _local(v, VELOCITY_ONLY, vel=(1e9, 0.0, 0.0)),
            # ~222 km north of home, and 1e9 m up: both beyond the range
            lambda: _global(v, here.lat + 20_000_000, here.lon, 5.0),
            lambda: _global(v, here.lat, here.lon, 1e9),
        ]
        for send in hostile:
            lpn, target = _fly(v, 0.6, send, texts)
        # On the previous target, holding it (PX4: only refused setpoints for > COM_OF_LOSS_T is an
        # offboard loss, so it holds where it is, which is that target).
        assert math.dist((target.x, target.y, target.z), hold) < 0.3
        assert math.dist((lpn.x, lpn.y, lpn.z), hold) < 0.5
        refused = [t for t in texts if t.startswith("Offboard setpoint ignored")]
        for field in ("position x/y", "position z", "vx ="):
            assert any(field in t for t in refused), (field, texts)
        status = v.recv("SYS_STATUS", 3.0)
        assert status.errors_count1 >= len(hostile)  # refused setpoints are counted


def test_the_limits_name_the_field_and_pass_every_flyable_setpoint():
    assert setpoint_problem((MAX_SETPOINT_DISTANCE_M * 0.99, 0.0, -100.0), NAN3, NAN3, math.nan) is None
    assert setpoint_problem(NAN3, (30.0, -30.0, 5.0), (5.0, 5.0, 9.8), 3.0) is None
    assert "position x = 1e+09" in setpoint_problem((1e9, math.nan, -5.0), NAN3, NAN3, math.nan)
    assert "position z = -3e+38" in setpoint_problem((0.0, 0.0, -3e38), NAN3, NAN3, math.nan)
    assert "vy = 1e+30" in setpoint_problem(NAN3, (0.0, 1e30, 0.0), NAN3, math.nan)
    assert "afz" in setpoint_problem(NAN3, NAN3, (0.0, 0.0, 500.0), math.nan)
