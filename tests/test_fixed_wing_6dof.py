"""6-DOF Aerosonde (vehicles/fixed_wing_6dof.py), its NDI flight control and the SITL plane on it.

Bounds are measured values with margin (noted next to each). Physics at 400 Hz, the NDI at
100 Hz as SimulatedPlane runs it, unless a test says otherwise.
"""

import dataclasses
import math
import random

import pytest
from conftest import Vehicle
from pymavlink import mavutil

from mavproto.modes import FlightMode, codec_for
from sitl.autopilot import commander as cmdr
from sitl.autopilot.commander import Autopilot
from sitl.autopilot.mission_items import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    MISSION,
    NAV_LOITER_TIME,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    MissionItem,
)
from sitl.autopilot.plane_airframe import PlaneAirframe
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.control.fixed_wing_guidance import FixedWingGuidance
from vehicles.control.fixed_wing_ndi import FixedWingNdi, NdiGains
from vehicles.control.setpoint import Setpoint
from vehicles.environment import DrydenTurbulence, GpsSpec, SteadyWind
from vehicles.fixed_wing import GRAVITY_MPS2, FixedWingCommand
from vehicles.fixed_wing_6dof import (
    Controls,
    SixDofParams,
    drag_coeff,
    lift_coeff,
    max_level_airspeed_mps,
    state_in_flight,
    state_on_launcher,
    step,
    trim,
)
from vehicles.fixed_wing_airframe import AirframeFileError, load_airframe, performance_params
from vehicles.frames import GeoPoint, ned_to_geodetic, wrap_angle_rad
from vehicles.simulated_plane import SimulatedPlane, SixDofPlaneModel

P = SixDofParams()
PERF = performance_params(P)
DT = 1.0 / 400.0
CALM = (0.0, 0.0, 0.0)
HOME = GeoPoint(47.397742, 8.545594, 488.0)
RATE_HZ = 400


def level(alt_m=300.0, heading_rad=0.0, airspeed_mps=39.0, wind=CALM):
    return state_in_flight((0.0, 0.0, -alt_m), heading_rad, airspeed_mps, P, wind)


def fly_orders(state, phi_d, theta_d, airspeed_d, seconds, throttle=None, every=4):
    """Zhu's orders (bank, pitch, airspeed) through the NDI at 400 / `every` Hz."""
    ndi = FixedWingNdi(P)
    log = []
    c = None
    for i in range(int(round(seconds / DT))):
        if i % every == 0:
            c = ndi.update_orders(state, phi_d, theta_d, airspeed_d)
            if throttle is not None:
                c = c._replace(throttle=throttle)
        state = step(state, c, CALM, DT, P)
        log.append(state)
    return state, log


def fly_command(state, command, seconds, wind=CALM, perf=PERF):
    model = SixDofPlaneModel(P)
    log = []
    for _ in range(int(round(seconds / DT))):
        state = model.step(state, command, wind, DT, perf)
        log.append(state)
    return state, log


def first_time(log, pred):
    return next(i for i, s in enumerate(log) if pred(s)) * DT


# ---------------------------------------------------------------------- airframe data
def test_airframe_file_is_the_default_airframe_and_bad_files_are_refused(tmp_path):
    assert load_airframe() == P  # the data file and the defaults cannot drift apart
    good = (load_airframe.__globals__["DEFAULT_AIRFRAME_FILE"]).read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        good.replace("mass_kg: 13.5", "mass_kg: .nan").replace("  Cm_q: -3.6\n", "  Cm_qq: -3.6\n")
    )
    with pytest.raises(AirframeFileError) as err:
        load_airframe(bad)
    msg = str(err.value)
    assert "mass_kg: must be a finite number" in msg
    assert "longitudinal.Cm_qq: unknown key" in msg and "longitudinal.Cm_q: missing" in msg
    bad.write_text(good.replace("sources:", "not_sources:"))
    with pytest.raises(AirframeFileError, match="sources"):
        load_airframe(bad)
    bad.write_text(good.replace("mass_kg: 13.5", "mass_kg: -1"))
    with pytest.raises(AirframeFileError, match="mass_kg must be > 0"):
        load_airframe(bad)
    with pytest.raises(AirframeFileError, match="cannot read"):
        load_airframe(tmp_path / "missing.yaml")
    bad.write_text(good.replace("mass_kg: 13.5", "mass_kg: 13.5\nmass_kg: 12.0"))
    with pytest.raises(AirframeFileError, match="duplicate key 'mass_kg'"):  # not "the last one wins"
        load_airframe(bad)


