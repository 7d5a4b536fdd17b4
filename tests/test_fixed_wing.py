"""Low-order fixed-wing plane (vehicles/fixed_wing.py), its guidance and SimulatedPlane."""

import math
import random

import pytest

from vehicles.control.fixed_wing_guidance import (
    FixedWingGuidance,
    heading_for_course,
    landing_command,
    loiter_command,
    takeoff_command,
)
from vehicles.control.setpoint import Setpoint
from vehicles.environment import GpsSpec, SteadyWind
from vehicles.fixed_wing import (
    GRAVITY_MPS2,
    FixedWingCommand,
    FixedWingParams,
    FixedWingState,
    state_in_flight,
    state_on_ground,
    step,
)
from vehicles.frames import euler_from_quat, wrap_angle_rad
from vehicles.simulated_plane import NavEstimate, SimulatedPlane

P = FixedWingParams()
DT = 1.0 / 400.0
NO_WIND = (0.0, 0.0, 0.0)
GUIDANCE_EVERY = 8  # guidance at 50 Hz, physics at 400 Hz


def fly(state, command, seconds, wind=NO_WIND, dt=DT):
    log = []
    for _ in range(int(round(seconds / dt))):
        state = step(state, command, wind, dt, P)
        log.append(state)
    return state, log


def fly_guided(state, command_of, seconds, wind=NO_WIND, until=None):
    """Physics at 400 Hz, `command_of(state)` re-evaluated at 50 Hz."""
    log = []
    command = None
    for i in range(int(round(seconds / DT))):
        if i % GUIDANCE_EVERY == 0:
            command = command_of(state)
        state = step(state, command, wind, DT, P)
        log.append(state)
        if until is not None and until(state):
            break
    return state, log


def guided(guidance, setpoint):
    def command_of(s):
        return guidance.update(
            s.position_ned_m, s.velocity_ned_mps, s.heading_rad, s.airspeed_mps, setpoint, GUIDANCE_EVERY * DT
        )

    return command_of


def level(altitude_m=100.0, heading_rad=0.0, airspeed_mps=15.0, wind=NO_WIND):
    return state_in_flight((0.0, 0.0, -altitude_m), heading_rad, airspeed_mps, P, wind)


def test_default_airframe_numbers():
    assert (P.tau_airspeed_s, P.tau_heading_s) == (5.0, 0.75)  # Zhao 2012 section 3.2.5
    assert (P.stall_airspeed_mps, P.min_airspeed_mps, P.cruise_airspeed_mps, P.max_airspeed_mps) == (
        7.0,
        10.0,
        15.0,
        20.0,
    )
    assert P.max_lift_coeff == pytest.approx(1.31, abs=0.01)
    # The maximum climb is sustainable at every airspeed in [min, max].
    for v in (P.min_airspeed_mps, P.cruise_airspeed_mps, P.max_airspeed_mps):
        assert P.drag_n(v, P.max_climb_mps) + P.weight_n * P.max_climb_mps / v < P.max_thrust_n
    # Idle glide at trim sinks about as PX4's FW_T_SINK_MIN says (2 m/s).
    assert P.drag_n(15.0) / P.weight_n * 15.0 == pytest.approx(1.8, abs=0.1)


def test_straight_and_level_flight_is_steady():
    s0 = level(heading_rad=0.5)
    s, _ = fly(s0, FixedWingCommand(15.0, 0.5, 0.0), 10.0)
    assert s.airspeed_mps == pytest.approx(15.0, abs=1e-9)
    assert s.position_ned_m[2] == pytest.approx(-100.0, abs=1e-9)
    assert math.hypot(*s.position_ned_m[:2]) == pytest.approx(150.0, rel=1e-9)
    assert s.thrust_n == pytest.approx(P.drag_n(15.0), rel=1e-9)
    roll, pitch, yaw = euler_from_quat(s.attitude_q)
    assert roll == pytest.approx(0.0, abs=1e-12) and yaw == pytest.approx(0.5, abs=1e-12)
    assert 0.0 < pitch < math.radians(5.0)  # small angle of attack at cruise


