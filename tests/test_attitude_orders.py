"""A plane's attitude orders (pitch, heading, airspeed) over MAVLink, in both dialects.

The GCS sends Zhu 2017's formation orders (gcs/planners/consensus/) the way each autopilot takes
them (gcs/link/attitude_orders.py); the plane SITL reads them (sitl/autopilot/attitude_orders.py)
and its NDI flies them (vehicles/plane_flight.py). The last test is a user's pymavlink script
against a 6-DOF plane SITL process, as with a real PX4 or ArduPlane.
"""

from __future__ import annotations

import math
import time

import pytest
from conftest import Vehicle
from pymavlink import mavutil
from pymavlink.dialects.v20 import common

from gcs.link.attitude_orders import attitude_order_messages
from gcs.planners.base import SetpointCommand
from mavproto.codec import new_mavlink
from mavproto.modes import FlightMode, codec_for
from sitl.autopilot import commander as cmdr
from sitl.autopilot.attitude_orders import AttitudeOrders
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.control.setpoint import Setpoint
from vehicles.fixed_wing import FixedWingParams, state_in_flight
from vehicles.frames import euler_from_quat, quat_from_euler
from vehicles.plane_flight import PlaneFlight
from vehicles.simulated_plane import SimulatedPlane

M = mavutil.mavlink
RATE_HZ = 400
PITCH_ONLY, ATTITUDE_ALL, ATTITUDE_PX4 = 197, 0, 71


def grounded(dialect: str, vehicle: str = "plane", guided: bool = True):
    """A vehicle with its position fix, in GUIDED / OFFBOARD when asked (ArduPilot takes it on
    the ground; PX4 needs a stream first, so it stays in HOLD)."""
    cfg = VehicleConfig(
        sysid=1, dialect=dialect, vehicle=vehicle, plane_model="6dof" if vehicle == "plane" else "low_order"
    )
    ap = build_autopilot(cfg)
    for _ in range(int(3.1 * RATE_HZ)):
        ap.tick()
    if guided and dialect == "ardupilot":
        assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
    return ap


def q(pitch: float, yaw: float = 0.0, roll: float = 0.0) -> list[float]:
    return list(quat_from_euler(roll, pitch, yaw))


def test_px4_takes_pitch_and_heading_from_q_and_the_airspeed_from_do_change_speed():
    ap = grounded("px4")
    orders = AttitudeOrders(ap)
    refused, notes = orders.attitude_target(q(0.05, 1.2, roll=0.3), ATTITUDE_PX4)
    assert refused is None and any("roll of q is not flown" in n for n in notes)
    sp = ap._offboard_sp
    assert sp.is_attitude_order()
    assert (sp.pitch_rad, sp.yaw_rad, sp.airspeed_mps) == pytest.approx((0.05, 1.2, 39.0))  # cruise
    assert ap.change_speed(43.0) == cmdr.ACCEPTED
    orders.change_speed()
    assert ap._offboard_sp.airspeed_mps == 43.0 and ap._offboard_sp.pitch_rad == pytest.approx(0.05)
    refused, _ = orders.attitude_target(q(0.05), ATTITUDE_PX4 | 128)  # body rates: not flown
    assert "body-rate targets are not supported" in refused
    assert orders.guided_change_heading(1, 90.0) == cmdr.UNSUPPORTED  # ArduPilot's, not PX4's
    assert orders.attitude_target([math.nan, 0, 0, 1], ATTITUDE_PX4)[0] is not None


