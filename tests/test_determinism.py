"""Deterministic runs: a fixed seed and a stepping clock replay a scenario to identical numbers.

The scenario goes through the whole vehicle: MAVLink frames in (arm, takeoff, offboard
setpoints, a mission upload), physics with wind and GPS noise, autopilot, MAVLink frames out.
"""

import math

from mavproto.codec import MAV, DatagramParser, new_mavlink
from mavproto.modes import PX4_COPTER, FlightMode
from sitl.stepped import run_script
from sitl.vehicle_process import VehicleConfig
from vehicles.environment import GpsSpec

GCS = new_mavlink(255, 190)
P2, P3 = PX4_COPTER.set_mode_params(FlightMode.OFFBOARD)


def script(t_s: float) -> list[bytes]:
    """What a ground station sends at simulated time t_s (frames are 10 ms apart)."""
    out = []
    k = round(t_s * 100)  # frame number
    if k % 100 == 0:
        out.append(GCS.heartbeat_encode(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3).pack(GCS))
    if k == 350:
        out.append(
            GCS.command_long_encode(1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(GCS)
        )
    if k == 400:
        nan = math.nan
        out.append(
            GCS.command_long_encode(1, 1, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, nan, 0, 0, 493.0).pack(GCS)
        )
    if 1000 <= k < 2000 and k % 10 == 0:  # 10 Hz velocity setpoints, east at 2 m/s
        out.append(
            GCS.set_position_target_local_ned_encode(
                int(t_s * 1000),
                1,
                1,
                MAV.MAV_FRAME_LOCAL_NED,
                0b0000_1101_1100_0111,
                0,
                0,
                0,
                0,
                2.0,
                0,
                0,
                0,
                0,
                0,
                0,
            ).pack(GCS)
        )
    if k == 1050:
        base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        out.append(
            GCS.command_long_encode(1, 1, MAV.MAV_CMD_DO_SET_MODE, 0, base, P2, P3, 0, 0, 0, 0).pack(GCS)
        )
    return out


def fly(seed: int):
    cfg = VehicleConfig(sysid=1, seed=seed, wind_ned_mps=(1.0, -2.0, 0.0), gps=GpsSpec(1.0, 3.0, 0.1))
    return run_script(cfg, script, 25.0)


def last(sent, kind: str, before_s: float = math.inf):
    parser = DatagramParser(new_mavlink(255, 190))
    found = None
    for t, data in sent:
        for msg in parser.parse(data):
            if msg.get_type() == kind and t < before_s:
                found = msg
    return found


def test_same_seed_and_script_give_the_same_bytes_out():
    first, second = fly(7), fly(7)
    assert len(first) > 1500
    assert first == second  # every datagram, byte for byte, at the same simulated time
    assert abs(last(first, "SIM_STATE", before_s=19.5).ve - 2.0) < 0.5  # it flew east in OFFBOARD
    assert last(first, "EXTENDED_SYS_STATE").landed_state == MAV.MAV_LANDED_STATE_IN_AIR


def test_another_seed_gives_other_noise():
    a, b = fly(7), fly(8)
    assert last(a, "GPS_RAW_INT").lat != last(b, "GPS_RAW_INT").lat
