"""In-process checks of the stick modes and the RTL / LAND descent rules (sitl/autopilot/sticks.py,
sitl/autopilot/descent.py); the client-driven flights are in tests/test_conformance_clients.py."""

import math

from test_autopilot import airborne, run, texts

from mavproto.modes import FlightMode
from sitl.autopilot import commander as cmdr
from sitl.autopilot.descent import DescentSettings, land_speed_mps, rtl_return_height_m

PX4 = DescentSettings("px4", rtl_min_dist_m=10.0, rtl_cone_deg=45.0, land_slow_alt_m=5.0,
                      land_fast_alt_m=10.0, land_fast_speed_mps=1.5)  # fmt: skip
ARDU = DescentSettings("ardupilot", rtl_cone_slope=3.0, land_slow_alt_m=10.0, land_fast_alt_m=10.0,
                       land_fast_speed_mps=1.5)  # fmt: skip


def test_px4_rtl_height_follows_the_cone_near_home_and_never_descends():
    assert rtl_return_height_m(PX4, 60.0, 2.0, 1.5, 0.0) == 3.0  # over the point: 2 x distance
    assert math.isclose(
        rtl_return_height_m(PX4, 60.0, 2.0, 6.0, 0.0), 6.0
    )  # inside RTL_MIN_DIST: the 45 deg cone
    assert rtl_return_height_m(PX4, 60.0, 2.0, 2.5, 0.0) == 4.0  # but not below 2 x NAV_ACC_RAD
    assert rtl_return_height_m(PX4, 60.0, 2.0, 50.0, 0.0) == 60.0  # far: RTL_RETURN_ALT
    assert rtl_return_height_m(PX4, 60.0, 2.0, 6.0, 20.0) == 20.0  # higher already: stays there
    no_cone = DescentSettings("px4", rtl_cone_deg=0.0)
    assert rtl_return_height_m(no_cone, 60.0, 2.0, 6.0, 0.0) == 60.0


def test_ardupilot_rtl_height_is_capped_by_the_cone_slope():
    assert rtl_return_height_m(ARDU, 15.0, 2.0, 3.0, 0.0) == 9.0
    assert rtl_return_height_m(ARDU, 15.0, 2.0, 0.2, 0.0) == 2.0  # RTL_ALT_MIN
    assert rtl_return_height_m(ARDU, 15.0, 2.0, 30.0, 0.0) == 15.0


def test_land_speed_by_height():
    assert land_speed_mps(PX4, 0.7, 20.0) == 1.5 and land_speed_mps(PX4, 0.7, 3.0) == 0.7
    assert math.isclose(land_speed_mps(PX4, 0.7, 7.5), 1.1)  # PX4's linear ramp between ALT2 and ALT1
    assert land_speed_mps(ARDU, 0.5, 9.0) == 0.5 and land_speed_mps(ARDU, 0.5, 30.0) == 1.5


def test_altctl_and_manual_need_stick_input_then_fly_the_throttle():
    ap = airborne(6.0)
    assert ap.request_mode(FlightMode.ALTCTL) == cmdr.TEMPORARILY_REJECTED
    assert "no manual control input" in texts(ap)[-1]
    ap.sticks.from_manual_control(0, 0, 500, 0, ap.t_s)
    assert ap.request_mode(FlightMode.MANUAL) == cmdr.ACCEPTED
    for _ in range(8):  # full throttle: the full thrust, it climbs fast
        ap.sticks.from_manual_control(0, 0, 1000, 0, ap.t_s)
        run(ap, 0.25)
    assert ap.sim.estimate().velocity_ned_mps[2] < -3.0
    assert ap.request_mode(FlightMode.ALTCTL) == cmdr.ACCEPTED
    for _ in range(12):  # centred: the height holds; the roll stick tilts it and it speeds up east
        ap.sticks.from_manual_control(0, 600, 500, 0, ap.t_s)
        run(ap, 0.25)
    vn, ve, vd = ap.sim.estimate().velocity_ned_mps
    assert ve > 3.0 and abs(vd) < 0.5, (vn, ve, vd)