def test_arduplane_forces_the_pitch_in_guided_and_takes_heading_and_speed_commands():
    ap = grounded("ardupilot", guided=False)
    orders = AttitudeOrders(ap)
    assert "GUIDED only" in orders.attitude_target(q(0.05), PITCH_ONLY)[0]  # ArduPlane ignores it
    assert orders.guided_change_heading(1, 90.0) == cmdr.FAILED
    assert orders.guided_change_speed(0, 40.0) == cmdr.FAILED
    assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
    refused, notes = orders.attitude_target(q(0.05, 2.0), PITCH_ONLY)
    assert refused is None and notes == []
    sp = ap._offboard_sp
    assert sp.pitch_rad == pytest.approx(0.05) and math.isnan(sp.yaw_rad) and sp.airspeed_mps == 39.0
    # With the attitude bit clear ArduPlane forces roll, pitch and yaw (its rudder): the pitch is
    # flown, the rest said once.
    refused, notes = orders.attitude_target(q(0.07, 2.0, roll=0.2), ATTITUDE_ALL)
    assert refused is None and ap._offboard_sp.pitch_rad == pytest.approx(0.07)
    assert any("roll or yaw" in n for n in notes) and any("throttle" in n for n in notes)
    assert "only a forced pitch" in orders.attitude_target(q(0.05), 128 | 64 | 2 | 4)[0]  # roll only
    assert orders.guided_change_heading(1, 360.0) == cmdr.DENIED
    assert orders.guided_change_heading(3, 90.0) == cmdr.DENIED
    assert orders.guided_change_heading(1, 270.0) == cmdr.ACCEPTED
    assert ap._offboard_sp.yaw_rad == pytest.approx(-math.pi / 2)
    assert orders.guided_change_speed(1, 40.0) == cmdr.DENIED  # ground speed: ArduPlane denies it
    assert orders.guided_change_speed(0, -3.0) == cmdr.DENIED
    assert orders.guided_change_speed(0, 42.0) == cmdr.ACCEPTED
    assert (
        ap._offboard_sp.pitch_rad,
        ap._offboard_sp.yaw_rad,
        ap._offboard_sp.airspeed_mps,
    ) == pytest.approx((0.07, -math.pi / 2, 42.0))
    assert orders.guided_change_heading(2, 0.0) == cmdr.ACCEPTED  # HEADING_TYPE_DEFAULT: cancelled
    assert math.isnan(ap._offboard_sp.yaw_rad)
    # A mode change clears them.
    assert ap.request_mode(FlightMode.HOLD) == cmdr.ACCEPTED and ap.request_mode(FlightMode.OFFBOARD) == 0
    assert orders.guided_change_heading(1, 10.0) == cmdr.ACCEPTED
    assert math.isnan(ap._offboard_sp.pitch_rad) and ap._offboard_sp.airspeed_mps == 39.0


def test_a_multicopter_refuses_attitude_orders():
    """A plane's orders (heading, airspeed) are refused; a quad's attitude target only by a
    controller without an attitude input (tests/test_quad_attitude.py flies the others)."""
    ap = grounded("ardupilot", vehicle="quad")
    orders = AttitudeOrders(ap)
    assert "takes no attitude target" in orders.attitude_target(q(0.05), PITCH_ONLY)[0]
    assert orders.guided_change_speed(0, 10.0) == cmdr.UNSUPPORTED


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_the_gcs_sends_each_dialect_what_its_autopilot_takes(dialect):
    mav, parser = new_mavlink(255, 190), common.MAVLink(None)
    cmd = SetpointCommand(pitch_rad=0.06, yaw_rad=-0.5, airspeed_mps=41.5)
    frames = [m.pack(mav) for m in attitude_order_messages(mav, cmd, dialect, sysid=3)]
    msgs = [parser.decode(bytearray(f)) for f in frames]
    att = [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]
    commands = {m.command: m for m in msgs if m.get_type() == "COMMAND_LONG"}
    assert len(att) == 1 and att[0].target_system == 3
    _, pitch, yaw = euler_from_quat(att[0].q)
    assert pitch == pytest.approx(0.06, abs=1e-6)
    if dialect == "px4":
        assert att[0].type_mask == ATTITUDE_PX4 and yaw == pytest.approx(-0.5, abs=1e-6)
        speed = commands[M.MAV_CMD_DO_CHANGE_SPEED]
        assert (speed.param1, speed.param2) == (0.0, pytest.approx(41.5))
        assert set(commands) == {M.MAV_CMD_DO_CHANGE_SPEED}
    else:
        assert att[0].type_mask == PITCH_ONLY
        heading = commands[M.MAV_CMD_GUIDED_CHANGE_HEADING]
        assert (heading.param1, heading.param2) == (1.0, pytest.approx(360.0 - math.degrees(0.5), abs=1e-4))
        speed = commands[M.MAV_CMD_GUIDED_CHANGE_SPEED]
        assert (speed.param1, speed.param2) == (0.0, pytest.approx(41.5))
    assert all(m.confirmation == 0 for m in commands.values())


def send_orders(v: Vehicle, dialect: str, pitch: float, heading: float) -> None:
    if dialect == "px4":
        v.conn.mav.set_attitude_target_send(0, 1, 1, ATTITUDE_PX4, q(pitch, heading), 0, 0, 0, 0)
    else:
        v.conn.mav.set_attitude_target_send(0, 1, 1, PITCH_ONLY, q(pitch), 0, 0, 0, 0)


