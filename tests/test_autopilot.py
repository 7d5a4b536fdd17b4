"""The autopilot's mode logic on simulated time, without sockets (sitl/autopilot/commander.py)."""

import math

import pytest

from mavproto.modes import FlightMode
from sitl.autopilot import commander as cmdr
from sitl.autopilot.commander import Autopilot, LandedState
from sitl.autopilot.param_sets import PX4_COPTER_PARAMS
from sitl.autopilot.params import MAV_PARAM_TYPE_INT32, ParamError, ParamTable, decode_value, encode_value
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.control.setpoint import Setpoint
from vehicles.environment import GpsSpec
from vehicles.frames import GeoPoint

HOME = GeoPoint(47.397742, 8.545594, 488.0)
DT = 1.0 / 400.0


def make(gps=None, dialect: str = "px4") -> Autopilot:
    return build_autopilot(VehicleConfig(sysid=1, home=HOME, gps=gps or GpsSpec(), dialect=dialect))


def run(ap: Autopilot, seconds: float, setpoint: Setpoint | None = None) -> None:
    for k in range(int(round(seconds / DT))):
        if setpoint is not None and k % 40 == 0:  # a 10 Hz offboard stream
            ap.set_offboard_setpoint(setpoint)
        ap.tick()


def texts(ap: Autopilot) -> list[str]:
    return [s.text for s in ap.status_texts]


def airborne(height_m: float = 5.0) -> Autopilot:
    ap = make()
    run(ap, 3.1)
    assert ap.arm() == cmdr.ACCEPTED
    assert ap.takeoff(HOME.alt_m + height_m) == cmdr.ACCEPTED
    run(ap, height_m / 1.5 + 3.0)
    assert ap.mode is FlightMode.HOLD and not ap.landed
    return ap


def test_refuses_to_arm_without_a_position_fix_and_says_why():
    ap = make()
    assert ap.arm() == cmdr.TEMPORARILY_REJECTED
    assert not ap.armed
    assert any("no position fix" in t for t in texts(ap))
    run(ap, 3.1)
    assert ap.position_valid
    assert ap.arm() == cmdr.ACCEPTED and ap.armed


def test_takeoff_climbs_to_the_asked_altitude_then_holds():
    ap = airborne(5.0)
    assert ap.sim.state.position_ned_m[2] == pytest.approx(-5.0, abs=0.25)
    assert ap.landed_state is LandedState.IN_AIR
    run(ap, 10.0)
    assert ap.sim.state.position_ned_m == pytest.approx((0.0, 0.0, -5.0), abs=0.05)
    assert "Takeoff complete" in texts(ap)


def test_takeoff_without_altitude_uses_mis_takeoff_alt():
    ap = make()
    run(ap, 3.1)
    ap.params.set("MIS_TAKEOFF_ALT", 3.0)
    ap.arm()
    assert ap.takeoff(math.nan) == cmdr.ACCEPTED
    run(ap, 6.0)
    assert ap.sim.state.position_ned_m[2] == pytest.approx(-3.0, abs=0.25)


def test_bad_takeoff_requests_are_refused():
    ap = make()
    run(ap, 3.1)
    assert ap.takeoff(HOME.alt_m + 5) == cmdr.TEMPORARILY_REJECTED  # disarmed
    ap.arm()
    assert ap.takeoff(HOME.alt_m - 10) == cmdr.DENIED  # below home
    assert ap.takeoff(math.inf) == cmdr.DENIED
    assert ap.landed


def test_offboard_needs_a_setpoint_stream_first():
    ap = airborne()
    assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.TEMPORARILY_REJECTED
    assert any("no offboard setpoint stream" in t for t in texts(ap))
    ap.set_offboard_setpoint(Setpoint(position_ned_m=(3.0, 0.0, -5.0), yaw_rad=0.0))
    assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
    run(ap, 8.0, Setpoint(position_ned_m=(3.0, 0.0, -5.0), yaw_rad=0.0))
    assert ap.sim.state.position_ned_m == pytest.approx((3.0, 0.0, -5.0), abs=0.05)


def test_offboard_setpoint_loss_falls_back_to_hold_after_com_of_loss_t():
    ap = airborne()
    sp = Setpoint(velocity_ned_mps=(1.0, 0.0, 0.0), position_ned_m=(math.nan, math.nan, -5.0), yaw_rad=0.0)
    ap.set_offboard_setpoint(sp)
    ap.request_mode(FlightMode.OFFBOARD)
    run(ap, 3.0, sp)
    assert ap.mode is FlightMode.OFFBOARD
    last_setpoint_s = ap._offboard_sp_time_s
    while ap.mode is FlightMode.OFFBOARD and ap.t_s < last_setpoint_s + 5.0:
        ap.tick()  # the stream has stopped
    assert ap.mode is FlightMode.HOLD
    assert ap.t_s - last_setpoint_s == pytest.approx(ap.params["COM_OF_LOSS_T"], abs=2 * DT)
    assert any("offboard lost" in t for t in texts(ap))
    run(ap, 8.0)
    speed = math.hypot(*ap.sim.state.velocity_ned_mps[:2])
    assert speed < 0.05  # it stopped and holds


