"""A real SITL process driven over UDP loopback with pymavlink, as a ground station would."""

import math
import random
import socket
import struct
import time
from contextlib import contextmanager, nullcontext

import pytest
from conftest import running_vehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from sitl.autopilot.param_sets import param_definitions

M = mavutil.mavlink
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED, 6, 0)
DIALECTS = ("px4", "ardupilot")
MAV_RESULTS = frozenset(k for k, e in M.enums["MAV_RESULT"].items() if not e.name.endswith("ENUM_END"))

# Every fuzz input sent, per dialect and kind; printed at the end of the module (see below).
FUZZ_COUNTS: dict[str, dict[str, int]] = {}


def fuzzed(dialect: str, kind: str, n: int = 1) -> None:
    kinds = FUZZ_COUNTS.setdefault(dialect, {})
    kinds[kind] = kinds.get(kind, 0) + n


@pytest.fixture(scope="module", autouse=True)
def _report_fuzz_counts(request):
    yield
    if not FUZZ_COUNTS:
        return
    lines = ["", "fuzz inputs sent to the vehicle (count, kind), per dialect:"]
    for dialect, kinds in sorted(FUZZ_COUNTS.items()):
        lines.append(f"  {dialect}: {sum(kinds.values())} inputs")
        lines += [f"    {n:6d}  {kind}" for kind, n in sorted(kinds.items())]
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    with capture.global_and_fixture_disabled() if capture is not None else nullcontext():
        print("\n".join(lines), flush=True)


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


@pytest.mark.faults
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


@pytest.mark.parametrize("dialect", DIALECTS)
def test_malformed_input_never_crashes_nor_acts(dialect):
    """Random bytes, truncated and oversized frames, bad CRC, NaN: the vehicle keeps flying
    its own way and still answers afterwards."""
    with running_vehicle(speedup=4.0, extra=["--dialect", dialect]) as v:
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
        assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan).result in (
            TEMP_REJECTED,
            DENIED,
            FAILED,
        )
        # Still a good citizen: answers a ping and a valid command.
        v.conn.mav.ping_send(123456, 7, 0, 0)
        pong = v.recv("PING", 2.0, lambda m: m.seq == 7)
        assert pong is not None and pong.target_system == 255
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        tx.close()
        assert sum(counts.values()) > 1500
        for kind, n in counts.items():
            fuzzed(dialect, f"malformed datagram: {kind}", n)
        fuzzed(dialect, "NaN setpoint / NaN takeoff command", 2)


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


@pytest.mark.parametrize("dialect", DIALECTS)
def test_structured_fuzz_every_valid_command_is_answered_and_nothing_breaks(dialect):
    """Well-formed frames with hostile contents: random command ids and NaN/inf/huge params,
    random setpoint masks and values. Every command gets exactly one ACK; no internal error."""
    rng = random.Random(7)
    specials = [math.nan, math.inf, -math.inf, 0.0, 1.0, -1.0, 1e38, -1e38, 21196.0]
    known = list(M.enums["MAV_CMD"].keys())
    with running_vehicle(speedup=4.0, extra=["--dialect", dialect]) as v:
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
        fuzzed(dialect, "COMMAND_LONG, random command id and params", 400)
        fuzzed(dialect, "SET_POSITION_TARGET_LOCAL_NED, random frame/mask/values", 400)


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


# ---------------------------------------------------------------------------------------------
# Fuzzing the protocols the ArduPilot dialect brought (and PX4 shares): missions, parameters,
# stream requests, the new commands, and frames that must never be acted on. Each input is
# followed by a PING: the vehicle handles datagrams in order and answers at once, so what
# arrives before the PONG is exactly its answer to that input (and a missing PONG is a stall).

HOSTILE = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, -2.0, 2.0, 0.5, 3.0, 1e38, -1e38, 3.4e38)
INT32_EDGES = (
    0,
    1,
    -1,
    2**31 - 1,
    -(2**31),
    900_000_000,
    900_000_001,
    -900_000_001,
    1_800_000_000,
    -1_800_000_001,
    473977420,
    85455940,
)
# Telemetry the vehicle streams on its own: never an answer to one input.
STREAMED = frozenset(
    (
        "HEARTBEAT",
        "SYS_STATUS",
        "GPS_RAW_INT",
        "EXTENDED_SYS_STATE",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "SIM_STATE",
        "POSITION_TARGET_LOCAL_NED",
        "BATTERY_STATUS",
        "VFR_HUD",
        "SYSTEM_TIME",
        "MISSION_CURRENT",
        "MISSION_ITEM_REACHED",
        "HOME_POSITION",
        "STATUSTEXT",
        "NAMED_VALUE_INT",  # CTRL_SAT
        "DEBUG_VECT",  # PCH_HEDGE
        "NAMED_VALUE_FLOAT",  # NN_WNORM (nn_adaptive only)
        "BAD_DATA",
    )
)
ENCODABLE_IDS = (
    0,
    1,
    2,
    24,
    30,
    32,
    33,
    42,
    74,
    85,
    108,
    147,
    148,
    242,
    245,
    250,
    252,
)  # what the vehicle can send


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def hostile(rng: random.Random, plausible=()) -> float:
    r = rng.random()
    if r < 0.45:
        return rng.choice(HOSTILE)
    if r < 0.75 and plausible:
        return float(rng.choice(plausible))
    return rng.uniform(-1e4, 1e4)


def other_sysid(rng: random.Random, ours: int) -> int:
    return rng.choice([s for s in range(1, 256) if s != ours])


FRAME_SIM_S = 0.01  # one vehicle frame: 4 physics ticks at 400 Hz


class Exchange:
    """Sends one input, then a PING; returns the non-streamed messages that came before the PONG.

    Paced to one datagram per vehicle frame: every datagram wakes the vehicle for a frame at once,
    so faster input would run its simulated clock ahead, and then silence it until the wall clock
    caught up (see test_an_input_flood_does_not_run_the_simulated_clock_ahead)."""

    def __init__(self, v) -> None:
        self.v = v
        self.seq = 0x40000000
        self.min_gap_s = 2.2 * FRAME_SIM_S / v.speedup
        self._last = 0.0

    def __call__(self, data: bytes | None = None, keep=None, timeout_wall_s: float = 5.0) -> list:
        if (gap := self._last + self.min_gap_s - time.monotonic()) > 0:
            time.sleep(gap)
        self._last = time.monotonic()
        if data is not None:
            self.v.conn.write(data)
        self.seq += 1
        self.v.conn.mav.ping_send(0, self.seq, 0, 0)
        out = []
        deadline = time.monotonic() + timeout_wall_s
        while (left := deadline - time.monotonic()) > 0:
            m = self.v.conn.recv_match(blocking=True, timeout=left)
            if m is None:
                continue
            kind = m.get_type()
            if kind == "PING" and m.seq == self.seq:
                return out
            if (keep is None and kind not in STREAMED) or (keep is not None and kind in keep):
                out.append(m)
        raise AssertionError(f"no PONG within {timeout_wall_s} s: the vehicle stalled or died")


def internal_errors(v) -> int:
    return v.recv("SYS_STATUS", 3.0).errors_count3


@contextmanager
def fuzz_vehicle(dialect: str, extra=()):
    """A vehicle with a roomy socket buffer: fuzzing makes it say a lot (its log goes to a file,
    see conftest.Vehicle, so it never blocks on a full pipe)."""
    with running_vehicle(speedup=10.0, extra=["--dialect", dialect, *extra]) as v:
        # A telemetry flood must not overflow our socket while the test thinks (default: ~200 datagrams).
        v.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        yield v