def drain(v: Vehicle) -> None:
    while v.conn.recv_match(blocking=False) is not None:
        pass


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_a_pymavlink_script_flies_a_6dof_plane_on_pitch_heading_and_airspeed(dialect):
    """A user's script: take off, stream SET_ATTITUDE_TARGET, switch to OFFBOARD / GUIDED, give the
    heading and airspeed the dialect's way; the plane holds pitch 3 deg, heading 90 deg, 43 m/s."""
    speedup = 10.0
    params = ["MIS_TAKEOFF_ALT=60", "COM_OF_LOSS_T=5"] if dialect == "px4" else ["TKOFF_ALT=60"]
    extra = ["--vehicle", "plane", "--plane-model", "6dof", "--dialect", dialect]
    v = Vehicle(speedup=speedup, extra=extra + [x for p in params for x in ("--param", p)])
    codec = codec_for(dialect, "plane")
    try:
        v.wait_fix()
        assert v.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        if dialect == "px4":
            assert v.command(M.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == 0
        else:
            mode = codec.set_mode_params(FlightMode.TAKEOFF)
            assert v.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *mode).result == 0
        assert v.recv("LOCAL_POSITION_NED", v.wall(60.0), lambda m: m.z < -55.0) is not None, "no climb-out"
        pitch, heading, airspeed = math.radians(3.0), math.radians(90.0), 43.0
        for _ in range(3):  # PX4 wants the stream before the switch
            send_orders(v, dialect, pitch, heading)
            time.sleep(0.02)
        mode = codec.set_mode_params(FlightMode.OFFBOARD)
        assert v.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *mode).result == 0
        if dialect == "px4":
            assert v.command(M.MAV_CMD_DO_CHANGE_SPEED, 0, airspeed, -1).result == 0
        else:
            assert v.command(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, airspeed, 0).result == 0
            assert v.command(M.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90.0, 0).result == 0
        end = time.monotonic() + v.wall(35.0)
        while time.monotonic() < end:  # 35 s of simulated flight, orders at 2 Hz simulated
            send_orders(v, dialect, pitch, heading)
            time.sleep(v.wall(0.5))
        drain(v)
        att, hud = v.recv("ATTITUDE", 2.0), v.recv("VFR_HUD", 2.0)
        hb = v.recv("HEARTBEAT", 2.0)
        assert codec.mode_from_custom_mode(hb.custom_mode) is FlightMode.OFFBOARD, (
            "still in OFFBOARD / GUIDED"
        )
        assert att.pitch == pytest.approx(pitch, abs=math.radians(0.2))
        assert att.yaw == pytest.approx(heading, abs=math.radians(0.5))
        assert hud.airspeed == pytest.approx(airspeed, abs=1.0)  # measured 42.5: a 3 deg climb at 43 m/s
        assert hud.climb > 2.0  # pitch 3 deg at 43 m/s: about 2.3 m/s up
    finally:
        v.close()


def test_the_low_order_plane_flies_a_pitch_order_as_its_flight_path():
    """The batch simulator's default plane (no pitch dynamics): the pitch order becomes the climb
    of the flight path it gives, V sin(theta - alpha); heading and airspeed as ordered."""
    params = FixedWingParams()
    plane = SimulatedPlane(params, state_in_flight((0.0, 0.0, -50.0), 0.0, 15.0, params))
    flight = PlaneFlight(plane)
    order = Setpoint(yaw_rad=1.0, pitch_rad=0.15, airspeed_mps=17.0)
    for _ in range(int(40.0 * RATE_HZ)):
        plane.advance(flight.command(order, 1.0 / RATE_HZ), 1.0 / RATE_HZ)
    s = plane.state
    assert s.heading_rad == pytest.approx(1.0, abs=1e-3) and s.airspeed_mps == pytest.approx(17.0, abs=0.05)
    assert s.pitch_rad == pytest.approx(0.15, abs=0.01)  # the model's pitch: flight path + alpha
    assert s.climb_rate_mps > 1.0
    level = Setpoint(yaw_rad=1.0, airspeed_mps=17.0)  # no pitch order: the altitude is held
    alt = -s.position_ned_m[2]
    for _ in range(int(30.0 * RATE_HZ)):
        plane.advance(flight.command(level, 1.0 / RATE_HZ), 1.0 / RATE_HZ)
    assert -plane.state.position_ned_m[2] == pytest.approx(alt, abs=3.0)