def test_lift_curve_stalls_and_sets_the_minimum_airspeed():
    # CL_max of the blended curve: measured 1.63 at 0.412 rad (23.6 deg).
    assert 0.38 < P.stall_alpha_rad < 0.44
    assert P.max_lift_coeff == pytest.approx(1.63, abs=0.02)
    assert lift_coeff(P.stall_alpha_rad + 0.15, P) < 0.75 * P.max_lift_coeff  # lift falls off past stall
    assert drag_coeff(0.8, P) > 5.0 * drag_coeff(0.1, P)  # flat-plate drag beyond stall
    assert lift_coeff(0.05, P) == pytest.approx(P.cl0 + P.cl_alpha * 0.05, abs=1e-3)  # linear below
    v_s = P.stall_airspeed_mps
    assert v_s == pytest.approx(math.sqrt(2 * P.weight_n / (1.225 * P.wing_area_m2 * P.max_lift_coeff)))
    assert 15.0 < v_s < 16.0
    assert trim(1.0 * v_s, P).alpha_rad < P.stall_alpha_rad
    # The elevator's own lift (CL_delta_e de, with the book's sign) carries the last 5 %.
    with pytest.raises(ValueError, match="no trim"):
        trim(0.93 * v_s, P)
    assert PERF.stall_airspeed_mps == v_s and PERF.min_airspeed_mps > 1.3 * v_s


# ---------------------------------------------------------------------- trim and performance
def test_trim_at_39_mps_holds_level_flight_open_loop_and_with_ndi():
    t = trim(39.0, P)
    assert abs(t.alpha_rad) < math.radians(3.0)
    assert -0.2 < t.elevator_rad < 0.0
    assert 0.45 < t.throttle < 0.75  # measured 0.59: comfortable margin both ways
    s0 = level(300.0, 0.7)
    s = s0
    for _ in range(int(30.0 / DT)):  # open loop: the trim controls held
        s = step(s, s0.controls, CALM, DT, P)
    assert abs(s.position_ned_m[2] + 300.0) < 0.5  # measured < 1e-6 m
    assert abs(s.airspeed_mps - 39.0) < 0.05
    assert math.hypot(*s.position_ned_m[:2]) == pytest.approx(39.0 * 30.0, rel=1e-3)
    s, log = fly_command(s0, FixedWingCommand(39.0, 0.7, 0.0), 30.0)
    assert max(abs(x.position_ned_m[2] + 300.0) for x in log) < 0.5
    assert abs(s.airspeed_mps - 39.0) < 0.05 and abs(wrap_angle_rad(s.heading_rad - 0.7)) < 1e-3


def test_full_throttle_level_flight_tops_out_at_47_mps():
    assert max_level_airspeed_mps(P) == pytest.approx(47.0, abs=1.5)  # the trim solver: 47.00
    ndi = FixedWingNdi(P)
    s = level(300.0)
    for i in range(int(90.0 / DT)):
        if i % 4 == 0:
            c = ndi.update(s, FixedWingCommand(47.0, 0.0, 0.0), PERF)._replace(throttle=1.0)
        s = step(s, c, CALM, DT, P)
    assert s.airspeed_mps == pytest.approx(47.0, abs=1.5)  # measured 46.94
    assert abs(s.position_ned_m[2] + 300.0) < 10.0  # level (measured 4.4 m of climb in the transient)


def test_pulling_up_at_low_speed_stalls_and_loses_altitude():
    s0 = level(300.0, airspeed_mps=25.0)
    s, log = fly_orders(s0, 0.0, math.radians(35.0), 0.0, 15.0, throttle=0.0)
    t_stall = first_time(log, lambda x: x.stalled)
    k = int(t_stall / DT)
    assert 2.0 < t_stall < 6.0  # measured 3.5 s, at 12.4 m/s
    assert log[k].alpha_rad > P.stall_alpha_rad and log[k].airspeed_mps < P.stall_airspeed_mps
    top = max(-x.position_ned_m[2] for x in log)
    assert -s.position_ned_m[2] < top - 50.0  # measured 134 m lost in 15 s
    mean_climb = sum(x.climb_rate_mps for x in log[k:]) / len(log[k:])
    assert mean_climb < -4.0  # stall, nose drop, re-stall: it sinks (measured -8 m/s)