# ------------------------------------------------------------------------- the new commands
NEW_COMMANDS = {
    M.MAV_CMD_DO_REPOSITION: "DO_REPOSITION",
    M.MAV_CMD_MISSION_START: "MISSION_START",
    M.MAV_CMD_DO_SET_MISSION_CURRENT: "DO_SET_MISSION_CURRENT",
    M.MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
}
PLAUSIBLE_PARAMS = (0, 1, 2, 3, 4, 5, -1, -2, 47.3977, 8.5456, 488.0, 520.0, 83000.0, 83001.0)


def mission_accepts_current(dialect: str, n: int, seq: int) -> bool:
    """MISSION_SET_CURRENT semantics: on ArduPilot seq 0 (home) selects item 1 if there is one."""
    return 0 <= seq < n and (dialect == "px4" or seq != 0 or n >= 2)


def expected_ground_result(dialect: str, command: int, p, command_int: bool, mission_n: int) -> int:
    """The MAV_RESULT of one of the new commands on a vehicle that is disarmed with a position fix."""
    not_flying = TEMP_REJECTED if dialect == "px4" else FAILED
    if command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return not_flying
    if command == M.MAV_CMD_DO_CHANGE_SPEED:
        speed = p[1]
        return ACCEPTED if (math.isfinite(speed) and speed > 0) or speed in (-1.0, -2.0) else DENIED
    if command == M.MAV_CMD_DO_SET_MISSION_CURRENT:
        ok = math.isfinite(p[0]) and mission_accepts_current(dialect, mission_n, int(p[0]))
        return ACCEPTED if ok else DENIED
    if command == M.MAV_CMD_MISSION_START:
        if mission_n <= (1 if dialect == "ardupilot" else 0):
            return DENIED if dialect == "px4" else FAILED
        if math.isfinite(p[0]) and p[0] > 0 and not mission_accepts_current(dialect, mission_n, int(p[0])):
            return DENIED
        return ACCEPTED
    assert command == M.MAV_CMD_DO_REPOSITION
    lat, lon, alt = p[4], p[5], p[6]
    if command_int:
        lat, lon = lat * 1e-7, lon * 1e-7
    if math.isnan(lat) or math.isnan(lon) or (lat == 0 and lon == 0):
        lat, lon = 47.4, 8.5  # "here"
    alt = 500.0 if math.isnan(alt) else alt
    bad = not all(math.isfinite(x) for x in (lat, lon, alt)) or abs(lat) > 90 or abs(lon) > 180
    if dialect == "ardupilot" and abs(p[6]) > 83000.0:
        bad = True  # ArduCopter: LOCATION_ALT_MAX_M
    return DENIED if bad else not_flying


def valid_mission(dialect: str) -> list[tuple]:
    """(frame, command, p1..p4, x, y, z) of a three-item mission near PX4 SITL's home."""
    lat, lon = 473977420, 85455940
    return [
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 22, 0, 0, 0, 0, lat, lon, 10.0),
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1.0, 0, 0, lat + 2000, lon, 10.0),
        (M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 21, 0, 0, 0, 0, lat + 2000, lon, 0.0),
    ]


def upload(v, ex: Exchange, items: list[tuple], mission_type: int = 0) -> int:
    """A plain MISSION_ITEM_INT upload; returns the final MISSION_ACK's type."""
    mav = v.conn.mav
    data = mav.mission_count_encode(v.sysid, 1, len(items), mission_type).pack(mav)
    for _ in range(len(items) + 1):
        replies = ex(data, keep={"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})
        ack = [m for m in replies if m.get_type() == "MISSION_ACK"]
        if ack:
            return ack[0].type
        seq = replies[-1].seq
        frame, command, p1, p2, p3, p4, x, y, z = items[seq]
        data = mav.mission_item_int_encode(
            v.sysid, 1, seq, frame, command, 0, 1, p1, p2, p3, p4, x, y, z, mission_type
        ).pack(mav)
    raise AssertionError("the upload never ended")


def _command_frame(mav, rng, sysid, command, p, command_int, frame):
    if command_int:
        return mav.command_int_encode(
            sysid, 1, frame, command, 0, 0, *p[:4], int(p[4]), int(p[5]), p[6]
        ).pack(mav)
    return mav.command_long_encode(sysid, 1, command, 0, *p).pack(mav)


def _random_new_command(rng: random.Random):
    command = rng.choice(list(NEW_COMMANDS))
    command_int = rng.random() < 0.5
    p = [hostile(rng, PLAUSIBLE_PARAMS) for _ in range(7)]
    if command_int:
        p[4] = rng.choice(INT32_EDGES) if rng.random() < 0.6 else rng.randint(-(2**31), 2**31 - 1)
        p[5] = rng.choice(INT32_EDGES) if rng.random() < 0.6 else rng.randint(-(2**31), 2**31 - 1)
    frame = rng.choice((0, 3, 5, 6, 2, 1, 11, 255))
    return command, command_int, p, frame


@pytest.mark.parametrize("dialect", DIALECTS)
def test_new_commands_with_hostile_params_get_one_right_ack_and_never_fly_by_themselves(dialect):
    """DO_REPOSITION, MISSION_START, DO_SET_MISSION_CURRENT, DO_CHANGE_SPEED and RTL as COMMAND_LONG
    and COMMAND_INT with NaN/inf/huge params: on the ground each gets exactly one COMMAND_ACK with
    the result the dialect gives, none arms or lifts the vehicle; in flight none breaks it."""
    rng = random.Random(192)
    with fuzz_vehicle(dialect) as v:
        v.wait_fix()
        ex = Exchange(v)
        mav = v.conn.mav
        mission_n, foreign = 0, 0
        for k in range(360):
            if k == 180:
                assert upload(v, ex, valid_mission(dialect)) == 0
                mission_n = 3
            command, command_int, p, frame = _random_new_command(rng)
            target = v.sysid if rng.random() < 0.9 else other_sysid(rng, v.sysid)
            acks = ex(_command_frame(mav, rng, target, command, p, command_int, frame), keep={"COMMAND_ACK"})
            form = "COMMAND_INT" if command_int else "COMMAND_LONG"
            if target != v.sysid:
                foreign += 1
                fuzzed(dialect, f"{form} {NEW_COMMANDS[command]} for another system")
                assert acks == [], "answered a command addressed to another system"
                continue
            fuzzed(dialect, f"{form} {NEW_COMMANDS[command]}, hostile params (on the ground)")
            assert len(acks) == 1 and acks[0].command == command, (command, p, acks)
            want = expected_ground_result(dialect, command, p, command_int, mission_n)
            assert acks[0].result == want, (NEW_COMMANDS[command], form, frame, p, acks[0].result, want)
        hb = v.recv("HEARTBEAT", 3.0)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "armed by itself"
        assert v.recv("EXTENDED_SYS_STATE", 3.0).landed_state == M.MAV_LANDED_STATE_ON_GROUND
        assert abs(v.recv("LOCAL_POSITION_NED", 3.0).z) < 0.5, "took off by itself"
        status = v.recv("SYS_STATUS", 3.0)
        assert status.errors_count3 == 0 and status.errors_count2 >= foreign

        # In flight: the same inputs change what the vehicle does, never whether it works.
        if dialect == "ardupilot":
            assert v.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 0).result == ACCEPTED  # GUIDED
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        takeoff_alt = 5.0 if dialect == "ardupilot" else 493.0
        assert v.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, takeoff_alt).result == ACCEPTED
        assert v.recv("EXTENDED_SYS_STATE", 10.0, lambda m: m.landed_state == M.MAV_LANDED_STATE_IN_AIR)
        for _ in range(80):
            command, command_int, p, frame = _random_new_command(rng)
            acks = ex(_command_frame(mav, rng, v.sysid, command, p, command_int, frame), keep={"COMMAND_ACK"})
            form = "COMMAND_INT" if command_int else "COMMAND_LONG"
            fuzzed(dialect, f"{form} {NEW_COMMANDS[command]}, hostile params (in flight)")
            assert len(acks) == 1 and acks[0].result in MAV_RESULTS, (command, p, acks)
            if (
                command == M.MAV_CMD_DO_REPOSITION
                and expected_ground_result(dialect, command, p, command_int, mission_n) == DENIED
            ):
                assert acks[0].result == DENIED, ("reposition out of range accepted", form, p)
        assert v.alive()
        lpn, att = v.recv("LOCAL_POSITION_NED", 3.0), v.recv("ATTITUDE", 3.0)
        assert all(math.isfinite(x) for x in (lpn.x, lpn.y, lpn.z, lpn.vx, att.roll, att.pitch, att.yaw))
        assert internal_errors(v) == 0