def test_airspeed_step_has_the_5_s_time_constant():
    s, _ = fly(level(airspeed_mps=12.0), FixedWingCommand(18.0, 0.0, 0.0), 5.0)
    fraction = (s.airspeed_mps - 12.0) / 6.0
    assert fraction == pytest.approx(1.0 - math.exp(-1.0), rel=0.10)
    assert s.position_ned_m[2] == pytest.approx(-100.0, abs=1e-9)


def test_airspeed_response_does_not_depend_on_the_step_size():
    a, _ = fly(level(airspeed_mps=12.0), FixedWingCommand(18.0, 0.0, 0.0), 5.0, dt=1.0 / 400.0)
    b, _ = fly(level(airspeed_mps=12.0), FixedWingCommand(18.0, 0.0, 0.0), 5.0, dt=1.0 / 50.0)
    assert a.airspeed_mps == pytest.approx(b.airspeed_mps, abs=1e-9)


def test_small_heading_step_has_the_075_s_time_constant():
    step_rad = math.radians(10.0)  # small enough that the bank limit never binds
    s, log = fly(level(), FixedWingCommand(15.0, step_rad, 0.0), 0.75)
    assert s.heading_rad / step_rad == pytest.approx(1.0 - math.exp(-1.0), rel=0.10)
    assert max(abs(x.bank_rad) for x in log) < P.max_bank_rad


def test_60_deg_heading_step_is_bank_limited_then_first_order():
    target = math.radians(60.0)
    s, log = fly(level(), FixedWingCommand(15.0, target, 0.0), 8.0)
    banks = [abs(x.bank_rad) for x in log]
    assert max(banks) <= P.max_bank_rad + 1e-12
    assert max(banks) == pytest.approx(P.max_bank_rad, abs=1e-9)  # the limit is reached
    assert s.heading_rad == pytest.approx(target, abs=1e-3)
    # Once below the clamp, the heading error decays with tau_psi.
    errors = [target - x.heading_rad for x in log]
    i = next(k for k, e in enumerate(errors) if e < math.radians(20.0))
    j = i + int(round(P.tau_heading_s / DT))
    assert errors[j] / errors[i] == pytest.approx(math.exp(-1.0), rel=0.10)


@pytest.mark.parametrize("airspeed_mps", [10.0, 15.0, 20.0])
def test_turn_rate_never_exceeds_the_bank_limit(airspeed_mps):
    s = level(airspeed_mps=airspeed_mps)
    limit = GRAVITY_MPS2 * math.tan(P.max_bank_rad) / airspeed_mps
    for target in (math.pi - 0.01, -2.0, 3.0):
        s, log = fly(s, FixedWingCommand(airspeed_mps, target, 0.0), 6.0)
        for a, b in zip(log, log[1:]):
            rate = wrap_angle_rad(b.heading_rad - a.heading_rad) / DT
            assert abs(rate) <= limit * (1.0 + 1e-9)
            assert abs(b.bank_rad) <= P.max_bank_rad + 1e-12
    assert P.max_turn_rate_radps(airspeed_mps) == pytest.approx(limit)


def test_commanded_airspeed_is_clamped_and_the_plane_never_stalls_in_normal_flight():
    rng = random.Random(3)
    s = level()
    low = math.inf
    for _ in range(150):
        cmd = FixedWingCommand(rng.uniform(-10.0, 40.0), rng.uniform(-4.0, 4.0), rng.uniform(-10.0, 10.0))
        s, log = fly(s, cmd, 1.0)
        low = min(low, min(x.airspeed_mps for x in log))
        assert not any(x.stalled for x in log)
        assert not s.on_ground
    assert low >= P.min_airspeed_mps - 1e-6
    s, _ = fly(s, FixedWingCommand(0.0, 0.0, 0.0), 60.0)
    assert s.airspeed_mps == pytest.approx(P.min_airspeed_mps, abs=0.01)
    s, _ = fly(s, FixedWingCommand(100.0, 0.0, 0.0), 60.0)
    assert s.airspeed_mps == pytest.approx(P.max_airspeed_mps, abs=0.01)


