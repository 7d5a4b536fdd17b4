"""NN-adaptive dynamic inversion with PCH (Zhao 2012 ch. 6) on the full quadcopter model.

Model error is injected for real: the controller believes an inertia 30 % lower than the
plant's, and the front rotor delivers only 80 % of the thrust it is commanded (a constant
disturbance torque of about 0.06 N m in pitch). Bounds were measured and set with margin.
"""

import math
import random
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import assert_tracks_in_gust, fly_yaw_step_after_rate_limit_change

from vehicles.control.closed_loop import hover_state, run_reference
from vehicles.control.euler_dynamics import body_rates, euler_from_quat
from vehicles.control.nn_adaptive import ChannelNN, NnAdaptiveController, NnConfig, lyapunov_pb
from vehicles.control.pid import SAT_PITCH, SAT_ROLL, SAT_YAW
from vehicles.control.references import circle_reference, helix_reference, step_reference
from vehicles.control.setpoint import Setpoint
from vehicles.environment import GpsSpec
from vehicles.quadcopter import QuadParams
from vehicles.simulated_quad import SimulatedQuad

P = QuadParams()
BELIEF = replace(P, ixx_kgm2=0.7 * P.ixx_kgm2, iyy_kgm2=0.7 * P.iyy_kgm2, izz_kgm2=0.7 * P.izz_kgm2)
START = (0.0, 0.0, -10.0)
TORQUE_AXES = SAT_ROLL | SAT_PITCH | SAT_YAW


class WeakFrontRotor:
    """Wraps a controller: rotor 1 gets sqrt(fraction) of its speed command, i.e. `fraction` of its thrust.

    Also records, per call, the attitude error to the position loop's target and the ControlOutput.
    """

    def __init__(self, ctrl, thrust_fraction=0.8):
        self.ctrl = ctrl
        self.inner_rate_hz = ctrl.inner_rate_hz
        self.scale = math.sqrt(thrust_fraction)
        self.tilt_errors_rad = []
        self.outputs = []

    def reset(self, yaw_rad):
        self.ctrl.reset(yaw_rad)

    @property
    def last_velocity_sp(self):
        return self.ctrl.last_velocity_sp

    def update(self, pos, vel, q, rates, sp, dt_s):
        out = self.ctrl.update(pos, vel, q, rates, sp, dt_s)
        roll, pitch, _ = euler_from_quat(q)
        t = self.ctrl.translational.last_target
        self.tilt_errors_rad.append(math.hypot(roll - t.roll_rad, pitch - t.pitch_rad))
        self.outputs.append((out.saturated_axes, out.hedge_radps2, roll, pitch))
        r1, r2, r3, r4 = out.rotor_cmd_rpm
        out.rotor_cmd_rpm = (r1 * self.scale, r2, r3, r4)
        return out


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


# ---------------------------------------------------------------- pieces of the law


def test_z_gains_solve_the_lyapunov_equation_of_the_error_dynamics():
    for kp, kd in ((100.0, 20.0), (196.0, 30.0)):
        a = np.array([[0.0, 1.0], [-kp, -kd]])
        p = sl.solve_continuous_lyapunov(a.T, -np.diag([kp * kp, kd * kd]))
        assert np.all(np.linalg.eigvalsh(p) > 0.0)
        assert lyapunov_pb(kp, kd) == pytest.approx((p[0, 1], p[1, 1]), rel=1e-12)


def test_activation_potentials_are_seeded_and_inside_0_1():
    a0 = [nn.a for nn in NnAdaptiveController(P, config=NnConfig(seed=7)).networks]
    a1 = [nn.a for nn in NnAdaptiveController(P, config=NnConfig(seed=7)).networks]
    a2 = [nn.a for nn in NnAdaptiveController(P, config=NnConfig(seed=8)).networks]
    assert a0 == a1 and a0 != a2
    assert all(0.0 < a < 1.0 for ch in a0 for a in ch) and all(len(ch) == 3 for ch in a0)


