"""A real SITL process driven over UDP loopback with pymavlink, as a ground station would."""

import math
import random
import socket
import time

import pytest
from conftest import running_vehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

M = mavutil.mavlink
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED, 6, 0)


def take_off(v, height_m=5.0):
    v.wait_fix()
    assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 488.0 + height_m).result == ACCEPTED
    done = v.recv(
        "EXTENDED_SYS_STATE",
        v.wall(height_m / 1.5 + 10),
        lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR,
    )
    assert done is not None


def send_position_setpoint(v, n, e, d, target=None, mask=2552, yaw=0.0):
    v.conn.mav.set_position_target_local_ned_send(
        0,
        v.sysid if target is None else target,
        1,
        M.MAV_FRAME_LOCAL_NED,
        mask,
        n,
        e,
        d,
        0,
        0,
        0,
        0,
        0,
        0,
        yaw,
        0,
    )


def test_identifies_as_a_px4_quadrotor_with_sensible_telemetry(vehicle):
    hb = vehicle.recv("HEARTBEAT")
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert (
        hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    )
    assert mavutil.mode_string_v10(hb) == "LOITER"  # AUTO.LOITER = PX4's Hold
    for kind in (
        "SYS_STATUS",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "EXTENDED_SYS_STATE",
        "GPS_RAW_INT",
    ):
        assert vehicle.recv(kind, 3.0) is not None, kind
    assert vehicle.recv("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    gpi = vehicle.recv("GLOBAL_POSITION_INT")
    assert gpi.lat == pytest.approx(473977420, abs=2) and gpi.lon == pytest.approx(85455940, abs=2)
    assert gpi.alt == pytest.approx(488000, abs=5)


def test_refuses_to_arm_before_the_position_fix_then_arms():
    with running_vehicle(speedup=1.0) as v:
        ack = v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == TEMP_REJECTED
        text = v.recv("STATUSTEXT", 2.0, lambda m: "Arming denied" in m.text)
        assert text is not None and "position" in text.text
        v.wait_fix()
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        assert v.recv("HEARTBEAT", 2.0, lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED) is not None


def test_every_command_is_acknowledged_with_the_right_result(vehicle):
    assert vehicle.command(31999).result == UNSUPPORTED  # no such command
    assert vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.5).result == DENIED  # invalid param1
    assert vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan).result == DENIED
    assert vehicle.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 8).result == UNSUPPORTED  # not implemented
    assert vehicle.recv("STATUSTEXT", 2.0, lambda m: "AUTO.FOLLOW_TARGET is not implemented" in m.text)
    assert vehicle.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == DENIED  # MISSION without a mission
    assert vehicle.recv("STATUSTEXT", 2.0, lambda m: "no mission uploaded" in m.text) is not None
    assert vehicle.command(M.MAV_CMD_DO_SET_MODE, 1, 99, 0).result == UNSUPPORTED
    assert (
        vehicle.command(M.MAV_CMD_DO_SET_MODE, 1, *OFFBOARD[1:]).result == TEMP_REJECTED
    )  # no setpoint stream
    assert (
        vehicle.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 500).result == TEMP_REJECTED
    )  # disarmed
    assert vehicle.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000).result == DENIED
    assert vehicle.command(M.MAV_CMD_REQUEST_MESSAGE, math.inf).result == DENIED


def test_messages_for_another_system_are_ignored(vehicle):
    vehicle.wait_fix()
    assert vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=7, timeout_wall_s=1.0) is None
    hb = vehicle.recv("HEARTBEAT", 2.0)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    # A setpoint stream addressed to sysid 7 does not count as ours: OFFBOARD stays refused.
    for _ in range(10):
        send_position_setpoint(vehicle, 1, 1, -5, target=7)
        time.sleep(0.02)
    assert vehicle.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
    assert vehicle.command(M.MAV_CMD_DO_SET_MODE, *OFFBOARD).result == TEMP_REJECTED
    # The vehicle counts what it ignored (SYS_STATUS errors_count2: addressed to another system).
    status = vehicle.recv("SYS_STATUS", 3.0, lambda m: m.errors_count2 >= 11)
    assert status is not None


def _frame(mav, msg) -> bytes:
    return msg.pack(mav)