def test_climb_is_limited_and_sustainable():
    s, log = fly(level(), FixedWingCommand(15.0, 0.0, 50.0), 20.0)
    assert s.climb_rate_mps == pytest.approx(P.max_climb_mps, abs=1e-6)
    assert max(x.thrust_n for x in log) <= P.max_thrust_n
    assert s.airspeed_mps == pytest.approx(15.0, abs=1e-6)
    s, _ = fly(s, FixedWingCommand(15.0, 0.0, -50.0), 20.0)
    assert s.climb_rate_mps == pytest.approx(-P.max_sink_mps, abs=1e-6)
    assert s.thrust_n == 0.0  # a steep descent needs no thrust


def test_idle_climb_bleeds_speed_into_a_stall_and_the_plane_sinks():
    s0 = level(altitude_m=200.0)
    s, log = fly(s0, FixedWingCommand(15.0, 0.0, 5.0, throttle_idle=True), 30.0)
    stalled = [x for x in log if x.stalled]
    assert stalled, "an idle climb must end in a stall"
    assert all(x.airspeed_mps < P.stall_airspeed_mps for x in stalled)
    assert all(x.bank_rad == 0.0 for x in stalled)  # wings levelled in the stall
    assert max(-x.climb_rate_mps for x in log) > 2.0  # the stall builds up sink
    assert s.position_ned_m[2] > s0.position_ned_m[2]  # lower than at the start
    # The same climb with power does not stall.
    _, powered = fly(s0, FixedWingCommand(15.0, 0.0, 5.0), 30.0)
    assert not any(x.stalled for x in powered)


def test_a_stall_sinks_and_recovers():
    s0 = level(altitude_m=200.0, airspeed_mps=5.0)
    assert s0.stalled
    s, log = fly(s0, FixedWingCommand(15.0, 0.0, 0.0), 20.0)
    assert max(-x.climb_rate_mps for x in log) > 0.5
    assert not s.stalled and s.airspeed_mps > P.min_airspeed_mps
    assert s.position_ned_m[2] > -200.0 + 0.5  # altitude was lost
    # Full-power recovery (T/W 0.6) is quick; at idle the stall lasts and loses more.
    s_idle, log_idle = fly(s0, FixedWingCommand(15.0, 0.0, 0.0, throttle_idle=True), 20.0)
    assert max(-x.climb_rate_mps for x in log_idle) > 2.0
    assert s_idle.position_ned_m[2] > s.position_ned_m[2] + 5.0


def test_wind_carries_the_plane_over_the_ground_not_through_the_air():
    wind = (0.0, 5.0, 0.0)
    s, _ = fly(level(wind=wind), FixedWingCommand(15.0, 0.0, 0.0), 10.0, wind=wind)
    assert s.airspeed_mps == pytest.approx(15.0, abs=1e-9)
    assert s.velocity_ned_mps == pytest.approx((15.0, 5.0, 0.0), abs=1e-9)
    assert s.position_ned_m[:2] == pytest.approx((150.0, 50.0), abs=1e-6)


def test_wind_triangle():
    heading, ground_speed, ok = heading_for_course(math.pi / 2, 15.0, (3.0, 0.0, 0.0))
    assert ok
    # Air velocity 15 (cos h, sin h) plus the wind points due east.
    assert 15.0 * math.cos(heading) + 3.0 == pytest.approx(0.0, abs=1e-12)
    assert ground_speed == pytest.approx(math.sqrt(15.0**2 - 9.0), rel=1e-12)
    _, _, ok = heading_for_course(0.0, 10.0, (0.0, 12.0, 0.0))
    assert not ok


@pytest.mark.parametrize("wind", [NO_WIND, (3.0, 0.0, 0.0), (-4.0, 2.0, 0.0)])
def test_velocity_setpoint_is_tracked_as_ground_course_climb_and_ground_speed(wind):
    g = FixedWingGuidance(P)
    sp = Setpoint(velocity_ned_mps=(0.0, 12.0, -1.0))
    s, _ = fly_guided(level(wind=wind), guided(g, sp), 60.0, wind)
    vn, ve, vd = s.velocity_ned_mps
    assert math.degrees(math.atan2(ve, vn)) == pytest.approx(90.0, abs=0.5)  # course over the ground
    assert math.hypot(vn, ve) == pytest.approx(12.0, abs=0.1)
    assert -vd == pytest.approx(1.0, abs=0.01)
    assert g.wind_estimate_ned_mps == pytest.approx(wind, abs=1e-3)
    assert not g.airspeed_clamped
    if wind != NO_WIND:  # the plane crabs into the wind
        assert abs(wrap_angle_rad(s.heading_rad - math.pi / 2)) > math.radians(5.0)


