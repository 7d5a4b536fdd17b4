"""pymavlink's mavutil, used as MAVProxy and autotest scripts use it, against both dialects.

Mode names round-trip through mavutil's own tables (set_mode by name -> the heartbeat decodes to
that name), parameters arrive by param_fetch_all, and a mission goes up with the waypoint
protocol (mavwp) and comes back equal.
"""

import time

import pytest
from conftest import running_vehicle
from pymavlink import mavutil, mavwp
from pymavlink.dialects.v20 import common as M

SPEEDUP = 5.0

# Every mode the issue lists, by the name mavutil uses for it.
MODES = {
    ("px4", "quad"): ["LOITER", "POSCTL", "OFFBOARD", "MISSION", "RTL", "LOITER", "TAKEOFF", "LAND"],
    ("px4", "plane"): ["LOITER", "OFFBOARD", "MISSION", "RTL", "POSCTL", "LOITER", "LAND"],  # TAKEOFF: to fly
    ("ardupilot", "quad"): ["LOITER", "GUIDED", "AUTO", "BRAKE", "POSHOLD", "RTL", "LOITER", "LAND"],
    # TAKEOFF: to fly
    ("ardupilot", "plane"): ["LOITER", "GUIDED", "AUTO", "FBWA", "CRUISE", "RTL", "LOITER"],
}


def _wait_mode(v, name: str, wall_s: float = 4.0) -> bool:
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        if v.recv("HEARTBEAT", 0.5) is not None and v.conn.flightmode == name:
            return True
    return False


def _upload(v, loader: mavwp.MAVWPLoader) -> None:
    """The waypoint protocol the way MAVProxy's wp module runs it: COUNT, then answer requests."""
    v.conn.waypoint_count_send(loader.count())
    sent = set()
    end = time.monotonic() + 15.0
    while time.monotonic() < end:
        msg = v.conn.recv_match(
            type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=1
        )
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == M.MAV_MISSION_ACCEPTED, msg
            assert sent == set(range(loader.count()))
            return
        v.conn.mav.send(loader.wp(msg.seq))
        sent.add(msg.seq)
    raise AssertionError("no MISSION_ACK")