# ---------------------------------------------------------------------- NDI
def test_ndi_tracks_roll_pitch_and_airspeed_steps():
    s0 = level(300.0)
    theta0 = s0.euler_rad[1]
    _, log = fly_orders(s0, math.radians(30.0), theta0, 39.0, 3.0)
    rolls = [math.degrees(x.euler_rad[0]) for x in log]
    assert first_time(log, lambda x: x.euler_rad[0] > math.radians(27.0)) < 0.6  # measured 0.38 s
    assert max(rolls) < 31.0 and rolls[-1] == pytest.approx(30.0, abs=0.2)
    assert max(abs(x.beta_rad) for x in log) < math.radians(1.0)  # coordinated
    _, log = fly_orders(s0, 0.0, theta0 + math.radians(5.0), 39.0, 3.0)
    assert first_time(log, lambda x: x.euler_rad[1] - theta0 > math.radians(4.5)) < 0.6  # measured 0.38 s
    assert max(x.euler_rad[1] - theta0 for x in log) < math.radians(5.3)
    s, log = fly_orders(s0, 0.0, theta0, 43.0, 10.0)
    assert first_time(log, lambda x: x.airspeed_mps > 39.0 + 4.0 * 0.632) < 3.5  # measured 2.6 s
    assert s.airspeed_mps == pytest.approx(43.0, abs=0.15)


def test_ndi_at_400_hz_and_100_hz_agree():
    a, _ = fly_orders(level(), math.radians(30.0), 0.1, 42.0, 4.0, every=1)
    b, _ = fly_orders(level(), math.radians(30.0), 0.1, 42.0, 4.0, every=4)
    assert math.dist(a.position_ned_m, b.position_ned_m) < 1.0
    assert abs(a.euler_rad[0] - b.euler_rad[0]) < math.radians(0.5)


def test_course_climb_and_airspeed_commands_are_met():
    s, log = fly_command(level(300.0), FixedWingCommand(39.0, math.pi / 2, 0.0), 15.0)
    assert max(abs(x.euler_rad[0]) for x in log) <= PERF.max_bank_rad + math.radians(0.5)
    assert first_time(log, lambda x: abs(x.heading_rad - math.pi / 2) < math.radians(2.0)) < 10.0  # 7.8 s
    assert abs(s.heading_rad - math.pi / 2) < math.radians(0.2)
    assert max(abs(x.position_ned_m[2] + 300.0) for x in log) < 3.0  # altitude held through the turn
    s, log = fly_command(s, FixedWingCommand(35.0, math.pi / 2, 3.0), 20.0)
    assert all(abs(x.climb_rate_mps - 3.0) < 0.3 for x in log[int(5.0 / DT) :])
    assert s.airspeed_mps == pytest.approx(35.0, abs=0.5)
    s, log = fly_command(s, FixedWingCommand(30.0, 0.0, -2.0), 20.0)
    assert all(abs(x.climb_rate_mps + 2.0) < 0.3 for x in log[int(8.0 / DT) :])
    assert s.airspeed_mps == pytest.approx(30.0, abs=0.5)
    # Asked beyond the envelope: speed clamped to [min, max], climb to the limit.
    s, _ = fly_command(s, FixedWingCommand(5.0, math.nan, 20.0), 25.0)
    assert s.airspeed_mps == pytest.approx(PERF.min_airspeed_mps, abs=0.6)
    assert s.climb_rate_mps == pytest.approx(PERF.max_climb_mps, abs=0.3)
    assert not s.stalled


def test_steady_wind_moves_the_plane_over_the_ground_not_through_the_air():
    wind = (0.0, 10.0, 0.0)
    s, log = fly_command(level(300.0, wind=wind), FixedWingCommand(39.0, 0.0, 0.0), 20.0, wind=wind)
    assert s.airspeed_mps == pytest.approx(39.0, abs=0.05)
    assert s.velocity_ned_mps[0] == pytest.approx(39.0, abs=0.1)
    assert s.velocity_ned_mps[1] == pytest.approx(10.0, abs=0.1)
    assert abs(s.beta_rad) < math.radians(0.5) and abs(s.position_ned_m[2] + 300.0) < 0.5