# ------------------------------------------------------------------------- mission protocol
MISSION_CMDS = {0: (16, 17, 19, 20, 21, 22, 177, 178), 1: (5000, 5001, 5002, 5003, 5004), 2: (5100,)}
LOCATED = frozenset((16, 17, 19, 21, 22, 5000, 5001, 5002, 5003, 5004, 5100))
NO_ALTITUDE = frozenset((5001, 5002, 5003, 5004))
POSITION_FRAMES = (0, 3, 5, 6)
GLOBAL_FRAMES = frozenset((0, 3, 5, 6, 10, 11))
LOCAL_FRAMES = frozenset((1, 4, 7, 8, 9, 12, 20, 21))
OTHER_CMDS = (0, 1, 84, 183, 189, 300, 31000, 65535)
FRAMES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 20, 21, 37, 255)
MIS_ACCEPTED, MIS_ERROR, MIS_UNSUPPORTED, MIS_NO_SPACE = 0, 1, 3, 4
MIS_INVALID_SEQUENCE, MIS_DENIED, MIS_CANCELLED = 13, 14, 15
CAPACITY = 500
MISSION_FUZZ_STEPS = 1000
MISSION_ANSWERS = frozenset(
    (
        "MISSION_ACK",
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_COUNT",
        "MISSION_ITEM",
        "MISSION_ITEM_INT",
    )
)


def item_int_fields(g) -> tuple:
    """A downloaded MISSION_ITEM_INT in the order of `Item.stored`."""
    return (g.frame, g.command, g.autocontinue, g.param1, g.param2, g.param3, g.param4, g.x, g.y, g.z,
            g.mission_type)  # fmt: skip


def to_int32(v: float, scale: float) -> int:
    """A legacy MISSION_ITEM's float x/y as the MISSION_ITEM_INT field (NaN: unset; saturating)."""
    if math.isnan(v):
        return 0
    if math.isinf(v):
        return 2**31 - 1 if v > 0 else -(2**31)
    return max(-(2**31), min(2**31 - 1, round(v * scale)))


class Item:
    """One fuzzed mission item, in MISSION_ITEM_INT or legacy MISSION_ITEM form."""

    FIELDS = (
        "seq",
        "frame",
        "command",
        "current",
        "autocontinue",
        "p1",
        "p2",
        "p3",
        "p4",
        "x",
        "y",
        "z",
        "mt",
    )

    def __init__(self, **kw) -> None:
        self.legacy = kw.pop("legacy", False)
        for name in self.FIELDS:
            setattr(self, name, kw[name])

    def message(self, mav, target: int, comp: int):
        encode = mav.mission_item_encode if self.legacy else mav.mission_item_int_encode
        return encode(target, comp, self.seq, self.frame, self.command, self.current, self.autocontinue,
                      self.p1, self.p2, self.p3, self.p4, self.x, self.y, self.z, self.mt)  # fmt: skip

    def stored(self, dialect: str) -> tuple:
        """What a download must return for it (MISSION_ITEM_INT fields, float32 values)."""
        x, y = self.x, self.y
        if self.legacy:
            scale = 1e7 if self.frame in GLOBAL_FRAMES else 1e4 if self.frame in LOCAL_FRAMES else 1.0
            x, y = to_int32(f32(x), scale), to_int32(f32(y), scale)
        autocontinue = 1 if dialect == "ardupilot" else self.autocontinue
        params = tuple(f32(p) for p in (self.p1, self.p2, self.p3, self.p4))
        return (self.frame, self.command, autocontinue, *params, x, y, f32(self.z), self.mt)

    def must_be_refused(self, mt: int, dialect: str) -> str:
        """A reason the vehicle may not store this item in a mission_type `mt` list ('' if none found)."""
        cmd, params, z = self.command, [f32(p) for p in (self.p1, self.p2, self.p3, self.p4)], f32(self.z)
        if self.mt != mt or cmd not in MISSION_CMDS[mt]:
            return "command or mission type"
        if any(math.isinf(p) for p in params):
            return "infinite param"
        if dialect == "ardupilot" and any(
            math.isnan(p) for i, p in enumerate(params) if not (i == 3 and cmd in (16, 21, 22))
        ):
            return "NaN param (ArduPilot)"
        if cmd in LOCATED:
            if self.frame not in POSITION_FRAMES:
                return "frame"
            if self.legacy:
                lat, lon = f32(self.x), f32(self.y)
                if math.isinf(lat) or math.isinf(lon):
                    return "infinite latitude/longitude"
                x, y = to_int32(lat, 1e7), to_int32(lon, 1e7)
            else:
                x, y = self.x, self.y
            if abs(x) > 900_000_000 or abs(y) > 1_800_000_000:
                return "latitude/longitude out of range"
            if cmd not in NO_ALTITUDE and not math.isfinite(z):
                return "altitude not finite"
            if cmd not in NO_ALTITUDE and dialect == "ardupilot" and abs(z) >= 83000:
                return "altitude beyond LOCATION_ALT_MAX_M (ArduPilot)"
        p1, p2 = params[0], params[1]
        if cmd == 16 and (p1 < 0 or p2 < 0) or cmd == 19 and p1 < 0:
            return "negative time or radius"
        if cmd == 178 and p2 < 0 and p2 not in (-1.0, -2.0):
            return "negative speed"
        if cmd in (5003, 5004) and not p1 > 0 and dialect == "ardupilot":
            return "circle radius (ArduPilot; PX4 stores it and leaves it out of the fence)"
        return ""