def test_malformed_input_never_crashes_nor_acts():
    """Random bytes, truncated and oversized frames, bad CRC, NaN: the vehicle keeps flying
    its own way and still answers afterwards."""
    with running_vehicle(speedup=4.0) as v:
        v.wait_fix()
        rng = random.Random(42)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # The vehicle's own address: where its heartbeats come from.
        v.recv("HEARTBEAT")
        addr = next(iter(v.conn.clients))
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        arm = _frame(
            mav, mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        )
        counts = {"random": 0, "truncated": 0, "bad_crc": 0, "oversized": 0, "bad_flags": 0}
        for _ in range(1500):
            tx.sendto(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))), addr)
            counts["random"] += 1
        for cut in range(1, len(arm)):
            tx.sendto(arm[:cut], addr)  # every truncation of a valid arm command
            counts["truncated"] += 1
        for k in range(len(arm)):
            corrupted = bytearray(arm)
            corrupted[k] ^= 0x5A  # one corrupted byte anywhere: the CRC catches it
            tx.sendto(bytes(corrupted), addr)
            counts["bad_crc"] += 1
        bad_crc_arm = arm[:-1] + bytes([arm[-1] ^ 0xFF])
        tx.sendto(bad_crc_arm + bytes(rng.getrandbits(8) for _ in range(2000)), addr)
        tx.sendto(b"\xfd" + bytes([255]) + bytes(rng.getrandbits(8) for _ in range(600)), addr)
        counts["oversized"] += 2
        flagged = bytearray(arm)
        flagged[2] = 0x80  # unknown incompat flag
        tx.sendto(bytes(flagged), addr)
        counts["bad_flags"] += 1
        time.sleep(0.5)
        assert v.alive()
        hb = v.recv("HEARTBEAT", 3.0)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "acted on a corrupted arm command"
        # Every malformed datagram is counted as invalid (SYS_STATUS errors_comm), none as handled.
        status = v.recv("SYS_STATUS", 3.0)
        assert status.errors_comm >= sum(counts.values()) and status.errors_count3 == 0
        # NaN in a setpoint and in a command: refused, not flown.
        send_position_setpoint(v, math.nan, 0, -5)
        assert v.recv("STATUSTEXT", 2.0, lambda m: "NaN" in m.text) is not None
        assert v.recv("SYS_STATUS", 3.0, lambda m: m.errors_count1 >= 1) is not None  # refused setpoints
        assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan).result in (TEMP_REJECTED, DENIED)
        # Still a good citizen: answers a ping and a valid command.
        v.conn.mav.ping_send(123456, 7, 0, 0)
        pong = v.recv("PING", 2.0, lambda m: m.seq == 7)
        assert pong is not None and pong.target_system == 255
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        tx.close()
        assert sum(counts.values()) > 1500


def stream(v, seconds_sim, setpoint=None):
    """Send a 10 Hz (simulated) setpoint stream for a while; return the latest of each message."""
    latest = {}
    end = time.monotonic() + v.wall(seconds_sim)
    while time.monotonic() < end:
        if setpoint is not None:
            send_position_setpoint(v, *setpoint)
        tick_end = time.monotonic() + v.wall(0.1)
        while time.monotonic() < tick_end:
            msg = v.conn.recv_match(blocking=True, timeout=max(0.0, tick_end - time.monotonic()))
            if msg is not None:
                latest[msg.get_type()] = msg
                if msg.get_type() == "STATUSTEXT":
                    latest.setdefault("texts", []).append(msg.text)
    return latest


def test_structured_fuzz_every_valid_command_is_answered_and_nothing_breaks():
    """Well-formed frames with hostile contents: random command ids and NaN/inf/huge params,
    random setpoint masks and values. Every command gets exactly one ACK; no internal error."""
    rng = random.Random(7)
    specials = [math.nan, math.inf, -math.inf, 0.0, 1.0, -1.0, 1e38, -1e38, 21196.0]
    known = list(M.enums["MAV_CMD"].keys())
    with running_vehicle(speedup=4.0) as v:
        v.wait_fix()
        acked, errors = 0, []
        for k in range(400):
            command = rng.choice(known) if k % 4 else rng.randint(0, 65535)
            params = [
                rng.choice(specials) if rng.random() < 0.5 else rng.uniform(-1e4, 1e4) for _ in range(7)
            ]
            mask = rng.getrandbits(12)
            values = [
                rng.choice(specials) if rng.random() < 0.3 else rng.uniform(-1e3, 1e3) for _ in range(11)
            ]
            v.conn.mav.set_position_target_local_ned_send(
                0, 1, 1, rng.choice([1, 7, 8, 9, 12]), mask, *values
            )
            v.conn.mav.command_long_send(1, 1, command, 0, *params)
            # Read while sending, so the test's own socket buffer never overflows.
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                msg = v.conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
                if msg is None:
                    continue
                if msg.get_type() == "STATUSTEXT":
                    if "Internal error" in msg.text:
                        errors.append(msg.text)
                elif msg.command == command:
                    acked += 1
                    break
        assert v.alive()
        assert acked == 400
        assert errors == []
        assert v.recv("SYS_STATUS", 3.0).errors_count3 == 0  # no internal error while handling any of it


