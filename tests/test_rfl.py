"""Robust feedback linearization (Zhao 2012 ch. 5) on the full quadcopter model, and its LMI certificate.

Bounds were measured (see the numbers in each test) and set with margin.
"""

import math
import random

import numpy as np
import pytest
from conftest import assert_tracks_in_gust, finite_state, fly_yaw_step_after_rate_limit_change

from vehicles.control.closed_loop import hover_state, run_reference
from vehicles.control.euler_dynamics import body_rates, euler_from_quat
from vehicles.control.pid import mix
from vehicles.control.references import circle_reference, helix_reference, step_reference
from vehicles.control.rfl import (
    RobustFeedbackLinearization,
    attitude_body_torque_reference,
    certify_attitude_gains,
    max_certified_r,
)
from vehicles.control.setpoint import FlightLimits, Setpoint
from vehicles.environment import GpsSpec
from vehicles.frames import quat_from_euler
from vehicles.quadcopter import QuadParams
from vehicles.simulated_quad import SimulatedQuad

P = QuadParams()
START = (0.0, 0.0, -10.0)
KP = (100.0, 100.0, 196.0)
KD = (20.0, 20.0, 30.0)


def fly(setpoint_of_t, seconds, limits=None, controller=None):
    """Closed loop through SimulatedQuad.fly; returns (sim, controller, samples of (t, state, out))."""
    ctrl = controller or RobustFeedbackLinearization(P, limits)
    ctrl.reset(0.0)
    sim = SimulatedQuad(P, hover_state(START, P), gps=GpsSpec(fix_delay_s=0.0))
    samples = []
    for k in range(int(round(seconds * 400))):
        out = sim.fly(ctrl, setpoint_of_t(k / 400.0), 1.0 / 400.0)
        samples.append((k / 400.0, sim.state, out))
    return sim, ctrl, samples


def tilt_of(s):
    qw, qx, qy, qz = s.attitude_q
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))


# ---------------------------------------------------------------- the control law itself


def test_hot_path_torque_is_the_euler_lagrange_law_with_m_c_and_body_torque():
    """tau_body = W^-T (M(eta) u + C(eta, eta_dot) eta_dot) with euler_dynamics, to rounding."""
    rng = random.Random(3)
    compared = 0
    for _ in range(50):
        eta = (rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0))
        eta_dot = tuple(rng.uniform(-0.5, 0.5) for _ in range(3))
        ctrl = RobustFeedbackLinearization(P)
        ctrl.reset(eta[2] + rng.uniform(-0.02, 0.02))  # the yaw authority is small: stay unsaturated
        sp = Setpoint(position_ned_m=START)
        out = ctrl.update(
            START, (0.0, 0.0, 0.0), quat_from_euler(*eta), body_rates(*eta[:2], *eta_dot), sp, 1e-3
        )
        t = ctrl.last_target
        e = (eta[0] - t.roll_rad, eta[1] - t.pitch_rad, math.remainder(eta[2] - t.yaw_rad, 2 * math.pi))
        ff = (t.roll_rate_ff_radps, t.pitch_rate_ff_radps, t.yaw_rate_ff_radps)
        u = tuple(-KD[i] * (eta_dot[i] - ff[i]) - KP[i] * e[i] for i in range(3))
        tau = attitude_body_torque_reference(eta[0], eta[1], eta_dot, u, P.ixx_kgm2, P.iyy_kgm2, P.izz_kgm2)
        thrust = P.mass_kg * 9.81 / (math.cos(eta[0]) * math.cos(eta[1]))
        expected = mix(thrust, *tau, P)
        if not expected.saturated:
            assert out.rotor_cmd_rpm == pytest.approx(expected.rotor_cmd_rpm, rel=1e-9)
            compared += 1
    assert compared >= 25  # most of these states fit inside the rotors' range


def test_position_loop_runs_at_100_hz_and_attitude_loop_at_1_khz():
    ctrl = RobustFeedbackLinearization(P)
    assert ctrl.inner_rate_hz == 1000.0
    calls = []
    inner = ctrl.translational.update
    ctrl.translational.update = lambda *a: calls.append(a[-1]) or inner(*a)
    fly(lambda t: Setpoint(position_ned_m=START, yaw_rad=0.0), 0.1, controller=ctrl)
    assert len(calls) == 10 and calls[0] == pytest.approx(0.01)


def test_motor_lag_leaves_the_thesis_gains_stable_with_the_documented_poles():
    for kp, kd, slow in ((100.0, 20.0, -6.39), (196.0, 30.0, -7.76)):
        roots = np.roots([P.motor_time_constant_s, 1.0, kd, kp])
        assert max(roots.real) < 0.0
        real = [r.real for r in roots if abs(r.imag) < 1e-9]
        assert real[0] == pytest.approx(slow, abs=0.01)