def base_item(rng: random.Random, mt: int, seq: int) -> Item:
    lat, lon = 473977420 + rng.randint(-20000, 20000), 85455940 + rng.randint(-20000, 20000)
    frame, p, z = rng.choice((6, 6, 3, 5, 0)), [0.0, 0.0, 0.0, 0.0], rng.uniform(5, 60)
    if mt == 0:
        command = rng.choice((16, 16, 19, 21, 22, 178, 20))
        if command == 19:
            p[0] = 5.0
        if command in (178, 20):
            frame, lat, lon, z, p = 2, 0, 0, 0.0, [1.0, 5.0, -1.0, 0.0]
    elif mt == 1:
        command = rng.choice((5003, 5004, 5000))
        p[0] = rng.uniform(50, 500) if command != 5000 else 0.0
    else:
        command = 5100
    return Item(seq=seq, frame=frame, command=command, current=0, autocontinue=1, p1=p[0], p2=p[1],
                p3=p[2], p4=p[3], x=lat, y=lon, z=z, mt=mt)  # fmt: skip


def mutate(rng: random.Random, it: Item, rate: float = 0.12) -> Item:
    if rng.random() < 0.3:  # the legacy float form: x/y in degrees
        it.legacy = True
        scale = 1e7 if it.frame in GLOBAL_FRAMES else 1e4 if it.frame in LOCAL_FRAMES else 1.0
        it.x, it.y = it.x / scale, it.y / scale
    hit = lambda: rng.random() < rate  # noqa: E731
    if hit():
        it.command = rng.choice(MISSION_CMDS[0] + MISSION_CMDS[1] + MISSION_CMDS[2] + OTHER_CMDS)
    if hit():
        it.frame = rng.choice(FRAMES)
    if hit():
        it.current = rng.randint(0, 255)
    if hit():
        it.autocontinue = rng.randint(0, 255)
    for name in ("p1", "p2", "p3", "p4"):
        if hit():
            setattr(it, name, hostile(rng, (0, 1, 3, 5, -1, -2, 100)))
    for name, limit in (("x", 90.0), ("y", 180.0)):
        if hit() or (it.legacy and hit()):  # the legacy float coordinates twice as often
            if it.legacy:
                value = rng.choice(
                    (math.nan, math.inf, -math.inf, math.inf, limit + 1e-3, -limit - 1, 3.4e38)
                )
            else:
                value = rng.choice(INT32_EDGES) if rng.random() < 0.7 else rng.randint(-(2**31), 2**31 - 1)
            setattr(it, name, value)
    if hit():
        it.z = rng.choice(HOSTILE + (83000.0, -83000.0, 82999.0, -1e4))
    if hit():
        it.mt = rng.choice((0, 1, 2, 3, 7, 255))
    return it