def test_dryden_turbulence_is_flown_through_holding_course_height_and_speed():
    mean = (0.0, 6.0, 0.0)
    wind = DrydenTurbulence("moderate", seed=3, mean_wind_ned_mps=mean)
    plane = SimulatedPlane(PERF, level(100.0, wind=mean), wind=wind, model=SixDofPlaneModel(P))
    guidance = FixedWingGuidance(PERF)  # course north at 39 m/s over the ground, altitude 100 m
    sp = Setpoint(position_ned_m=(math.nan, math.nan, -100.0), velocity_ned_mps=(39.0, 0.0, math.nan))
    log = []
    for i in range(int(60.0 / DT)):
        if i % 8 == 0:
            s = plane.state
            cmd = guidance.update(
                s.position_ned_m, s.velocity_ned_mps, s.heading_rad, s.airspeed_mps, sp, 8 * DT
            )
        plane.advance(cmd, DT)
        log.append(plane.state)
    alts = [-s.position_ned_m[2] for s in log]
    speeds = [s.airspeed_mps for s in log]
    courses = [math.atan2(s.velocity_ned_mps[1], s.velocity_ned_mps[0]) for s in log]
    assert max(abs(a - 100.0) for a in alts) < 15.0  # measured 9.2 m (the guidance's 5 s altitude loop)
    assert max(abs(v - 39.0) for v in speeds) < 7.0  # measured 4.1 m/s
    assert max(abs(c) for c in courses[2000:]) < math.radians(10.0)  # measured 4.5 deg
    assert not any(s.stalled for s in log)
    # It was turbulent: the airspeed really moved (measured sigma 1.2 m/s).
    mean_v = sum(speeds) / len(speeds)
    assert math.sqrt(sum((v - mean_v) ** 2 for v in speeds) / len(speeds)) > 0.5


def test_saturated_surfaces_and_garbage_inputs_never_give_nan():
    rng = random.Random(7)
    s = level(3000.0)
    saturated = 0
    for i in range(int(60.0 / DT)):
        if i % 400 == 0:
            c = Controls(
                rng.choice([rng.uniform(-2, 2), math.nan, math.inf]),
                rng.uniform(-2, 2),
                rng.choice([rng.uniform(-2, 2), -math.inf]),
                rng.choice([rng.uniform(-1, 2), math.nan]),
            )
        s = step(s, c, (rng.uniform(-15, 15), 0.0, 0.0), DT, P)
        saturated += abs(s.controls.elevator_rad) == P.max_elevator_rad
        assert all(math.isfinite(v) for v in s.position_ned_m + s.velocity_body_mps + s.body_rates_radps)
        assert all(math.isfinite(v) for v in s.controls[:4])
    assert saturated > 0
    # The documented replacements: NaN -> neutral, +-inf and out-of-range -> the limit.
    applied = step(level(3000.0), Controls(math.nan, math.inf, -math.inf, math.nan), CALM, DT, P).controls
    assert applied[:4] == (0.0, P.max_elevator_rad, -P.max_rudder_rad, 0.0)
    applied = step(level(3000.0), Controls(-3.0, -3.0, 3.0, 2.0), CALM, DT, P).controls
    assert applied[:4] == (-P.max_aileron_rad, -P.max_elevator_rad, P.max_rudder_rad, 1.0)
    nan_wind = step(level(3000.0), Controls(), (math.nan, 0.0, 0.0), DT, P)
    calm = step(level(3000.0), Controls(), CALM, DT, P)
    assert nan_wind[:4] == calm[:4] and nan_wind.airspeed_mps == calm.airspeed_mps  # taken as calm
    # The NDI asked for the impossible (and for NaN) saturates and stays finite.
    ndi = FixedWingNdi(P)
    s = level(3000.0)
    for i in range(int(40.0 / DT)):
        if i % 400 == 0:
            cmd = FixedWingCommand(
                rng.choice([rng.uniform(-50, 100), math.nan]),
                rng.choice([rng.uniform(-10, 10), math.nan]),
                rng.choice([rng.uniform(-40, 40), math.nan]),
                throttle_idle=rng.random() < 0.2,
            )
        if i % 4 == 0:
            c = ndi.update(s, cmd, PERF)
            assert all(math.isfinite(v) for v in c[:4])
        s = step(s, c, CALM, DT, P)
        assert all(math.isfinite(v) for v in s.position_ned_m + s.body_rates_radps)
    c = ndi.update_orders(s, 3.0, math.nan, math.inf)
    assert all(math.isfinite(v) for v in c[:4])
    assert max(abs(c.aileron_rad), abs(c.rudder_rad)) == pytest.approx(P.max_aileron_rad)