# ---------------------------------------------------------------- tracking in a 1 m/s gust


@pytest.mark.parametrize(
    ("name", "reference", "rms_bound_m", "max_bound_m", "settle_s"),
    [
        # measured rms / max: step 0.048 / 0.083, circle 0.044 / 0.084, helix 0.044 / 0.079
        ("step", step_reference(START), 0.08, 0.13, 5.0),
        ("circle", circle_reference(START), 0.08, 0.14, 3.0),
        ("helix", helix_reference(START), 0.08, 0.14, 3.0),
    ],
)
def test_tracks_references_in_a_1_mps_gust(name, reference, rms_bound_m, max_bound_m, settle_s):
    # final: the gust is over by t = 11 s; measured 0.000-0.019
    assert_tracks_in_gust("rfl", name, reference, rms_bound_m, max_bound_m, 0.05, settle_s, max_tilt_rad=0.8)


def test_position_step_settles_without_overshoot():
    m = run_reference("rfl", "step", step_reference(START), 8.0, settle_s=0.0)
    e = m.errors_m
    settled = next(i for i in range(len(e)) if all(x < 0.05 for x in e[i:])) / 400.0
    assert settled < 4.5  # measured 3.4-3.5 s for the 3 m step
    assert m.final_error_m < 0.005


# ---------------------------------------------------------------- saturation and limits


def test_50_m_step_flies_at_the_speed_limit_without_nan_or_large_tilt():
    lim = FlightLimits(max_speed_xy_mps=2.0, max_climb_mps=1.2, max_descent_mps=1.2)  # thesis Table 5.1
    sim, _, samples = fly(lambda t: Setpoint(position_ned_m=(30.0, 40.0, -10.0), yaw_rad=0.0), 32.0, lim)
    assert all(finite_state(s) for _, s, _ in samples)
    speeds = [math.hypot(*s.velocity_ned_mps[:2]) for _, s, _ in samples]
    assert max(speeds) < 2.0 * 1.2  # measured 2.22 (attitude lag overshoot)
    cruise = speeds[int(10 * 400) : int(20 * 400)]
    assert min(cruise) > 1.9 and max(cruise) < 2.05
    assert max(tilt_of(s) for _, s, _ in samples) < 0.55  # measured 0.43, the tilt limit is 0.79
    assert math.dist(sim.state.position_ned_m, (30.0, 40.0, -10.0)) < 0.05


def test_large_yaw_step_saturates_yaw_only_and_stays_in_place():
    sim, _, samples = fly(lambda t: Setpoint(position_ned_m=START, yaw_rad=3.1), 6.0)
    assert all(finite_state(s) for _, s, _ in samples)
    assert any(out.saturated_axes for _, _, out in samples)  # the yaw torque authority is ~13 rad/s^2
    yaw_rates = [abs(s.body_rates_radps[2]) for _, s, _ in samples]
    assert max(yaw_rates) < FlightLimits().max_yaw_rate_radps * 1.2  # measured 1.07 x
    assert euler_from_quat(sim.state.attitude_q)[2] == pytest.approx(3.1, abs=0.02)
    assert max(math.dist(s.position_ned_m, START) for _, s, _ in samples) < 0.1  # measured 0.046


def test_setpoint_demanding_more_than_max_thrust_is_capped_and_flown():
    f_max = 4.0 * P.rotor_max_thrust_n

    def sp(t):
        if t < 1.5:
            return Setpoint(acceleration_ned_mps2=(0.0, 0.0, -40.0), yaw_rad=0.0)
        return Setpoint(position_ned_m=(0.0, 0.0, -25.0), yaw_rad=0.0)

    sim, _, samples = fly(sp, 12.0)
    assert all(finite_state(s) for _, s, _ in samples)
    assert max(out.collective_thrust_n for _, _, out in samples) <= 0.9 * f_max / min(
        math.cos(tilt_of(s)) for _, s, _ in samples
    )
    climb = -samples[int(1.5 * 400)][1].velocity_ned_mps[2]
    assert climb > 8.0  # (0.9 x 14.9 N / 0.68 kg - g) x 1.5 s, less drag
    assert max(tilt_of(s) for _, s, _ in samples) < 0.05
    assert math.dist(sim.state.position_ned_m, (0.0, 0.0, -25.0)) < 1.0


def test_limits_are_assignable_like_the_pid():
    ctrl = RobustFeedbackLinearization(P)
    ctrl.limits = FlightLimits(max_speed_xy_mps=1.0)
    _, _, samples = fly(
        lambda t: Setpoint(position_ned_m=(20.0, 0.0, -10.0), yaw_rad=0.0), 8.0, controller=ctrl
    )
    assert max(abs(s.velocity_ned_mps[0]) for _, s, _ in samples) < 1.2
    assert ctrl.last_velocity_sp[0] == pytest.approx(1.0)