class MissionModel:
    """What the vehicle's mission, fence and rally lists hold, driven only by what it acknowledged,
    and the upload in progress; checks every answer against the mission protocol."""

    def __init__(self, dialect: str, sysid: int) -> None:
        self.dialect = dialect
        self.sysid = sysid
        self.lists: dict[int, list[tuple]] = {0: [], 1: [], 2: []}
        self.session = None  # [partner, mission_type, count, items]
        self.finished = None  # (partner, mission_type, last seq, result): a resent last item's answer
        self.timeouts = 0

    @property
    def busy_result(self) -> int:
        return MIS_DENIED if self.dialect == "ardupilot" else MIS_ERROR

    def expected_seq(self) -> int:
        return len(self.session[3]) if self.session else 0

    def split(self, partner, replies):
        """(acks, requests, others) for this partner; a timed-out upload closes the session."""
        acks = [m for m in replies if m.get_type() == "MISSION_ACK"]
        for a in [a for a in acks if a.type == MIS_CANCELLED]:
            assert self.session is not None, f"upload cancelled with none in progress: {a}"
            assert (a.target_system, a.target_component) == self.session[0]
            self.session, self.timeouts = None, self.timeouts + 1
            acks.remove(a)
        requests = [m for m in replies if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        others = [
            m
            for m in replies
            if m.get_type() not in ("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT")
        ]
        return [(a.target_system, a.target_component, a.type, a.mission_type) for a in acks], requests, others

    def requested(self, requests, seq: int) -> bool:
        return any(r.seq == seq and r.mission_type == self.session[1] for r in requests)


def _mission_step(v, ex: Exchange, model: MissionModel, mavs: dict, rng: random.Random, dialect: str):
    """One random mission-protocol message and the check of the vehicle's answer."""
    partner = rng.choice([(255, 190)] * 6 + [(254, 190), (255, 1)])
    mav = mavs[partner]
    session = model.session
    foreign = rng.random() < 0.12
    target = rng.choice([v.sysid] * 9 + [0])
    comp = rng.choice((1, 1, 1, 0))
    if foreign:
        if rng.random() < 0.5:
            target = other_sysid(rng, v.sysid)
        else:
            comp = rng.choice([c for c in range(2, 256) if c != 190])
    mt = rng.choice((0, 0, 1, 2)) if rng.random() < 0.9 else rng.choice((3, 7, 255))
    action = rng.choices(
        ("count", "item", "request", "request_list", "ack", "clear_all", "set_current"),
        (12, 50, 10, 5, 7, 5, 5),
    )[0]
    if action == "item" and session is not None and rng.random() < 0.85:
        partner, mav, mt = session[0], mavs[session[0]], session[1]
    item = None
    if action == "count":
        count = rng.choice((1, 1, 2, 2, 3, 4, 0, 501, 65535))
        msg = mav.mission_count_encode(target, comp, count, mt)
    elif action == "item":
        expected = model.expected_seq()
        seq = rng.choices((expected, max(0, expected - 1), rng.randint(0, 6), 65535), (70, 10, 15, 5))[0]
        item = mutate(rng, base_item(rng, mt if mt in (0, 1, 2) else 0, seq))
        msg = item.message(mav, target, comp)
    elif action == "request":
        seq = rng.choice((0, 1, 2, 3, 4, 65535))
        encode = mav.mission_request_int_encode if rng.random() < 0.7 else mav.mission_request_encode
        msg = encode(target, comp, seq, mt)
    elif action == "request_list":
        msg = mav.mission_request_list_encode(target, comp, mt)
    elif action == "ack":
        result = rng.choice((MIS_ACCEPTED, MIS_UNSUPPORTED, MIS_CANCELLED, MIS_ERROR, 13, 255))
        msg = mav.mission_ack_encode(target, comp, result, mt)
    elif action == "clear_all":
        mt = rng.choice((0, 1, 2, 255, 5))
        msg = mav.mission_clear_all_encode(target, comp, mt)
    else:
        msg = mav.mission_set_current_encode(target, comp, rng.choice((0, 1, 2, 3, 65535)))
    kind = msg.get_type() + (", legacy" if item is not None and item.legacy else "")
    replies = ex(msg.pack(mav), keep=MISSION_ANSWERS)
    timeouts = model.timeouts
    acks, requests, others = model.split(partner, replies)
    if model.timeouts != timeouts:
        fuzzed(dialect, f"{kind} (answer not checked: an upload timed out meanwhile)")
        return
    if foreign:
        fuzzed(dialect, f"{kind} for another system or component")
        assert acks == [] and others == [], ("answered a message for another system", msg, replies)
        assert all(session and (r.target_system, r.target_component) == session[0] for r in requests)
        return
    fuzzed(dialect, kind + ("" if item is None else ", mutated item"))
    p = partner
    if action == "count":
        if mt not in (0, 1, 2):
            assert acks == [(*p, MIS_UNSUPPORTED, mt)], (msg, replies)
        elif session is not None and session[0] != p:
            assert acks == [(*p, model.busy_result, mt)], (msg, replies)
        else:
            model.session, model.finished = None, None
            if count > CAPACITY:
                assert acks == [(*p, MIS_NO_SPACE, mt)], (msg, replies)
            elif count == 0:
                assert acks == [(*p, MIS_ACCEPTED, mt)], (msg, replies)
                model.lists[mt] = []
            else:
                assert acks == [] and requests and requests[-1].seq == 0 and requests[-1].mission_type == mt
                model.session = [p, mt, count, []]
    elif action == "item":
        m, s = item.mt, item.seq
        if m not in (0, 1, 2):
            assert acks == [(*p, MIS_UNSUPPORTED, m)], (msg, replies)
        elif session is None:
            done = model.finished
            want = done[3] if done is not None and done[:3] == (p, m, s) else MIS_ERROR
            assert acks == [(*p, want, m)], (msg, replies, done)
        elif session[0] != p:
            assert acks == [(*p, model.busy_result, m)], (msg, replies)
        elif m != session[1]:
            assert acks == [(*p, MIS_ERROR, session[1])], (msg, replies)
            model.session, model.finished = None, (p, session[1], s, MIS_ERROR)
        elif s != len(session[3]):
            if s == len(session[3]) - 1:
                assert acks == [] and model.requested(requests, s + 1), (msg, replies)
            elif dialect == "ardupilot":
                assert acks == [(*p, MIS_INVALID_SEQUENCE, m)], (msg, replies)
            else:
                assert acks == [], (msg, replies)
        else:
            refused = item.must_be_refused(m, dialect)
            last = s + 1 == session[2]
            if acks:
                assert len(acks) == 1 and acks[0][:2] == p and acks[0][3] == m, (msg, replies)
                result = acks[0][2]
                model.session, model.finished = None, (p, m, s, result)
                if result == MIS_ACCEPTED:
                    assert last and not refused, ("stored an item it must refuse", refused, vars(item))
                    model.lists[m] = session[3] + [item.stored(dialect)]
                else:
                    assert result in range(1, 15), (msg, replies)
            else:
                assert not last and model.requested(requests, s + 1), (msg, replies)
                assert not refused, ("accepted an item it must refuse", refused, vars(item))
                session[3].append(item.stored(dialect))
    elif action == "ack":
        if session is not None and session[0] == p and mt == session[1]:
            if msg.type == MIS_UNSUPPORTED:
                assert model.requested(requests, len(session[3])), (msg, replies)
            elif msg.type == MIS_CANCELLED:
                model.session = None
        assert acks == [] and others == [], (msg, replies)
    elif action == "clear_all":
        types = (0, 1, 2) if mt == 255 else (mt,)
        if mt not in (0, 1, 2, 255):
            assert acks == [(*p, MIS_UNSUPPORTED, mt)], (msg, replies)
        elif session is not None and session[1] in types:
            assert acks == [(*p, MIS_ERROR, mt)], (msg, replies)
        else:
            assert acks == [(*p, MIS_ACCEPTED, mt)], (msg, replies)
            for t in types:
                model.lists[t] = []
            model.finished = None
    elif action == "request_list":
        if mt not in (0, 1, 2):
            assert acks == [(*p, MIS_UNSUPPORTED, mt)], (msg, replies)
        elif session is not None and session[1] == mt:
            assert acks == [(*p, MIS_DENIED, mt)], (msg, replies)
        else:
            assert acks == [] and [(o.count, o.mission_type) for o in others] == [(len(model.lists[mt]), mt)]
    elif action == "request":
        if mt not in (0, 1, 2):
            assert acks == [(*p, MIS_UNSUPPORTED, mt)], (msg, replies)
        elif session is not None and session[1] == mt:
            assert acks == [(*p, MIS_DENIED, mt)], (msg, replies)
        elif msg.seq < len(model.lists[mt]) or (dialect == "ardupilot" and mt == 0 and msg.seq == 0):
            form = "MISSION_ITEM_INT" if msg.get_type() == "MISSION_REQUEST_INT" else "MISSION_ITEM"
            assert acks == [] and len(others) == 1 and others[0].get_type() == form, (msg, replies)
            got = others[0]
            assert (got.seq, got.mission_type, got.target_system) == (msg.seq, mt, p[0])
            home = dialect == "ardupilot" and mt == 0 and msg.seq == 0
            if form == "MISSION_ITEM_INT" and not home:
                fields = item_int_fields(got)
                want = model.lists[mt][msg.seq]
                assert all(same(a, b) for a, b in zip(fields, want)), ("download differs", fields, want)
        else:
            assert acks == [(*p, MIS_INVALID_SEQUENCE, mt)], (msg, replies)
    else:  # MISSION_SET_CURRENT answers with MISSION_CURRENT (streamed anyway), nothing else
        assert acks == [] and others == [], (msg, replies)
    # Requests go only to the uploader (a new one, or the old one's retry before it ended).
    uploaders = {s[0] for s in (session, model.session) if s is not None}
    assert all((r.target_system, r.target_component) in uploaders for r in requests), (msg, replies)


@pytest.mark.parametrize("dialect", DIALECTS)
def test_mission_protocol_fuzz_keeps_the_lists_consistent_and_a_valid_upload_works(dialect):
    """Random well-formed mission messages (counts, items with random commands, frames, NaN/inf/huge
    params and coordinates, random seq, requests, acks, clears, set-current, foreign targets and a
    second uploader), each answer checked against the protocol, the lists checked against what the
    vehicle acknowledged; then the vehicle still answers and a normal upload round-trips."""
    rng = random.Random(f"mission {dialect}")
    with fuzz_vehicle(dialect) as v:
        v.wait_fix()
        ex = Exchange(v)
        model = MissionModel(dialect, v.sysid)
        mavs = {
            p: mavlink2.MAVLink(None, srcSystem=p[0], srcComponent=p[1])
            for p in ((255, 190), (254, 190), (255, 1))
        }
        stored = 0
        for _ in range(MISSION_FUZZ_STEPS):
            before = {t: len(items) for t, items in model.lists.items()}
            _mission_step(v, ex, model, mavs, rng, dialect)
            stored += sum(1 for t, items in model.lists.items() if items and len(items) != before[t])
        assert stored > 5, "the fuzz never completed an upload: it tests only refusals"
        # End any upload, then read every list back: exactly what the vehicle acknowledged.
        if model.session is not None:
            p, mt = model.session[:2]
            ex(mavs[p].mission_ack_encode(v.sysid, 1, MIS_CANCELLED, mt).pack(mavs[p]))
            model.session = None
        gcs = mavs[(255, 190)]
        for mt in (0, 1, 2):
            replies = ex(gcs.mission_request_list_encode(v.sysid, 1, mt).pack(gcs), keep={"MISSION_COUNT"})
            assert [r.count for r in replies] == [len(model.lists[mt])]
            for seq in range(1 if dialect == "ardupilot" and mt == 0 else 0, len(model.lists[mt])):
                got = ex(
                    gcs.mission_request_int_encode(v.sysid, 1, seq, mt).pack(gcs), keep={"MISSION_ITEM_INT"}
                )
                g = got[0]
                fields = item_int_fields(g)
                assert all(same(a, b) for a, b in zip(fields, model.lists[mt][seq])), (mt, seq, fields)
            ex(gcs.mission_ack_encode(v.sysid, 1, MIS_ACCEPTED, mt).pack(gcs))
        # Alive, answering, no internal error, and a normal upload still works and reads back equal.
        assert v.alive() and v.recv("HEARTBEAT", 3.0) is not None
        status = v.recv("SYS_STATUS", 3.0)
        assert status.errors_count3 == 0
        items = valid_mission(dialect)
        assert upload(v, ex, items) == MIS_ACCEPTED
        for seq in range(1 if dialect == "ardupilot" else 0, 3):
            g = ex(gcs.mission_request_int_encode(v.sysid, 1, seq, 0).pack(gcs), keep={"MISSION_ITEM_INT"})[0]
            frame, command, _, p2, _, _, x, y, z = items[seq]
            assert (g.frame, g.command, g.param2, g.x, g.y, g.z) == (frame, command, p2, x, y, z)
        assert internal_errors(v) == 0
        print(f"{dialect}: {stored} lists stored, {model.timeouts} upload timeouts")


# ------------------------------------------------------------------------- parameters
REAL32 = M.MAV_PARAM_TYPE_REAL32


def wire_to_value(wire: float, param_type: int, dialect: str) -> float:
    """What a PARAM_SET/PARAM_VALUE float means: PX4 carries integers bit-wise, ArduPilot C-cast."""
    wire = f32(wire)
    if param_type != REAL32 and dialect == "px4":
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return wire


def value_to_wire(value: int, dialect: str) -> float:
    if dialect == "px4":
        return struct.unpack("<f", struct.pack("<i", value))[0]
    return float(value)


def _random_param_set(rng: random.Random, defs: dict, dialect: str):
    """(raw param_id bytes, the name the vehicle will read or None if unknown, wire value, kind)."""
    name = rng.choice(sorted(defs))
    r = rng.random()
    if r < 0.6:
        raw, kind = name.encode(), "valid name"
    elif r < 0.65:
        raw, kind = (
            name.encode() + b"\x00" + bytes(rng.getrandbits(8) for _ in range(15 - len(name))),
            "valid name",
        )
        raw = raw[:16]
    else:
        raw = rng.choice(
            (
                name.lower().encode(),
                name.encode()[:-1],
                (name + "X").encode()[:16],
                b" " + name.encode()[:15],
                b"",
                bytes(
                    rng.choice(b"ABCDEFGHIJKLMNOPQRSTUVWXYZ_0123456789") for _ in range(rng.randint(1, 16))
                ),
                bytes(rng.randint(0x80, 0xFF) for _ in range(rng.randint(1, 16))),
            )
        )
        kind = "unknown name"
        name = raw.split(b"\x00", 1)[0].decode("ascii", "replace")
        if name in defs:
            kind = "valid name"
        else:
            name = None
    d = defs[name] if name is not None else defs[rng.choice(sorted(defs))]
    lo, hi = d.minimum, d.maximum
    if d.param_type == REAL32:
        wire = rng.choice(
            (
                rng.uniform(lo, hi),
                rng.uniform(lo, hi),
                lo,
                hi,
                hi + max(1.0, abs(hi)) * 1e-3,
                lo - 1.0,
                rng.choice(HOSTILE),
                rng.choice(HOSTILE),
                rng.uniform(-1e6, 1e6),
            )
        )
    elif rng.random() < 0.75:  # an integer in the dialect's encoding
        value = rng.choice(
            (rng.randint(int(lo), int(hi)), int(lo), int(hi), int(lo) - 1, int(hi) + 1, -(2**31))
        )
        wire = value_to_wire(max(-(2**31), min(2**31 - 1, value)), dialect)
        kind += ", integer"
    else:  # the other dialect's encoding, a fraction or a special float
        value = rng.randint(int(lo), int(hi))
        other = "ardupilot" if dialect == "px4" else "px4"
        wire = rng.choice((value_to_wire(value, other), value + 0.5, rng.choice(HOSTILE)))
        kind += ", integer in a foreign encoding or non-integral"
    return raw, name, wire, kind


@pytest.mark.parametrize("dialect", DIALECTS)
def test_param_set_fuzz_echoes_every_one_and_never_accepts_out_of_range(dialect):
    """Random PARAM_SETs (valid and unknown names, NaN/inf/out-of-range values, both encodings):
    each one for a known parameter is answered by exactly one PARAM_VALUE carrying the new value
    if it is valid and the unchanged value if not; unknown names and foreign targets get nothing."""
    rng = random.Random(f"params {dialect}")
    defs = {d.name: d for d in param_definitions(dialect, "quad")}
    with fuzz_vehicle(dialect) as v:
        ex = Exchange(v)
        mav = v.conn.mav
        listing = ex(mav.param_request_list_encode(v.sysid, 1).pack(mav), keep={"PARAM_VALUE"})
        values = {m.param_id: wire_to_value(m.param_value, m.param_type, dialect) for m in listing}
        assert set(values) == set(defs)
        index = {m.param_id: m.param_index for m in listing}
        accepted = refused = 0
        for _ in range(500):
            raw, name, wire, kind = _random_param_set(rng, defs, dialect)
            foreign = rng.random() < 0.08
            target = other_sysid(rng, v.sysid) if foreign else rng.choice((v.sysid,) * 9 + (0,))
            ptype = (
                defs[name].param_type if name and rng.random() < 0.8 else rng.choice((1, 2, 4, 6, 9, 0, 77))
            )
            echoes = ex(mav.param_set_encode(target, 1, raw, wire, ptype).pack(mav), keep={"PARAM_VALUE"})
            if foreign or name is None:
                fuzzed(dialect, f"PARAM_SET {kind}" + (", for another system" if foreign else ""))
                assert echoes == [], (raw, wire, echoes)
                continue
            fuzzed(dialect, f"PARAM_SET {kind}")
            d = defs[name]
            assert len(echoes) == 1, (name, wire, echoes)
            echo = echoes[0]
            assert (echo.param_id, echo.param_type, echo.param_index, echo.param_count) == (
                name,
                d.param_type,
                index[name],
                len(defs),
            )
            want = wire_to_value(wire, d.param_type, dialect)
            valid = math.isfinite(want) and d.minimum <= want <= d.maximum
            valid = valid and (d.param_type == REAL32 or want == int(want))
            got = wire_to_value(echo.param_value, echo.param_type, dialect)
            if valid:
                accepted += 1
                assert got == want, (name, wire, want, got)
            else:
                refused += 1
                assert same(got, values[name]), ("a refused PARAM_SET changed the value", name, wire, got)
            values[name] = got
            if name == "SYSID_THISMAV" and got != v.sysid:  # the vehicle now answers to the new id
                v.sysid = v.conn.target_system = int(got)
        assert accepted > 50 and refused > 50, (accepted, refused)
        listing = ex(mav.param_request_list_encode(v.sysid, 1).pack(mav), keep={"PARAM_VALUE"})
        for m in listing:
            d, value = defs[m.param_id], wire_to_value(m.param_value, m.param_type, dialect)
            assert d.minimum <= value <= d.maximum and same(value, values[m.param_id]), (m.param_id, value)
        assert len(listing) == len(defs)
        assert internal_errors(v) == 0
        print(f"{dialect}: {accepted} PARAM_SETs accepted, {refused} refused")


# ------------------------------------------------------------------------- stream requests
MSG_IDS = ENCODABLE_IDS + (22, 76, 253, 65535, 2**24 - 1)


def _expected_interval_result(msg_id: float, interval: float) -> int:
    ok = math.isfinite(msg_id) and math.isfinite(interval) and int(msg_id) in ENCODABLE_IDS
    return ACCEPTED if ok else DENIED


@pytest.mark.parametrize("dialect", DIALECTS)
def test_stream_requests_fuzz_is_answered_right_and_never_stalls_the_vehicle(dialect):
    """Random REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL and REQUEST_MESSAGE ids and rates (NaN, inf,
    negative, 1 us, 1e38 us): every command gets one ACK with the right result and a requested
    message follows an ACCEPTED; the vehicle keeps real time through the flood, and afterwards
    streams its defaults again."""
    rng = random.Random(f"streams {dialect}")
    ids_hostile = (-1.0, -0.5, 0.5, math.nan, math.inf, -math.inf, 1e38, 3.4e38, 2.0**31)
    intervals = (-1.0, 0.0, 1.0, 1e-45, 1000.0, 50000.0, 1e6, 1e38, -5.0, math.nan, math.inf, -math.inf)
    with fuzz_vehicle(dialect) as v:
        v.wait_fix()
        ex = Exchange(v)
        mav = v.conn.mav
        for _ in range(300):
            action = rng.choice(("data_stream", "interval", "interval", "request", "request"))
            foreign = rng.random() < 0.08
            target = other_sysid(rng, v.sysid) if foreign else v.sysid
            suffix = ", for another system" if foreign else ""
            if action == "data_stream":
                stream_id = rng.choice(tuple(range(13)) + (rng.randint(13, 255),))
                rate = rng.choice((0, 1, 2, 4, 10, 50, 65535, rng.randint(0, 65535)))
                data = mav.request_data_stream_encode(
                    target, 1, stream_id, rate, rng.choice((0, 1, 1, 2, 255))
                )
                assert ex(data.pack(mav), keep={"COMMAND_ACK"}) == []
                fuzzed(dialect, "REQUEST_DATA_STREAM, random stream id/rate/start_stop" + suffix)
                continue
            command = M.MAV_CMD_SET_MESSAGE_INTERVAL if action == "interval" else M.MAV_CMD_REQUEST_MESSAGE
            msg_id = float(rng.choice(MSG_IDS)) if rng.random() < 0.7 else rng.choice(ids_hostile)
            p = [msg_id, rng.choice(intervals)] + [hostile(rng) for _ in range(5)]
            command_int = rng.random() < 0.3
            if command_int:
                x, y = rng.choice(INT32_EDGES), rng.choice(INT32_EDGES)
                data = mav.command_int_encode(target, 1, 0, command, 0, 0, *p[:4], x, y, p[6])
            else:
                data = mav.command_long_encode(target, 1, command, 0, *p)
            name = "SET_MESSAGE_INTERVAL" if action == "interval" else "REQUEST_MESSAGE"
            fuzzed(
                dialect,
                f"{'COMMAND_INT' if command_int else 'COMMAND_LONG'} {name}, random id/interval{suffix}",
            )
            wanted = None
            if action == "request" and math.isfinite(msg_id) and int(msg_id) in ENCODABLE_IDS:
                wanted = mavlink2.mavlink_map[int(msg_id)].msgname
            replies = ex(data.pack(mav), keep={"COMMAND_ACK"} | ({wanted} if wanted else set()))
            acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
            if foreign:
                assert acks == []
                continue
            assert len(acks) == 1 and acks[0].command == command, (name, p, replies)
            if action == "interval":
                assert acks[0].result == _expected_interval_result(p[0], p[1]), (p, acks[0].result)
            elif wanted is None:
                assert acks[0].result == DENIED, (p, acks[0].result)
            elif acks[0].result == ACCEPTED:  # the message itself, right after its ACK
                assert replies.index(acks[0]) < len(replies) - 1 and replies[-1].get_type() == wanted
            else:  # a message the vehicle has nothing for right now (no setpoint yet: no POSITION_TARGET)
                assert acks[0].result == TEMP_REJECTED and wanted == "POSITION_TARGET_LOCAL_NED", (p, acks)
        # Still in real time while streaming whatever the fuzz left on, then back to the defaults.
        for msg_id in ENCODABLE_IDS:
            assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 0).result == ACCEPTED
        ex(keep=())  # read what the flood left queued, up to now
        t0, boot0 = time.monotonic(), None
        while time.monotonic() - t0 < 1.5:
            att = v.recv("ATTITUDE", 1.0)
            assert att is not None, "ATTITUDE not back at its default rate"
            boot0 = att.time_boot_ms if boot0 is None else boot0
        rate = (att.time_boot_ms - boot0) / 1000.0 / (time.monotonic() - t0)
        assert 0.5 * v.speedup < rate < 1.3 * v.speedup, f"simulated time runs at {rate:.2f}x"
        assert v.recv("HEARTBEAT", 3.0) is not None
        assert internal_errors(v) == 0