# ---------------------------------------------------------------------- launcher and belly skid
@pytest.mark.parametrize("headwind_mps", [0.0, 6.0])
def test_launcher_releases_at_the_launch_airspeed(headwind_mps):
    wind = (-headwind_mps, 0.0, 0.0)  # blowing from the north, the launch heads north
    s = state_on_launcher((0.0, 0.0, 0.0), 0.0, P)
    for _ in range(400):  # on the cradle without the launch: stays put
        s = step(s, Controls(throttle=1.0), wind, DT, P)
    assert s.on_ground and s.on_launcher and s.position_ned_m == (0.0, 0.0, -P.rail_height_m)
    k = 0
    while s.on_ground:
        s = step(s, Controls(throttle=1.0, launch=True), wind, DT, P)
        k += 1
        assert k < 4000
    assert not s.on_launcher and s.body_rates_radps == (0.0, 0.0, 0.0)
    assert s.airspeed_mps == pytest.approx(P.launch_release_airspeed_mps, abs=0.05)
    assert s.velocity_ned_mps[0] == pytest.approx(P.launch_release_airspeed_mps - headwind_mps, abs=0.05)
    assert s.alpha_rad == pytest.approx(P.rail_pitch_rad, abs=1e-6)
    # Released at the cradle's angle of attack the wing carries the weight: no drop.
    ndi = FixedWingNdi(P)
    low = -math.inf
    for i in range(int(5.0 / DT)):
        if i % 4 == 0:
            c = ndi.update(s, FixedWingCommand(39.0, 0.0, 4.0), PERF)
        s = step(s, c, wind, DT, P)
        low = max(low, s.position_ned_m[2])
    assert low < -P.rail_height_m + 0.3
    assert -s.position_ned_m[2] > 10.0


def test_belly_touchdown_records_the_sink_rate_and_skids_to_a_stop():
    s = level(20.0, airspeed_mps=30.0)
    s, _ = fly_command(s, FixedWingCommand(30.0, 0.0, -2.0), 8.0)
    s_air = s
    log = []
    while not s.on_ground:
        log.append(s)
        s = step(s, s.controls, CALM, DT, P)
    sink_before = log[-1].velocity_ned_mps[2]
    assert s.touchdown_descent_mps == pytest.approx(sink_before, abs=0.05)
    assert s.touchdown_descent_mps == pytest.approx(2.0, abs=0.3)
    assert s.position_ned_m[2] == 0.0 and s.velocity_ned_mps[2] == 0.0
    roll, pitch, _ = s.euler_rad
    assert roll == 0.0 and pitch == 0.0
    v0 = math.hypot(*s.velocity_ned_mps[:2])
    start = s.position_ned_m
    for _ in range(int(10.0 / DT)):
        s = step(s, Controls(throttle=1.0), CALM, DT, P)  # a belly lander cannot drive off
        assert s.position_ned_m[2] == 0.0
    assert s.velocity_ned_mps == (0.0, 0.0, 0.0) and s.on_ground and not s.on_launcher
    skid = math.dist(start, s.position_ned_m)
    assert skid == pytest.approx(v0 * v0 / (2.0 * P.skid_friction_coeff * GRAVITY_MPS2), rel=0.02)
    assert s_air.airspeed_mps > 20.0


def test_simulated_plane_with_the_6dof_reports_throttle_and_power():
    plane = SimulatedPlane(PERF, level(300.0), model=SixDofPlaneModel(P))
    for _ in range(400):
        plane.advance(FixedWingCommand(39.0, 0.0, 0.0), DT)
    assert plane.throttle_fraction == pytest.approx(trim(39.0, P).throttle, abs=0.02)
    assert plane.state.thrust_n == pytest.approx(trim(39.0, P).thrust_n, rel=0.02)
    assert plane.propulsion_power_w > plane.state.thrust_n * 39.0  # thrust power / efficiency
    with pytest.raises(ValueError, match="control_every"):
        SixDofPlaneModel(P, control_every=0)


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"omega_phi": math.nan}, "omega_phi must be finite"),
        ({"k_beta": -1.0}, "k_beta must be finite and >= 0"),
        ({"omega_v": "fast"}, "omega_v must be finite"),
        ({"omega_q": 0.0}, "rate-loop bandwidths must be > 0"),
    ],
)
def test_bad_ndi_gains_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        NdiGains(**bad)