def _download(v) -> list:
    v.conn.waypoint_request_list_send()
    count = v.recv("MISSION_COUNT", 3.0).count
    items = []
    for seq in range(count):
        v.conn.mav.mission_request_int_send(v.sysid, 1, seq)
        items.append(v.recv("MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s))
    v.conn.mav.mission_ack_send(v.sysid, 1, M.MAV_MISSION_ACCEPTED)
    return items


def _mission(v, dialect: str, vehicle: str) -> mavwp.MAVWPLoader:
    v.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    home = v.recv("HOME_POSITION", 3.0)
    lat0, lon0 = home.latitude * 1e-7, home.longitude * 1e-7
    span = 4e-4 if vehicle == "plane" else 1e-4  # ~45 m / ~11 m
    loader = mavwp.MAVWPLoader(target_system=v.sysid, target_component=1)
    frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT

    def item(seq, cmd, lat, lon, alt, p1=0.0, p2=0.0):
        loader.add(
            M.MAVLink_mission_item_int_message(
                v.sysid, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0, int(lat * 1e7), int(lon * 1e7), alt
            )
        )

    if dialect == "ardupilot":
        item(0, M.MAV_CMD_NAV_WAYPOINT, lat0, lon0, 0.0)  # home: ArduPilot's item 0
    alt = 30.0 if vehicle == "plane" else 5.0
    item(loader.count(), M.MAV_CMD_NAV_WAYPOINT, lat0 + span, lon0, alt, 0.0, 2.0)
    item(loader.count(), M.MAV_CMD_NAV_WAYPOINT, lat0 + span, lon0 + span, alt)
    item(loader.count(), M.MAV_CMD_NAV_LOITER_UNLIM, lat0, lon0 + span, alt)
    return loader


@pytest.mark.parametrize("dialect,vehicle", list(MODES))
def test_mavutil_modes_params_arming_and_waypoints(dialect, vehicle):
    extra = ["--dialect", dialect, "--vehicle", vehicle]
    with running_vehicle(speedup=SPEEDUP, extra=extra) as v:
        hb = v.conn.wait_heartbeat(timeout=5)
        assert hb.autopilot == (M.MAV_AUTOPILOT_PX4 if dialect == "px4" else M.MAV_AUTOPILOT_ARDUPILOTMEGA)
        assert hb.type == (M.MAV_TYPE_FIXED_WING if vehicle == "plane" else M.MAV_TYPE_QUADROTOR)

        # Every parameter, with count and index, in the dialect's encoding.
        v.conn.param_fetch_all()
        first = v.recv("PARAM_VALUE", 3.0)
        end = time.monotonic() + 5.0
        while len(v.conn.params) < first.param_count and time.monotonic() < end:
            v.recv("PARAM_VALUE", 0.5)
        assert len(v.conn.params) == first.param_count
        if dialect == "ardupilot":
            assert v.conn.params["SYSID_THISMAV"] == 1.0  # C cast: the float is the value
        v.conn.param_set_send("GUID_TIMEOUT" if dialect == "ardupilot" else "COM_OF_LOSS_T", 4.0)
        echo = v.recv("PARAM_VALUE", 2.0, lambda m: m.param_value == 4.0)
        assert echo is not None

        v.wait_fix()
        loader = _mission(v, dialect, vehicle)
        _upload(v, loader)
        down = _download(v)
        assert len(down) == loader.count()
        for want, got in zip([loader.wp(k) for k in range(loader.count())], down):
            if dialect == "ardupilot" and got.seq == 0:
                continue  # ArduPilot reports home as item 0
            assert (got.command, got.frame, got.x, got.y, got.z, got.param2) == (
                want.command, want.frame, want.x, want.y, want.z, want.param2
            )  # fmt: skip

        v.conn.arducopter_arm()
        assert v.recv("HEARTBEAT", 3.0, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert v.conn.motors_armed()  # mavutil's own reading of the heartbeat
        if vehicle == "plane":  # planes take off in TAKEOFF mode, to the takeoff altitude parameter
            v.conn.param_set_send("TKOFF_ALT" if dialect == "ardupilot" else "MIS_TAKEOFF_ALT", 30.0)
            assert v.recv("PARAM_VALUE", 2.0, lambda m: m.param_value == 30.0)
            v.conn.set_mode("TAKEOFF")
            assert _wait_mode(v, "TAKEOFF")
        elif dialect == "ardupilot":  # ArduCopter takes off in GUIDED, param7 above home
            v.conn.set_mode("GUIDED")
            assert _wait_mode(v, "GUIDED")
            assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0).result == M.MAV_RESULT_ACCEPTED
        else:  # PX4: param7 is AMSL
            nan = float("nan")
            assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, 0, 0, 493.0).result == M.MAV_RESULT_ACCEPTED
        climb_wall_s = (40.0 if vehicle == "plane" else 10.0) / SPEEDUP
        time.sleep(climb_wall_s)
        for name in MODES[(dialect, vehicle)]:
            if name in ("OFFBOARD",):  # PX4 wants the setpoint stream first
                for _ in range(5):
                    mask = 0b110111111000  # position only
                    v.conn.mav.set_position_target_local_ned_send(0, v.sysid, 1, 1, mask, 0, 0, -5, *[0] * 8)
                    time.sleep(0.05)
            v.conn.set_mode(name)
            assert _wait_mode(v, name), (
                f"{dialect}/{vehicle}: mode {name} not shown (now {v.conn.flightmode})"
            )
        assert v.alive()


def test_mode_names_come_from_pymavlinks_own_tables():
    # Our codecs and pymavlink agree on every number of every mode we report.
    from mavproto.modes import ARDUCOPTER, ARDUPLANE, PX4_COPTER

    for codec, mav_type in ((ARDUCOPTER, M.MAV_TYPE_QUADROTOR), (ARDUPLANE, M.MAV_TYPE_FIXED_WING)):
        table = mavutil.mode_mapping_bynumber(mav_type)
        for custom in set(codec.encoding.values()):
            assert table[custom] == codec.name(custom)
    for mode, custom in PX4_COPTER.encoding.items():
        name = mavutil.interpret_px4_mode(0, custom)
        if custom not in PX4_COPTER.decoding:  # ORBIT (POSCTL sub mode 1): pymavlink names it POSCTL
            assert name == "POSCTL"
            continue
        assert name in mavutil.px4_map and mavutil.px4_map[name][1:] == PX4_COPTER.set_mode_params(mode)