def test_nonfinite_estimate_holds_the_last_command_and_never_gives_nan():
    ctrl = RobustFeedbackLinearization(P)
    ctrl.reset(0.0)
    bad_q = (math.nan, 0.0, 0.0, 0.0)
    out = ctrl.update(START, (0.0, 0.0, 0.0), bad_q, (0.0, 0.0, 0.0), Setpoint(), 1e-3)
    assert all(w == pytest.approx(P.rotor_min_rpm) for w in out.rotor_cmd_rpm)  # nothing valid yet: idle
    sp = Setpoint(position_ned_m=(1.0, 0.0, -10.0), yaw_rad=0.0)
    good = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.0), sp, 1e-3)
    held = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (math.inf, 0.0, 0.0), sp, 1e-3)
    assert held.rotor_cmd_rpm == good.rotor_cmd_rpm
    assert all(math.isfinite(w) for w in held.rotor_cmd_rpm)


# ---------------------------------------------------------------- LMI (5.35) certificate

ALPHA = 2.0


def test_certificate_lmi_is_negative_semidefinite_and_p_positive_definite():
    cert = certify_attitude_gains(KP, KD, r=15.0, alpha=ALPHA)
    assert cert is not None
    assert np.max(np.linalg.eigvalsh(0.5 * (cert.lmi + cert.lmi.T))) <= 1e-9
    assert np.min(np.linalg.eigvalsh(cert.p_matrix)) > 0.0
    assert cert.lam >= 0.0
    # What the certificate promises: dV/dt <= -alpha V for every perturbation with |g| <= r |x|.
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(KP), -np.diag(KD)]])
    b = np.vstack([np.zeros((3, 3)), np.eye(3)])
    p = cert.p_matrix
    rng = np.random.default_rng(0)
    for _ in range(2000):
        x = rng.normal(size=6)
        g = rng.normal(size=3)
        g *= 15.0 * np.linalg.norm(x) / np.linalg.norm(g) * rng.uniform(0.0, 1.0)
        xdot = a @ x + b @ g
        assert 2.0 * x @ p @ xdot <= -ALPHA * x @ p @ x + 1e-9


def test_absurd_bound_is_not_certified_and_the_largest_r_is_the_bounded_real_limit():
    assert certify_attitude_gains(KP, KD, r=1e3, alpha=ALPHA) is None
    assert certify_attitude_gains(KP, KD, r=1.0, alpha=1e3) is None  # faster than the poles
    r_max = max_certified_r(KP, KD, ALPHA)
    assert r_max == pytest.approx(17.78, rel=0.01)  # documented in rfl.py
    # Bounded-real lemma: r_max = 1 / |(sI - A - alpha/2 I)^-1 B|_inf, by a frequency sweep.
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(KP), -np.diag(KD)]]) + 0.5 * ALPHA * np.eye(6)
    b = np.vstack([np.zeros((3, 3)), np.eye(3)])
    peak = max(
        np.linalg.norm(np.linalg.solve(1j * w * np.eye(6) - a, b), 2) for w in np.linspace(0.0, 40.0, 4001)
    )
    assert r_max == pytest.approx(1.0 / peak, rel=0.01)
    assert certify_attitude_gains(KP, KD, r=0.99 * r_max, alpha=ALPHA) is not None
    assert certify_attitude_gains(KP, KD, r=1.01 * r_max, alpha=ALPHA) is None
    # The thesis's literal form (g on every state) certifies far less.
    assert max_certified_r(KP, KD, ALPHA, full_state_disturbance=True) == pytest.approx(0.796, rel=0.01)


def test_certificate_rejects_bad_arguments():
    with pytest.raises(ValueError):
        certify_attitude_gains(KP, KD, r=math.nan, alpha=ALPHA)
    with pytest.raises(ValueError):
        certify_attitude_gains(KP, KD, r=1.0, alpha=-1.0)


def test_rate_limit_assigned_in_flight_takes_effect_on_the_next_position_step():
    """The per-call constants (error clamps) follow a FlightLimits assigned mid-flight."""
    peak_radps, final_yaw_rad, finite = fly_yaw_step_after_rate_limit_change(
        RobustFeedbackLinearization(P), P, START, yaw_rate_limit_radps=1.0
    )
    assert finite
    # measured peak 1.20 rad/s (3.74 rad/s with the default 3.5 rad/s limit)
    assert peak_radps < 1.4
    assert final_yaw_rad == pytest.approx(2.0, abs=0.02)