# ------------------------------------------------------------------------- frames never acted on
def with_crc_extra(frame: bytes, extra: int) -> bytes:
    """The frame with its checksum computed over another CRC_EXTRA (another message definition)."""
    crc = mavutil.x25crc(frame[1:-2])
    crc.accumulate(bytes([extra]))
    return frame[:-2] + struct.pack("<H", crc.crc)


def with_bogus_signature(frame: bytes, rng: random.Random, extra: int) -> bytes:
    """The frame flagged signed (incompat flag 1), valid CRC, 13 random signature bytes."""
    flagged = bytearray(frame)
    flagged[2] |= 0x01
    crc = mavutil.x25crc(bytes(flagged[1:-2]))
    crc.accumulate(bytes([extra]))
    return bytes(flagged[:-2]) + struct.pack("<H", crc.crc) + bytes(rng.getrandbits(8) for _ in range(13))


def signed_with_random_key(msg, rng: random.Random) -> bytes:
    signer = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    signer.signing.secret_key = bytes(rng.getrandbits(8) for _ in range(32))
    signer.signing.link_id = rng.randint(0, 255)
    signer.signing.timestamp = rng.randint(1, 2**47)
    signer.signing.sign_outgoing = True
    return msg.pack(signer)


@pytest.mark.faults
@pytest.mark.parametrize("dialect", DIALECTS)
def test_frames_with_a_wrong_crc_extra_or_an_unverifiable_signature_are_never_acted_on(dialect):
    """Valid frames of the messages that change something, once with the checksum of another
    message definition (wrong CRC_EXTRA) and once signed (with a random key, or a random
    signature): the vehicle has no key, so none is acted on or answered; the same frames plain
    are (the control)."""
    rng = random.Random(f"crc {dialect}")
    param, new_value = ("MIS_TAKEOFF_ALT", 7.5) if dialect == "px4" else ("FENCE_RADIUS", 500.0)
    guided = (1, 6, 0) if dialect == "px4" else (1, 4, 0)
    with fuzz_vehicle(dialect) as v:
        v.wait_fix()
        ex = Exchange(v)
        assert upload(v, ex, valid_mission(dialect)) == 0
        mode_before = v.recv("HEARTBEAT", 3.0).custom_mode
        comm_before = v.recv("SYS_STATUS", 3.0).errors_comm
        e = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        s = v.sysid
        messages = {
            "COMMAND_LONG arm": e.command_long_encode(s, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
            "COMMAND_INT arm": e.command_int_encode(s, 1, 0, 400, 0, 0, 1, 0, 0, 0, 0, 0, 0),
            "COMMAND_LONG DO_SET_MODE": e.command_long_encode(s, 1, 176, 0, *guided, 0, 0, 0, 0),
            "SET_MODE": e.set_mode_encode(s, 1, guided[1] << (16 if dialect == "px4" else 0)),
            "PARAM_SET": e.param_set_encode(s, 1, param.encode(), new_value, REAL32),
            "MISSION_CLEAR_ALL": e.mission_clear_all_encode(s, 1, 255),
            "MISSION_COUNT 0": e.mission_count_encode(s, 1, 0, 0),
            "MISSION_REQUEST_LIST": e.mission_request_list_encode(s, 1, 0),
            "PARAM_REQUEST_LIST": e.param_request_list_encode(s, 1),
            "PING": e.ping_encode(1, 77, 0, 0),
            "TIMESYNC": e.timesync_encode(0, 12345),
            "COMMAND_LONG REQUEST_MESSAGE": e.command_long_encode(s, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0),
        }
        bad_crc = 0
        for name, msg in messages.items():
            frame = msg.pack(e)
            extras = rng.sample([x for x in range(256) if x != msg.crc_extra], 8)
            variants = [(f"{name}, wrong CRC_EXTRA", with_crc_extra(frame, x)) for x in extras]
            variants += [
                (f"{name}, signed with an unknown key", signed_with_random_key(msg, rng)) for _ in range(3)
            ]
            variants += [
                (f"{name}, random signature", with_bogus_signature(frame, rng, msg.crc_extra))
                for _ in range(2)
            ]
            for kind, data in variants:
                assert ex(data) == [], (kind, "was answered")
                fuzzed(dialect, kind)
            bad_crc += len(extras)
        hb = v.recv("HEARTBEAT", 3.0)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == mode_before
        mav = v.conn.mav
        echo = ex(mav.param_request_read_encode(s, 1, param.encode(), -1).pack(mav), keep={"PARAM_VALUE"})
        assert echo[0].param_value != pytest.approx(new_value)
        count = ex(mav.mission_request_list_encode(s, 1, 0).pack(mav), keep={"MISSION_COUNT"})
        assert count[0].count == 3, "a mission clear was acted on"
        status = v.recv("SYS_STATUS", 3.0, lambda m: m.errors_comm >= comm_before + bad_crc)
        assert status is not None and status.errors_count3 == 0  # each wrong checksum counted as invalid
        # The control: the same frames, plainly encoded, are acted on.
        assert ex(messages["PING"].pack(e), keep={"PING"})[0].seq == 77
        assert ex(messages["COMMAND_LONG arm"].pack(e), keep={"COMMAND_ACK"})[0].result == ACCEPTED


# ------------------------------------------------------------------------- found by the fuzzing
@pytest.mark.parametrize("dialect", DIALECTS)
def test_fuzz_findings_stay_fixed(dialect):
    """A legacy MISSION_ITEM with an infinite latitude/longitude was stored as 'here' (inf -> 0);
    ArduPilot refuses altitudes beyond LOCATION_ALT_MAX_M (83 km) in mission items and
    DO_REPOSITION, which this vehicle accepted; a signed frame was acted on without a key; a
    stream set to a huge interval never came back; TIMESYNC raised inside the vehicle."""
    with fuzz_vehicle(dialect) as v:
        v.wait_fix()
        ex = Exchange(v)
        mav = v.conn.mav
        answers = {"MISSION_ACK", "MISSION_REQUEST_INT", "MISSION_REQUEST", "COMMAND_ACK"}

        def one_item(x, y, z, legacy=True):
            ex(mav.mission_count_encode(v.sysid, 1, 1, 0).pack(mav), keep=answers)
            encode = mav.mission_item_encode if legacy else mav.mission_item_int_encode
            item = encode(v.sysid, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, x, y, z, 0)
            return [m.type for m in ex(item.pack(mav), keep=answers)]

        assert one_item(math.inf, 8.5, 10.0) == [10]  # MAV_MISSION_INVALID_PARAM5_X
        assert one_item(47.4, -math.inf, 10.0) == [11]  # MAV_MISSION_INVALID_PARAM6_Y
        assert one_item(math.nan, math.nan, 10.0) == [0]  # NaN stays "unset": the current position
        high = one_item(473977420, 85455940, 83000.0, legacy=False)
        assert high == ([12] if dialect == "ardupilot" else [0])  # MAV_MISSION_INVALID_PARAM7 on ArduPilot
        reposition = v.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, 47.4, 8.5, 83001.0).result
        assert reposition == (DENIED if dialect == "ardupilot" else TEMP_REJECTED)  # PX4: not flying
        signer = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        signer.signing.secret_key, signer.signing.sign_outgoing = bytes(range(32)), True
        arm = signer.command_long_encode(v.sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert ex(arm.pack(signer), keep=answers) == []
        assert not v.recv("HEARTBEAT", 3.0).base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        # A stream given a huge interval could never be brought back: the old due time was kept.
        assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 1e38).result == ACCEPTED
        ex(keep=())
        assert v.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 0).result == ACCEPTED
        assert v.recv("ATTITUDE", 1.0) is not None
        # TIMESYNC was an internal error with pymavlink releases whose TIMESYNC has no target fields.
        replies = ex(mav.timesync_encode(0, 12345).pack(mav), keep={"TIMESYNC"})
        assert [m.ts1 for m in replies] == [12345] and replies[0].tc1 > 0
        assert internal_errors(v) == 0