def test_update_step_is_equation_6_12_with_e_modification():
    """One adapt() step against a numpy transcription of (6.12)."""
    cfg = NnConfig()
    nn = ChannelNN(3, random.Random(1), cfg)
    rng = np.random.default_rng(2)
    nn.v = list(rng.normal(scale=0.5, size=18))
    nn.w = list(rng.normal(scale=0.5, size=4))
    gamma = tuple(rng.normal(size=6))
    gamma = (1.0, *gamma[1:])
    v_mat = np.array(nn.v).reshape(6, 3)
    w_vec = np.array(nn.w)
    a = np.array(nn.a)
    x = v_mat.T @ np.array(gamma)
    s = 1.0 / (1.0 + np.exp(-a * x))
    sigma = np.concatenate([[1.0], s])
    dsigma = np.vstack([np.zeros(3), np.diag(a * s * (1.0 - s))])  # zero row for the bias
    assert nn.output(gamma) == pytest.approx(w_vec @ sigma)
    z, dt = 0.7, 1e-3
    v_dot = -cfg.gamma_v * (np.outer(gamma, z * (w_vec @ dsigma)) + cfg.lambda_v * abs(z) * v_mat)
    w_dot = -cfg.gamma_w * ((sigma - dsigma @ x) * z + cfg.lambda_w * abs(z) * w_vec)
    nn.adapt(gamma, z, dt)
    assert np.array(nn.v).reshape(6, 3) == pytest.approx(v_mat + dt * v_dot, abs=1e-12)
    assert np.array(nn.w) == pytest.approx(w_vec + dt * w_dot, abs=1e-12)


def test_nothing_is_learned_inside_the_dead_zone():
    ctrl = NnAdaptiveController(P)
    m = run_reference("nn_adaptive", "hover", lambda t: Setpoint(position_ned_m=START, yaw_rad=0.0), 3.0,
                      controller=ctrl, settle_s=0.0)  # fmt: skip
    assert m.max_error_m < 1e-3
    assert ctrl.weight_norms() == (0.0, 0.0, 0.0)