def test_land_then_auto_disarm_then_hold():
    ap = airborne()
    assert ap.land() == cmdr.ACCEPTED
    assert ap.landed_state is LandedState.LANDING
    run(ap, 5.0 / 0.7 + 1.0)
    assert ap.landed and ap.sim.state.on_ground
    assert ap.armed  # COM_DISARM_LAND = 2 s
    run(ap, 2.1)
    assert not ap.armed and ap.mode is FlightMode.HOLD
    assert "Landing detected" in texts(ap)


def test_disarm_refused_in_the_air_unless_forced():
    ap = airborne()
    assert ap.disarm() == cmdr.TEMPORARILY_REJECTED and ap.armed
    assert ap.disarm(force=True) == cmdr.ACCEPTED and not ap.armed
    run(ap, 3.0)
    assert ap.sim.state.on_ground  # it fell


def test_armed_vehicle_left_on_the_ground_disarms_after_com_disarm_prflt():
    ap = make()
    run(ap, 3.1)
    ap.arm()
    run(ap, 9.9)
    assert ap.armed
    run(ap, 0.2)
    assert not ap.armed


def test_noisy_gps_still_takes_off_and_holds_within_noise():
    ap = make(GpsSpec(1.0, 3.0, 0.1))
    run(ap, 3.1)
    ap.arm()
    ap.takeoff(HOME.alt_m + 5.0)
    run(ap, 20.0)
    assert ap.mode is FlightMode.HOLD
    n, e, d = ap.sim.state.position_ned_m  # the truth
    # The hold point is the (noisy) estimate at takeoff: 1 m sigma per axis plus the filter's lag.
    assert abs(n) < 2.5 and abs(e) < 2.5 and abs(d + 5.0) < 2.5


def test_params_validate_and_encode_like_px4():
    table = ParamTable(PX4_COPTER_PARAMS)
    with pytest.raises(ParamError, match="unknown parameter"):
        table.set("NOPE", 1.0)
    with pytest.raises(ParamError, match="outside"):
        table.set("MPC_TILTMAX_AIR", 120.0)
    with pytest.raises(ParamError, match="finite"):
        table.set("COM_OF_LOSS_T", math.nan)
    assert table["MPC_TILTMAX_AIR"] == 45.0
    assert decode_value(encode_value(1234, MAV_PARAM_TYPE_INT32), MAV_PARAM_TYPE_INT32) == 1234
    # PX4's bytewise encoding: the float carries the int's bytes, not its value.
    assert encode_value(1, MAV_PARAM_TYPE_INT32) != 1.0


def test_param_changes_reach_the_controller_limits():
    ap = airborne()
    ap.params.set("MPC_XY_VEL_MAX", 2.0)
    sp = Setpoint(position_ned_m=(100.0, 0.0, -5.0), yaw_rad=0.0)
    ap.set_offboard_setpoint(sp)
    ap.request_mode(FlightMode.OFFBOARD)
    fastest = 0.0
    for _ in range(100):
        run(ap, 0.1, sp)
        fastest = max(fastest, math.hypot(*ap.sim.state.velocity_ned_mps[:2]))
    assert 1.9 < fastest < 2.1


def test_gps_reports_its_raw_fix_while_the_vehicle_flies_on_the_filtered_estimate():
    quiet = make()
    run(quiet, 3.5)
    assert quiet.sim.latest_gps_fix().position_ned_m == quiet.sim.state.position_ned_m
    noisy = make(GpsSpec(1.0, 3.0, 0.1))
    errors_raw, errors_est = [], []
    for _ in range(50):
        run(noisy, 0.2)
        truth_down = noisy.sim.state.position_ned_m[2]
        errors_raw.append(abs(noisy.sim.latest_gps_fix().position_ned_m[2] - truth_down))
        errors_est.append(abs(noisy.sim.estimate().position_ned_m[2] - truth_down))
    # 3 m vertical noise per fix; the 3 s filter leaves a fraction of it.
    assert 1.5 < sum(errors_raw) / 50 < 4.0
    assert sum(errors_est) / 50 < 0.5 * sum(errors_raw) / 50