def test_mission_protocol_follows_a_sysid_change():
    """ArduPilot's SYSID_THISMAV takes effect at once: the mission protocol answered to the old id
    only, so missions could no longer be uploaded or read after a change; and a message to the new
    id right after the PARAM_VALUE echo was dropped (the change applied a frame later)."""
    with fuzz_vehicle("ardupilot") as v:
        v.wait_fix()
        ex = Exchange(v)
        mav = v.conn.mav
        echo = ex(mav.param_set_encode(1, 1, b"SYSID_THISMAV", 7, 4).pack(mav), keep={"PARAM_VALUE"})
        assert echo[0].param_value == 7
        v.sysid = v.conn.target_system = 7  # from the echo on, not one frame later
        assert upload(v, ex, valid_mission("ardupilot")) == MIS_ACCEPTED
        count = ex(mav.mission_request_list_encode(7, 1, 0).pack(mav), keep={"MISSION_COUNT"})
        assert [m.count for m in count] == [3]
        assert ex(mav.mission_request_list_encode(1, 1, 0).pack(mav), keep={"MISSION_COUNT"}) == []
        assert internal_errors(v) == 0


def test_an_input_flood_does_not_run_the_simulated_clock_ahead():
    """Found by the fuzzing: 5000 PINGs in a second of wall time ran a 4x vehicle's clock ~50 s
    ahead, after which it sent no telemetry for ~12 s."""
    with running_vehicle(speedup=10.0) as v:
        v.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        v.wait_fix()
        ex = Exchange(v)
        ex.min_gap_s = 0.0  # as fast as the vehicle answers
        first, t0 = v.recv("ATTITUDE", 2.0), time.monotonic()
        while time.monotonic() - t0 < 0.3:
            ex(keep=())
        wall = time.monotonic() - t0
        ahead = (v.conn.messages["ATTITUDE"].time_boot_ms - first.time_boot_ms) / 1000.0
        assert ahead < 1.3 * v.speedup * wall, f"{ahead:.1f} s simulated in {wall:.1f} s of wall time"
        assert v.recv("ATTITUDE", 1.0) is not None, "telemetry stopped after the flood"
