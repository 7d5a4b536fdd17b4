"""Rigid-body physics of the quadcopter (vehicles/quadcopter.py)."""

import math

import pytest

from vehicles.frames import quat_from_euler
from vehicles.quadcopter import (
    GRAVITY_MPS2,
    QuadParams,
    QuadState,
    kinetic_plus_potential_energy_j,
    level_state_on_ground,
    rotor_thrusts_n,
    step,
)

P = QuadParams()
DT = 1.0 / 400.0
NO_WIND = (0.0, 0.0, 0.0)


def hovering(altitude_m=10.0, **kw) -> QuadState:
    h = P.hover_rpm
    return QuadState(
        position_ned_m=(0.0, 0.0, -altitude_m), rotor_speeds_rpm=(h, h, h, h), on_ground=False, **kw
    )


def run(state, cmd, seconds, wind=NO_WIND):
    for _ in range(int(round(seconds / DT))):
        state = step(state, cmd, wind, DT, P)
    return state


def test_thesis_airframe_numbers():
    assert P.mass_kg == 0.68 and P.arm_m == 0.17
    assert (P.ixx_kgm2, P.iyy_kgm2, P.izz_kgm2) == (0.007, 0.007, 0.012)
    assert P.weight_n == pytest.approx(6.671, abs=1e-3)
    # Full thrust is about 2.2 times the weight: room to climb and manoeuvre.
    assert 4 * P.rotor_max_thrust_n / P.weight_n == pytest.approx(2.23, abs=0.01)


def test_hover_thrust_equals_weight_and_the_vehicle_stays_put():
    s = hovering()
    assert sum(rotor_thrusts_n(s.rotor_speeds_rpm, P)) == pytest.approx(P.weight_n, rel=1e-12)
    h = P.hover_rpm
    s = run(s, (h, h, h, h), 5.0)
    assert s.position_ned_m == pytest.approx((0.0, 0.0, -10.0), abs=1e-9)
    assert s.velocity_ned_mps == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert s.attitude_q == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)


def test_free_fall_is_exact_without_drag():
    no_drag = QuadParams(drag_xy_n_per_mps=0.0, drag_z_n_per_mps=0.0)
    s = QuadState(position_ned_m=(0.0, 0.0, -100.0), velocity_ned_mps=(1.0, 0.0, 0.0), on_ground=False)
    t = 2.0
    for _ in range(int(round(t / DT))):
        s = step(s, (0.0, 0.0, 0.0, 0.0), NO_WIND, DT, no_drag)
    assert s.position_ned_m[2] == pytest.approx(-100.0 + 0.5 * GRAVITY_MPS2 * t * t, abs=1e-9)
    assert s.velocity_ned_mps[2] == pytest.approx(GRAVITY_MPS2 * t, abs=1e-9)
    assert s.position_ned_m[0] == pytest.approx(2.0, abs=1e-9)


def test_drag_gives_a_terminal_velocity():
    s = run(QuadState(position_ned_m=(0.0, 0.0, -5000.0), on_ground=False), (0.0, 0.0, 0.0, 0.0), 60.0)
    assert s.velocity_ned_mps[2] == pytest.approx(P.weight_n / P.drag_z_n_per_mps, rel=1e-3)


def test_no_energy_gain_without_input():
    """Tumbling and falling with rotors off: kinetic + potential energy never increases."""
    q = quat_from_euler(0.4, -0.3, 1.0)
    s = QuadState(
        position_ned_m=(0.0, 0.0, -200.0),
        velocity_ned_mps=(3.0, -2.0, 1.0),
        attitude_q=q,
        body_rates_radps=(4.0, -3.0, 2.0),
        on_ground=False,
    )
    energy = kinetic_plus_potential_energy_j(s, P)
    for _ in range(4000):
        s = step(s, (0.0, 0.0, 0.0, 0.0), NO_WIND, DT, P)
        e = kinetic_plus_potential_energy_j(s, P)
        assert e <= energy + 1e-9
        energy = e
    assert abs(math.fsum(c * c for c in s.attitude_q) - 1.0) < 1e-12


def test_motor_lag_is_first_order_with_the_datasheet_time_constant():
    s = QuadState(position_ned_m=(0.0, 0.0, -10.0), on_ground=False)
    cmd = (5000.0, 5000.0, 5000.0, 5000.0)
    s = run(s, cmd, P.motor_time_constant_s)
    assert s.rotor_speeds_rpm[0] == pytest.approx(5000.0 * (1 - math.exp(-1.0)), rel=1e-9)
    s = run(s, (1e6,) * 4, 1.0)
    assert s.rotor_speeds_rpm[0] == pytest.approx(
        P.rotor_max_rpm, rel=1e-6
    )  # commands beyond the limit saturate


def test_mixer_geometry_matches_the_thesis():
    h = P.hover_rpm
    # Rotor 4 (left) faster -> positive roll (right wing down); rotor 1 (front) faster -> nose up.
    rolled = run(hovering(), (h, h, h, h * 1.02), 0.2)
    assert (
        rolled.body_rates_radps[0] > 0.1 and abs(rolled.body_rates_radps[1]) < 0.01
    )  # only gyroscopic coupling
    pitched = run(hovering(), (h * 1.02, h, h, h), 0.2)
    assert pitched.body_rates_radps[1] > 0.1 and abs(pitched.body_rates_radps[0]) < 0.01
    # Rotors 2 and 4 faster -> positive yaw torque (kappa (T2 + T4 - T1 - T3)).
    yawed = run(hovering(), (h, h * 1.02, h, h * 1.02), 0.2)
    assert yawed.body_rates_radps[2] > 0.01


def test_never_below_ground_and_a_dropped_vehicle_comes_to_rest():
    s = QuadState(position_ned_m=(3.0, 4.0, -2.0), velocity_ned_mps=(2.0, 0.0, 0.0), on_ground=False)
    for _ in range(2000):
        s = step(s, (0.0, 0.0, 0.0, 0.0), NO_WIND, DT, P)
        assert s.position_ned_m[2] <= 0.0
    assert s.on_ground
    assert s.velocity_ned_mps == (0.0, 0.0, 0.0)
    rest = s.position_ned_m
    s = run(s, (0.0, 0.0, 0.0, 0.0), 1.0)
    assert s.position_ned_m == rest  # static friction: it does not slide


def test_idle_rotors_do_not_lift_and_full_thrust_does():
    s = level_state_on_ground((0.0, 0.0, 0.0))
    idle = (P.rotor_min_rpm,) * 4
    assert run(s, idle, 2.0).on_ground
    up = run(s, (P.rotor_max_rpm,) * 4, 1.0)
    assert not up.on_ground and up.position_ned_m[2] < -1.0


def test_wind_pushes_a_hovering_vehicle_downwind():
    h = P.hover_rpm
    s = run(hovering(), (h, h, h, h), 10.0, wind=(0.0, 4.0, 0.0))
    assert s.velocity_ned_mps[1] > 3.0  # it drifts east at nearly the wind speed