def test_nonfinite_estimate_holds_the_last_command_and_never_gives_nan():
    ctrl = NnAdaptiveController(P)
    out = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), Setpoint(), 1e-3)
    assert all(w == pytest.approx(P.rotor_min_rpm) for w in out.rotor_cmd_rpm)  # nothing valid yet: idle
    sp = Setpoint(position_ned_m=(1.0, 0.0, -10.0), yaw_rad=0.0)
    good = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.1, 0.0), sp, 1e-3)
    held = ctrl.update(START, (0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp, 1e-3)
    assert held.rotor_cmd_rpm == good.rotor_cmd_rpm
    assert ctrl.weight_norms() == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- tracking in a 1 m/s gust


@pytest.mark.parametrize(
    ("name", "reference", "rms_bound_m", "max_bound_m", "settle_s"),
    [
        # measured rms / max: step 0.048 / 0.083, circle 0.044 / 0.084, helix 0.046 / 0.086
        ("step", step_reference(START), 0.08, 0.13, 5.0),
        ("circle", circle_reference(START), 0.08, 0.14, 3.0),
        ("helix", helix_reference(START), 0.08, 0.14, 3.0),
    ],
)
def test_tracks_references_in_a_1_mps_gust(name, reference, rms_bound_m, max_bound_m, settle_s):
    # final: the gust is over by t = 11 s; measured 0.000-0.023
    assert_tracks_in_gust("nn_adaptive", name, reference, rms_bound_m, max_bound_m, 0.06, settle_s)


# ---------------------------------------------------------------- what the NN is for


def test_nn_cuts_the_tracking_error_of_pure_dynamic_inversion_under_model_error():
    results = {}
    for adapt in (False, True):
        ctrl = NnAdaptiveController(BELIEF, config=NnConfig(adapt=adapt))
        plant = WeakFrontRotor(ctrl)
        m = run_reference(
            "nn_adaptive", "circle", circle_reference(START), 16.0, controller=plant, settle_s=8.0
        )
        assert m.finite
        results[adapt] = (m.rms_error_m, rms(plant.tilt_errors_rad[8000:]), ctrl)
    (di_pos, di_tilt, _), (nn_pos, nn_tilt, nn_ctrl) = results[False], results[True]
    # measured: position rms 0.355 m -> 0.13 m, tilt error rms 8.3 deg -> 2.7 deg
    assert di_pos > 0.25 and di_tilt > math.radians(6.0)  # the injected error is real
    assert nn_pos < 0.5 * di_pos
    assert nn_tilt < 0.5 * di_tilt
    assert nn_tilt < math.radians(4.0)  # down to the 2 deg dead-zone plus the transient
    # It learned the pitch torque deficit (weak front rotor: -8 rad/s^2 at hover, with 0.7 I).
    assert nn_ctrl.last_v_ad[1] < -5.0


# ---------------------------------------------------------------- saturation and PCH


def aggressive(t_s):
    """Steps of 25 m and full yaw reversals every 3 s (the mixer saturates yaw, roll/pitch and
    thrust), then from 18 s a hold at the start."""
    if t_s >= 18.0:
        return Setpoint(position_ned_m=START, yaw_rad=0.0)
    k = int(t_s // 3.0)
    pos = [(0.0, 0.0, -10.0), (25.0, 0.0, -15.0), (25.0, 25.0, -10.0), (0.0, 25.0, -20.0)][k % 4]
    return Setpoint(position_ned_m=pos, yaw_rad=3.0 if k % 2 else -3.0)


def fly_aggressive(pch: bool, seconds=26.0):
    ctrl = NnAdaptiveController(BELIEF, config=NnConfig(pch=pch))
    plant = WeakFrontRotor(ctrl)
    plant.reset(0.0)
    sim = SimulatedQuad(P, hover_state(START, P), gps=GpsSpec(fix_delay_s=0.0))
    peak = [0.0, 0.0, 0.0]
    finite = True
    for k in range(int(seconds * 400)):
        sim.fly(plant, aggressive(k / 400.0), 1.0 / 400.0)
        peak = [max(a, b) for a, b in zip(peak, ctrl.weight_norms())]
        s = sim.state
        finite &= all(math.isfinite(v) for v in (*s.position_ned_m, *s.attitude_q, *s.body_rates_radps))
    return plant, peak, finite, sim


def test_hedge_is_nonzero_exactly_when_the_mixer_saturates_a_torque_and_weights_stay_bounded():
    plant, peak, finite, sim = fly_aggressive(pch=True)
    assert finite
    saturated = [bool(axes & TORQUE_AXES) for axes, *_ in plant.outputs]
    hedged = [max(abs(h) for h in hedge) > 1e-9 for _, hedge, *_ in plant.outputs]
    assert sum(saturated) > 0.04 * len(saturated)  # measured 10 % of the calls
    assert saturated == hedged
    # Per axis: the hedge is an Euler-angle acceleration, W^-1 I^-1 (torque shortfall); mapped
    # back to body axes (W v_h) it is nonzero only about the axes the mixer reports.
    for axes, hedge, roll, pitch in plant.outputs:
        for bit, h in zip((SAT_ROLL, SAT_PITCH, SAT_YAW), body_rates(roll, pitch, *hedge)):
            if abs(h) > 1e-9:
                assert axes & bit
    # Weights bounded (measured peaks 0.8, 7.0, 2.1 for roll, pitch, yaw).
    assert max(peak) < 10.0
    assert math.dist(sim.state.position_ned_m, START) < 0.3  # and it is back in control at the end


def test_without_pch_the_nn_adapts_to_the_saturation_and_its_weights_grow():
    _, peak_on, _, _ = fly_aggressive(pch=True, seconds=15.0)
    plant_off, peak_off, finite, _ = fly_aggressive(pch=False, seconds=15.0)
    assert finite
    assert all(h == (0.0, 0.0, 0.0) for _, h, *_ in plant_off.outputs)
    # The yaw channel saturates most: without the hedge it learns the saturation as model error
    # (measured peak yaw weight norm 7.3 without PCH against 2.1 with it).
    assert peak_on[2] < 0.6 * peak_off[2]


# ---------------------------------------------------------------- the unrolled 1 kHz path


def random_network(seed, scale):
    rng = np.random.default_rng(seed)
    nn = ChannelNN(3, random.Random(seed), NnConfig())
    nn.v = list(rng.normal(scale=scale, size=18))
    nn.w = list(rng.normal(scale=scale, size=4))
    return nn, rng


def test_unrolled_step_is_output_then_adapt():
    """ChannelNN.step (3 neurons, unrolled) against output + adapt: same v_ad, same weights after."""
    for seed in range(40):
        scale = (0.1, 3.0, 30.0)[seed % 3]  # large weights drive the sigmoids into both tails
        a, rng = random_network(seed, scale)
        b, _ = random_network(seed, scale)
        g = rng.normal(size=5) * (1.0, 1.0, 5.0, 5.0, 5.0)
        z = None if seed % 4 == 0 else float(rng.normal(scale=20.0))
        dt = 1e-3
        out = a.step(*g, z, dt)
        gamma = (1.0, *g)
        assert out == pytest.approx(b.output(gamma), rel=1e-13, abs=1e-13)
        if z is not None:
            b.adapt(gamma, z, dt)
        assert a.v == pytest.approx(b.v, rel=1e-13, abs=1e-13)
        assert a.w == pytest.approx(b.w, rel=1e-13, abs=1e-13)


def test_unrolled_step_resets_a_network_with_a_nonfinite_output_then_adapts_from_zero():
    a, _ = random_network(1, 1.0)
    b, _ = random_network(1, 1.0)
    a.w[0] = b.w[0] = math.inf
    g = (0.05, 0.1, 0.2, -0.1, 0.3)
    assert a.step(*g, 2.0, 1e-3) == 0.0
    assert b._step_any(*g, 2.0, 1e-3) == 0.0
    assert a.v == b.v == [0.0] * 18
    assert a.w == pytest.approx(b.w, abs=1e-15)
    assert a.w[0] == pytest.approx(-1e-3 * 2.0)  # one (6.12) step from W = 0: -Gamma_W dt z
    assert all(math.isfinite(x) for x in a.w)


def test_fast_update_equals_the_per_channel_reference_path_while_adapting_and_saturating():
    """The controller's unrolled channels (and the skip of an untrained network inside the
    dead-zone) against the same controller running ChannelNN.output/adapt for every channel, in
    lockstep on the aggressive flight with model error (adaptation, saturation and hedge active)."""
    fast = NnAdaptiveController(BELIEF)
    ref = NnAdaptiveController(BELIEF)
    for nn in ref.networks:
        nn.step = nn._step_any
    plant = WeakFrontRotor(fast)
    plant.reset(0.0)
    ref.reset(0.0)
    sim = SimulatedQuad(P, hover_state(START, P), gps=GpsSpec(fix_delay_s=0.0))
    calls = {"n": 0, "adapting": 0, "saturated": 0}

    class Lockstep:
        inner_rate_hz = fast.inner_rate_hz

        def update(self, *args):
            before = fast.weight_norms()
            out_r = ref.update(*args)
            out = plant.update(*args)
            rpm_r = (out_r.rotor_cmd_rpm[0] * plant.scale, *out_r.rotor_cmd_rpm[1:])
            assert out.rotor_cmd_rpm == pytest.approx(rpm_r, rel=1e-12)
            assert out.hedge_radps2 == pytest.approx(out_r.hedge_radps2, rel=1e-9, abs=1e-9)
            assert out.saturated_axes == out_r.saturated_axes
            assert fast.last_v_ad == pytest.approx(ref.last_v_ad, rel=1e-12, abs=1e-12)
            calls["n"] += 1
            calls["adapting"] += fast.weight_norms() != before
            calls["saturated"] += out.saturated_axes != 0
            return out

    lock = Lockstep()
    for k in range(int(7.0 * 400)):
        sim.fly(lock, aggressive(k / 400.0), 1.0 / 400.0)
    for a, b in zip(fast.networks, ref.networks):
        assert a.v == pytest.approx(b.v, rel=1e-10, abs=1e-12)
        assert a.w == pytest.approx(b.w, rel=1e-10, abs=1e-12)
    assert calls["adapting"] > 0.5 * calls["n"] and calls["saturated"] > 0.02 * calls["n"]  # both exercised


def test_other_neuron_counts_use_the_generic_path_and_still_cancel_the_model_error():
    ctrl = NnAdaptiveController(BELIEF, config=NnConfig(hidden_neurons=5))
    assert len(ctrl.networks[0].w) == 6
    m = run_reference("nn_adaptive", "circle", circle_reference(START), 10.0, controller=WeakFrontRotor(ctrl),
                      settle_s=5.0)  # fmt: skip
    # measured 0.10 m RMS (3 neurons: 0.13 m; pure dynamic inversion: 0.35 m)
    assert m.finite and m.rms_error_m < 0.2
    assert ctrl.last_v_ad[1] < -5.0  # learned the pitch torque deficit


def test_rate_limit_assigned_in_flight_clamps_the_reference_model_at_once():
    """The per-call constants (reference-model command clamps) follow a FlightLimits assigned mid-flight."""
    peak_radps, final_yaw_rad, _finite = fly_yaw_step_after_rate_limit_change(
        NnAdaptiveController(P), P, START, yaw_rate_limit_radps=1.0
    )
    # measured peak 1.0003 rad/s (3.0 rad/s with the default 3.5 rad/s limit)
    assert peak_radps < 1.1
    assert final_yaw_rad == pytest.approx(2.0, abs=0.02)