# ---------------------------------------------------------------------- the SITL plane on the 6-DOF
def build(dialect="px4", wind=CALM, heading_rad=0.0, **params) -> Autopilot:
    """The whole vehicle in-process, as sitl.vehicle_process.build_autopilot makes it, on the 6-DOF."""
    cfg = VehicleConfig(
        sysid=1,
        home=HOME,
        dialect=dialect,
        vehicle="plane",
        plane_model="6dof",
        wind_ned_mps=wind,
        yaw_rad=heading_rad,
        param_overrides=params,
    )
    ap = build_autopilot(cfg)
    run(ap, 3.1)  # GPS fix
    return ap


def run(ap, seconds, until=None, log=None):
    for k in range(int(round(seconds * RATE_HZ))):
        ap.tick()
        if log is not None:
            log.append((ap.t_s, ap.sim.state))
        if until is not None and k % 20 == 0 and until(ap):
            return True
    return until is None


def loiter_radius(ap, wind_mps=0.0) -> float:
    """The radius the guidance flies: the parameter, raised to 1.5 x the bank-limited turn."""
    p = ap.sim.params
    v = p.cruise_airspeed_mps + wind_mps
    return max(
        abs(ap.settings.plane.loiter_radius_m), 1.5 * v * v / (GRAVITY_MPS2 * math.tan(p.max_bank_rad))
    )


def test_plane_model_choice_and_envelope_parameters():
    assert PlaneAirframe.create(0.0, SteadyWind(), GpsSpec(), 1).plane_model == "low_order"
    with pytest.raises(ValueError, match="unknown plane model"):
        PlaneAirframe.create(0.0, SteadyWind(), GpsSpec(), 1, model="7dof")
    ap = build("px4")  # the parameter defaults are the airframe's envelope, not PX4's 15 m/s trainer
    assert (ap.params["FW_AIRSPD_MIN"], ap.params["FW_AIRSPD_TRIM"], ap.params["FW_AIRSPD_MAX"]) == (
        22,
        39,
        47,
    )
    assert ap.params["NAV_LOITER_RAD"] == pytest.approx(loiter_radius(ap), abs=1.0)
    p = ap.sim.params
    assert ap.airframe.plane_model == "6dof"
    assert (p.min_airspeed_mps, p.cruise_airspeed_mps, p.max_airspeed_mps) == (22.0, 39.0, 47.0)
    assert p.max_bank_rad == P.max_bank_rad and p.max_climb_mps == P.max_climb_mps
    assert ap.airframe.guidance.params is p
    ap = build("ardupilot", AIRSPEED_CRUISE=33.0, AIRSPEED_MIN=25.0, ROLL_LIMIT_DEG=35.0)
    p = ap.sim.params
    assert (p.min_airspeed_mps, p.cruise_airspeed_mps, p.max_airspeed_mps) == (25.0, 33.0, 47.0)
    assert p.max_bank_rad == pytest.approx(math.radians(35.0))