def test_too_slow_a_velocity_setpoint_is_flown_at_the_minimum_airspeed_and_flagged():
    g = FixedWingGuidance(P)
    sp = Setpoint(velocity_ned_mps=(3.0, 0.0, 0.0))
    s, _ = fly_guided(level(heading_rad=1.0), guided(g, sp), 40.0)
    assert g.airspeed_clamped
    assert s.airspeed_mps == pytest.approx(P.min_airspeed_mps, abs=0.05)
    assert math.atan2(s.velocity_ned_mps[1], s.velocity_ned_mps[0]) == pytest.approx(0.0, abs=0.01)
    sp = Setpoint(velocity_ned_mps=(0.0, 12.0, -30.0))
    g.update((0.0, 0.0, -100.0), (15.0, 0.0, 0.0), 0.0, 15.0, sp, 0.02)
    assert g.climb_clamped


@pytest.mark.parametrize("wind", [NO_WIND, (4.0, -3.0, 0.0)])
def test_position_setpoint_ends_in_a_loiter_at_the_commanded_radius(wind):
    g = FixedWingGuidance(P)
    center = (300.0, 200.0)
    sp = Setpoint(position_ned_m=(center[0], center[1], -60.0))
    s, log = fly_guided(level(altitude_m=50.0, wind=wind), guided(g, sp), 60.0 + 120.0, wind)
    assert g.mode == "loiter"
    radius = g.config.loiter_radius_m
    tail = log[int(round(60.0 / DT)) :]
    for x in tail:  # two minutes on the circle
        r = math.hypot(x.position_ned_m[0] - center[0], x.position_ned_m[1] - center[1])
        assert abs(r - radius) <= 0.10 * radius
        assert -x.position_ned_m[2] == pytest.approx(60.0, abs=1.0)
    # Clockwise seen from above: the bearing from the centre increases.
    a = math.atan2(tail[0].position_ned_m[1] - center[1], tail[0].position_ned_m[0] - center[0])
    b = math.atan2(tail[400].position_ned_m[1] - center[1], tail[400].position_ned_m[0] - center[0])
    assert wrap_angle_rad(b - a) > 0.0


def test_loiter_command_counter_clockwise():
    center = (0.0, 0.0, 0.0)

    def command_of(s):
        return loiter_command(s, center, 120.0, 80.0, P, clockwise=False)

    s, log = fly_guided(level(altitude_m=80.0), command_of, 150.0)
    tail = log[int(round(90.0 / DT)) :]
    assert all(abs(math.hypot(*x.position_ned_m[:2]) - 120.0) < 6.0 for x in tail)
    a = math.atan2(tail[0].position_ned_m[1], tail[0].position_ned_m[0])
    b = math.atan2(tail[400].position_ned_m[1], tail[400].position_ned_m[0])
    assert wrap_angle_rad(b - a) < 0.0


@pytest.mark.parametrize("wind", [NO_WIND, (-4.0, 2.0, 0.0)])
def test_takeoff_rolls_rotates_and_climbs_out(wind):
    runway = 0.3
    s0 = state_on_ground((0.0, 0.0, 0.0), runway)

    def command_of(s):
        return takeoff_command(s, 30.0, runway, P, wind_ned_mps=wind)

    s, log = fly_guided(s0, command_of, 60.0, wind)
    liftoff = next(k for k, x in enumerate(log) if not x.on_ground)
    assert log[liftoff].airspeed_mps >= P.rotation_airspeed_mps
    roll_m = math.hypot(*log[liftoff].position_ned_m[:2])
    assert 1.0 < roll_m < 30.0
    assert all(x.position_ned_m[2] <= 0.0 for x in log)
    assert not any(x.stalled for x in log)
    assert -s.position_ned_m[2] == pytest.approx(30.0, abs=0.5)
    assert s.airspeed_mps == pytest.approx(P.cruise_airspeed_mps, abs=0.1)
    # The ground track stays on the runway course.
    assert math.atan2(s.position_ned_m[1], s.position_ned_m[0]) == pytest.approx(runway, abs=0.02)