def test_offboard_position_setpoints_fly_the_vehicle_and_loss_falls_back_to_hold():
    with running_vehicle(speedup=5.0) as v:
        take_off(v)
        target = (4.0, -3.0, -6.0)
        stream(v, 1.0, target)
        assert v.command(M.MAV_CMD_DO_SET_MODE, *OFFBOARD).result == ACCEPTED
        latest = stream(v, 10.0, target)
        assert mavutil.mode_string_v10(latest["HEARTBEAT"]) == "OFFBOARD"
        lpn = latest["LOCAL_POSITION_NED"]
        assert math.dist((lpn.x, lpn.y, lpn.z), target) < 0.2
        echo = latest["POSITION_TARGET_LOCAL_NED"]
        assert (echo.x, echo.y, echo.z) == pytest.approx(target)
        assert echo.type_mask == 2552
        # Stop streaming: after COM_OF_LOSS_T (1 s simulated) the vehicle holds where it is.
        latest = stream(v, 3.0)
        assert any("offboard lost" in t for t in latest.get("texts", []))
        assert mavutil.mode_string_v10(latest["HEARTBEAT"]) == "LOITER"
        lpn = latest["LOCAL_POSITION_NED"]
        assert math.dist((lpn.x, lpn.y, lpn.z), target) < 0.3


def test_parameters_list_read_and_set_with_validation(vehicle):
    vehicle.conn.mav.param_request_list_send(1, 1)
    seen = {}
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        m = vehicle.recv("PARAM_VALUE", 1.0)
        if m is None:
            break
        seen[m.param_id] = m
        if len(seen) == m.param_count:
            break
    assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MPC_XY_VEL_MAX", "MPC_TILTMAX_AIR", "MPC_LAND_SPEED"} <= set(
        seen
    )
    count = next(iter(seen.values())).param_count
    assert len(seen) == count and sorted(m.param_index for m in seen.values()) == list(range(count))
    vehicle.conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.5, M.MAV_PARAM_TYPE_REAL32)
    echo = vehicle.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert echo.param_value == pytest.approx(7.5)
    vehicle.conn.mav.param_set_send(1, 1, b"MPC_TILTMAX_AIR", 500.0, M.MAV_PARAM_TYPE_REAL32)
    echo = vehicle.recv("PARAM_VALUE", 2.0, lambda m: m.param_id == "MPC_TILTMAX_AIR")
    assert echo.param_value == pytest.approx(45.0)  # rejected: the echo carries the old value
    assert vehicle.recv("STATUSTEXT", 2.0, lambda m: "MPC_TILTMAX_AIR" in m.text) is not None
    vehicle.conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    assert vehicle.recv(
        "PARAM_VALUE", 2.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT"
    ).param_value == pytest.approx(7.5)


def test_home_and_autopilot_version_on_request(vehicle):
    vehicle.wait_fix()
    assert vehicle.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == ACCEPTED
    home = vehicle.recv("HOME_POSITION", 2.0)
    assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
    assert vehicle.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == ACCEPTED
    version = vehicle.recv("AUTOPILOT_VERSION", 2.0)
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE  # PX4's encoding
    assert not version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


def test_message_intervals_are_honoured_on_simulated_time():
    with running_vehicle(speedup=2.0) as v:

        def rate(kind, wall_s=2.0):
            end = time.monotonic() + wall_s
            n = 0
            while time.monotonic() < end:
                if v.conn.recv_match(type=kind, blocking=True, timeout=0.1) is not None:
                    n += 1
            return n / wall_s / v.speedup  # per simulated second

        assert rate("ATTITUDE") == pytest.approx(20.0, rel=0.15)
        assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 20000).result == ACCEPTED
        assert rate("ATTITUDE") == pytest.approx(50.0, rel=0.15)
        assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1).result == ACCEPTED
        time.sleep(0.2)
        assert rate("ATTITUDE", 1.0) == 0.0


def test_speedup_runs_simulated_time_faster_than_the_wall_clock():
    with running_vehicle(speedup=10.0) as v:
        stream(v, 2.0)  # drain what queued up during start-up
        first = v.recv("ATTITUDE")
        t0 = time.monotonic()
        latest = stream(v, 20.0)
        elapsed_wall = time.monotonic() - t0
        sim = (latest["ATTITUDE"].time_boot_ms - first.time_boot_ms) / 1000.0
        assert sim / elapsed_wall == pytest.approx(10.0, rel=0.1)


def test_bad_command_line_is_refused_with_a_clear_message():
    import subprocess
    import sys

    for args, words in (
        (["--sysid", "0"], "--sysid must be 1..250"),
        (["--sysid", "1", "--dialect", "inav"], "invalid choice"),
        (["--sysid", "1", "--out", "nowhere"], "HOST:PORT"),
        (["--sysid", "1", "--home", "1,2"], "--home"),
        (["--sysid", "1", "--param", "NOPE=1"], "unknown parameter"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "sitl", "--ephemeral", *args], capture_output=True, text=True, timeout=30
        )
        assert r.returncode == 2, args
        assert words in r.stderr, (args, r.stderr)