@pytest.mark.parametrize("wind", [CALM, (4.0, -3.0, 0.0)])
def test_sitl_launch_climb_out_to_100_m_loiter_and_glide_slope_landing(wind):
    ap = build("px4", wind=wind, MIS_TAKEOFF_ALT=100.0)
    assert ap.landed and ap.sim.state.on_launcher
    assert ap.arm() == cmdr.ACCEPTED
    assert ap.request_mode(FlightMode.TAKEOFF) == cmdr.ACCEPTED
    log = []
    assert run(ap, 90.0, lambda ap: ap.mode is FlightMode.HOLD, log)
    released = next(s for _, s in log if not s.on_ground)
    assert released.airspeed_mps == pytest.approx(P.launch_release_airspeed_mps, abs=0.3)  # + crosswind
    assert all(
        s.position_ned_m[2] < -P.rail_height_m + 0.3 for _, s in log if not s.on_ground
    )  # no sink back
    assert -ap.sim.state.position_ned_m[2] == pytest.approx(100.0, abs=2.5)
    assert max(s.airspeed_mps for _, s in log) < 47.0
    # HOLD after the take-off: a loiter about the take-off point at the guidance's radius.
    r = loiter_radius(ap, math.hypot(*wind[:2]))
    assert run(ap, 120.0, lambda ap: abs(math.hypot(*ap.sim.state.position_ned_m[:2]) - r) < 0.05 * r)
    run(ap, 15.0)
    circle = []
    run(ap, 40.0, log=circle)  # more than one lap (2 pi 233 m / 39 m/s = 37.5 s)
    d = [math.hypot(*s.position_ned_m[:2]) for _, s in circle]
    assert sum(d) / len(d) == pytest.approx(r, rel=0.05)  # measured 228.7 m for 232.6 m
    assert max(d) - min(d) < (0.02 if wind == CALM else 0.1) * r  # measured 0.5 m calm
    assert all(abs(-s.position_ned_m[2] - 100.0) < 3.0 for _, s in circle)
    assert all(abs(s.airspeed_mps - 39.0) < 1.0 for _, s in circle)

    assert ap.request_mode(FlightMode.LAND) == cmdr.ACCEPTED
    landing = []
    assert run(ap, 200.0, lambda ap: ap.landed, landing)
    s = ap.sim.state
    assert s.on_ground and math.hypot(*s.velocity_ned_mps[:2]) < 1.0
    assert s.touchdown_descent_mps < 0.6  # measured 0.23 m/s after the idle flare (asked 0.25)
    # The final (the plane circles down to the final's entry height, 200 m tan 5 deg = 17.5 m,
    # then captures it): from 12 m to 3 m it sinks on the 5 deg glide slope at idle, at about the
    # landing airspeed. The clean airframe (L/D 14, no flaps) glides a 5 deg slope at ~25 m/s at
    # idle: it arrives a little above the 22 m/s asked.
    k = max(i for i, (_, x) in enumerate(landing) if -x.position_ned_m[2] >= 12.0)
    final = [x for _, x in landing[k:] if -x.position_ned_m[2] > 3.0]
    assert len(final) > 400 * 3  # 9 m at 1.9 m/s: about 5 s
    for x in final[::40]:
        slope = -x.climb_rate_mps / math.hypot(*x.velocity_ned_mps[:2])
        assert slope == pytest.approx(math.tan(math.radians(5.0)), abs=0.01)  # measured 0.081-0.085
        assert PERF.min_airspeed_mps - 1.0 < x.airspeed_mps < PERF.min_airspeed_mps + 4.0
    assert not any(x.stalled for _, x in landing)
    assert "Landing detected" in [t.text for t in ap.status_texts]