def test_on_the_ground_without_takeoff_the_plane_stays_put():
    s0 = state_on_ground((5.0, 5.0, 0.0), 1.0)
    s, log = fly(s0, FixedWingCommand(15.0, 2.0, 5.0), 5.0, wind=(3.0, 0.0, 0.0))
    assert s.on_ground and s.position_ned_m == (5.0, 5.0, 0.0)
    assert s.airspeed_mps == pytest.approx(3.0)  # the wind blowing over it


TOUCHDOWN = (500.0, 100.0, 0.0)
APPROACH = math.radians(30.0)


@pytest.mark.parametrize(
    "along_m, right_m, height_m, heading, wind",
    [
        (-600.0, 0.0, 52.0, APPROACH, NO_WIND),  # lined up on a long final
        (-600.0, 0.0, 52.0, APPROACH, (-3.0, -2.0, 0.0)),  # headwind
        (300.0, 200.0, 40.0, math.pi, NO_WIND),  # past the point, flying away: loiter down, then final
        (-500.0, -300.0, 80.0, 1.0, (-2.0, 1.0, 0.0)),  # high, off to the side
    ],
)
def test_landing_ends_stopped_near_the_touchdown_point(along_m, right_m, height_m, heading, wind):
    c, s_ = math.cos(APPROACH), math.sin(APPROACH)
    pos = (TOUCHDOWN[0] + along_m * c - right_m * s_, TOUCHDOWN[1] + along_m * s_ + right_m * c, -height_m)

    def command_of(s):
        return landing_command(s, TOUCHDOWN, APPROACH, P, wind_ned_mps=wind)

    def stopped(s):
        return s.on_ground and s.velocity_ned_mps == (0.0, 0.0, 0.0)

    s, log = fly_guided(state_in_flight(pos, heading, 15.0, P, wind), command_of, 600.0, wind, until=stopped)
    assert stopped(s)
    assert math.hypot(s.position_ned_m[0] - TOUCHDOWN[0], s.position_ned_m[1] - TOUCHDOWN[1]) < 30.0
    assert 0.0 < s.touchdown_descent_mps < 1.5
    assert not any(x.stalled for x in log)
    assert sum(1 for a, b in zip(log, log[1:]) if not a.on_ground and b.on_ground) == 1  # no bounce


def test_touchdown_records_the_contact_descent_rate_and_never_goes_below_ground():
    s0 = state_in_flight((0.0, 0.0, -20.0), 0.0, 15.0, P)
    s, log = fly(s0, FixedWingCommand(15.0, 0.0, -3.0), 20.0)
    assert s.on_ground
    assert all(x.position_ned_m[2] <= 0.0 for x in log)
    assert s.touchdown_descent_mps == pytest.approx(3.0, abs=0.05)
    assert s.velocity_ned_mps == (0.0, 0.0, 0.0)  # rolled to a stop


def _random_command(rng):
    extremes = (0.0, -1e6, 1e6, 1e-9, -1e-9)
    return FixedWingCommand(
        rng.choice(extremes) if rng.random() < 0.3 else rng.uniform(-20.0, 60.0),
        rng.choice(extremes) if rng.random() < 0.3 else rng.uniform(-10.0, 10.0),
        rng.choice(extremes) if rng.random() < 0.3 else rng.uniform(-20.0, 20.0),
        throttle_idle=rng.random() < 0.2,
        on_ground_takeoff=rng.random() < 0.5,
    )


def _assert_finite(s: FixedWingState):
    values = [
        *s.position_ned_m,
        s.airspeed_mps,
        s.heading_rad,
        s.climb_rate_mps,
        s.bank_rad,
        *s.velocity_ned_mps,
        s.pitch_rad,
        *s.attitude_q,
        *s.body_rates_radps,
        *s.acceleration_ned_mps2,
        s.thrust_n,
    ]
    assert all(math.isfinite(v) for v in values), s