def _item(command, north=0.0, east=0.0, alt=0.0, p1=0.0):
    geo = ned_to_geodetic((north, east, 0.0), HOME)
    return MissionItem(
        seq=0, frame=FRAME_GLOBAL_RELATIVE_ALT_INT, command=command, current=0, param1=p1, param2=0.0,
        param3=0.0, param4=0.0, x=round(geo.lat_deg * 1e7), y=round(geo.lon_deg * 1e7), z=alt,
    )  # fmt: skip


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_sitl_mission_then_rtl_loiters_over_home_in_wind(dialect):
    wind = (3.0, -4.0, 0.0)  # 5 m/s
    rtl = {"RTL_RETURN_ALT": 110.0} if dialect == "px4" else {"ALT_HOLD_RTL": 11000}  # climbs to return
    ap = build(dialect, wind=wind, **rtl)
    speed = MissionItem(
        seq=0, frame=FRAME_MISSION, command=DO_CHANGE_SPEED, current=0, param1=1.0, param2=35.0, param3=-1.0,
        param4=0.0, x=0, y=0, z=0.0,
    )  # fmt: skip
    items = [
        _item(NAV_TAKEOFF, alt=60.0),
        speed,  # fly the legs at 35 m/s over the ground
        _item(NAV_WAYPOINT, 700.0, 0.0, 90.0),
        _item(NAV_WAYPOINT, 700.0, 700.0, 90.0),
        _item(NAV_LOITER_TIME, 0.0, 700.0, 90.0, p1=20.0),
    ]
    if dialect == "ardupilot":
        items = [dataclasses.replace(items[1], frame=FRAME_GLOBAL)] + items  # seq 0 is home
    ap.missions.replace(
        MISSION, [dataclasses.replace(it, seq=k, mission_type=MISSION) for k, it in enumerate(items)]
    )
    reached = []
    ap.on_item_reached = lambda seq: reached.append((seq, ap.t_s, ap.sim.state.position_ned_m))
    first = ap.missions.first_seq
    assert ap.arm() == cmdr.ACCEPTED
    assert ap.request_mode(FlightMode.MISSION) == cmdr.ACCEPTED
    log = []
    assert run(ap, 250.0, lambda ap: any(seq == first + 4 for seq, _, _ in reached), log)
    assert [seq for seq, _, _ in reached if seq != first + 1] == [first, first + 2, first + 3, first + 4]
    radius = ap.settings.acceptance_radius_m
    for seq, ne in ((first + 2, (700.0, 0.0)), (first + 3, (700.0, 700.0))):
        _, _, p = next(r for r in reached if r[0] == seq)
        assert math.hypot(p[0] - ne[0], p[1] - ne[1]) <= radius + 0.05
        assert -p[2] == pytest.approx(90.0, abs=max(1.0, radius))
    # The east-bound leg, once straight: 35 m/s over the ground, whatever the wind.
    t2, t3 = (next(t for seq, t, _ in reached if seq == k) for k in (first + 2, first + 3))
    leg = [s for t, s in log if t2 + 12.0 < t < t3 - 2.0]
    assert leg and all(math.hypot(*s.velocity_ned_mps[:2]) == pytest.approx(35.0, abs=1.0) for s in leg)
    assert ap.request_mode(FlightMode.RTL) == cmdr.ACCEPTED
    assert run(ap, 120.0, lambda ap: math.hypot(*ap.sim.state.position_ned_m[:2]) < 300.0)
    run(ap, 40.0)
    circle = []
    run(ap, 45.0, log=circle)
    r = loiter_radius(ap, math.hypot(*wind[:2]))
    d = [math.hypot(*s.position_ned_m[:2]) for _, s in circle]
    assert sum(d) / len(d) == pytest.approx(r, rel=0.08)
    assert max(d) - min(d) < 0.2 * r
    assert all(abs(-s.position_ned_m[2] - 110.0) < 3.0 for _, s in circle)
    assert ap.armed and not ap.landed


def test_on_the_launcher_in_wind_the_heading_is_the_yaw():
    s = state_on_launcher((0.0, 0.0, 0.0), 1.0, P)
    s = step(s, Controls(), (5.0, 5.0, 0.0), DT, P)
    assert s.heading_rad == pytest.approx(1.0, abs=1e-9) and s.airspeed_mps == pytest.approx(math.sqrt(50.0))


def test_the_6dof_plane_process_flies_for_a_mavlink_client():
    """`python -m sitl --vehicle plane --plane-model 6dof` over UDP with pymavlink: a fixed-wing
    heartbeat, takeoff (launch, climb-out) to MIS_TAKEOFF_ALT, loiter at cruise airspeed in HOLD,
    then LAND down a glide slope to a belly landing and auto-disarm."""
    v = Vehicle(
        speedup=20.0, extra=["--vehicle", "plane", "--plane-model", "6dof", "--param", "MIS_TAKEOFF_ALT=60"]
    )
    try:
        hb = v.recv("HEARTBEAT", 3.0)
        assert (
            hb.type == mavutil.mavlink.MAV_TYPE_FIXED_WING
            and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        )
        v.wait_fix()
        assert v.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert v.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)).result == 0
        up = v.recv("LOCAL_POSITION_NED", 30.0, lambda m: m.z < -55.0)
        assert up is not None, "no climb-out to 60 m"
        # HOLD after takeoff: a loiter at the airframe's cruise airspeed.
        hud = v.recv("VFR_HUD", 10.0, lambda m: m.alt > HOME.alt_m + 55.0 and abs(m.airspeed - 39.0) < 3.0)
        assert hud is not None, "not at cruise airspeed in the loiter"
        land = codec_for("px4", "plane").set_mode_params(FlightMode.LAND)
        ack = v.command(
            mavutil.mavlink.MAV_CMD_DO_SET_MODE, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *land
        )
        assert ack.result == 0
        down = v.recv(
            "EXTENDED_SYS_STATE", 60.0, lambda m: m.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND
        )
        assert down is not None, "no touchdown"
        disarmed = v.recv(
            "HEARTBEAT", 30.0, lambda m: not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        )
        assert disarmed is not None, "not disarmed after landing"
        truth = v.recv("SIM_STATE", 3.0)
        assert truth.alt == pytest.approx(HOME.alt_m, abs=0.5)
    finally:
        v.close()