def test_random_command_soak_stays_finite_and_within_limits():
    rng = random.Random(7)
    s = state_on_ground()
    airborne = 0
    for _ in range(1000):
        cmd = _random_command(rng)
        wind = (rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0), 0.0)
        for _ in range(rng.randint(1, 200)):
            new = step(s, cmd, wind, DT, P)
            _assert_finite(new)
            assert new.position_ned_m[2] <= 0.0
            assert abs(new.bank_rad) <= P.max_bank_rad + 1e-12
            assert 0.0 <= new.thrust_n <= P.max_thrust_n
            if not s.on_ground and not new.on_ground:
                rate = wrap_angle_rad(new.heading_rad - s.heading_rad) / DT
                assert abs(rate) <= P.max_turn_rate_radps(s.airspeed_mps) * (1.0 + 1e-9)
                airborne += 1
            s = new
    assert airborne > 10000  # the soak did fly


def test_random_setpoint_soak_through_the_guidance():
    rng = random.Random(11)
    g = FixedWingGuidance(P)
    s = level()
    nan = math.nan
    big = (1e6, -1e6, 0.0)
    for _ in range(200):

        def pick():
            r = rng.random()
            return nan if r < 0.3 else rng.choice(big) if r < 0.4 else rng.uniform(-500.0, 500.0)

        sp = Setpoint(position_ned_m=(pick(), pick(), pick()), velocity_ned_mps=(pick(), pick(), pick()))
        wind = (rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0), 0.0)
        s, log = fly_guided(s, guided(g, sp), 1.0, wind)
        for x in log:
            _assert_finite(x)


def test_simulated_plane_exposes_the_quad_interface_and_power():
    wind = SteadyWind((0.0, 4.0, 0.0))
    gps = GpsSpec(horizontal_sigma_m=1.0, vertical_sigma_m=3.0, velocity_sigma_mps=0.1)
    plane = SimulatedPlane(P, state_on_ground((0.0, 0.0, 0.0), 0.0), wind=wind, gps=gps, seed=1)
    assert not plane.position_valid
    assert plane.electrical_power_w == pytest.approx(P.avionics_power_w)
    runway = 0.0
    for _ in range(int(40.0 / DT)):
        plane.advance(takeoff_command(plane.state, 40.0, runway, P, wind_ned_mps=wind.velocity_ned_mps), DT)
    assert plane.position_valid and plane.t_s == pytest.approx(40.0)
    s = plane.state
    assert not s.on_ground
    est = plane.estimate()
    assert isinstance(est, NavEstimate)
    assert est.attitude_q == s.attitude_q and est.body_rates_radps == s.body_rates_radps
    assert math.dist(est.position_ned_m, s.position_ned_m) < 5.0
    assert math.dist(est.velocity_ned_mps, s.velocity_ned_mps) < 1.0
    fix = plane.latest_gps_fix()
    assert math.dist(fix.position_ned_m, s.position_ned_m) < 15.0
    assert plane.airspeed_mps == s.airspeed_mps
    assert plane.groundspeed_mps == pytest.approx(math.hypot(*s.velocity_ned_mps[:2]))
    assert 0.0 < plane.throttle_fraction <= 1.0
    # thrust x airspeed / 0.5 + 5 W in flight.
    assert plane.electrical_power_w == pytest.approx(
        s.thrust_n * s.airspeed_mps / P.propulsion_efficiency + P.avionics_power_w
    )


def test_static_thrust_still_costs_power():
    plane = SimulatedPlane(P, state_on_ground())
    plane.advance(FixedWingCommand(15.0, 0.0, 0.0, on_ground_takeoff=True), DT)
    assert plane.state.thrust_n == P.max_thrust_n
    assert plane.airspeed_mps < 0.1
    assert 150.0 < plane.electrical_power_w < 400.0
    assert plane.electrical_power_w == pytest.approx(plane.propulsion_power_w + P.avionics_power_w)


def test_ideal_gps_estimate_is_the_truth():
    plane = SimulatedPlane(P, level())
    for _ in range(400):
        plane.advance(FixedWingCommand(15.0, 1.0, 1.0), DT)
    est = plane.estimate()
    s = plane.state
    assert est == NavEstimate(s.position_ned_m, s.velocity_ned_mps, s.attitude_q, s.body_rates_radps)
