"""Sliding-mode controller with the PIDNN-tuned switching gain (vehicles/control/smc.py, Chen & Deng 2023).

What is checked, against the claims of spec chen2023_leader_follower.md section 6:
- tracking bounds on the step, circle and helix references in a 1 m/s 1-cosine gust, and the
  helix no worse than the cascaded PID (claim 6);
- V = s^2/2 decreases outside the boundary layer when rho_hat > |rho| (claim 3), on one channel
  with a known bounded disturbance;
- the switching gain stays positive and bounded and grows with the wind (claim 4);
- the piecewise-power reaching law chatters far less than the plain sign law (claim 5);
- Chen's scenario: displaced start, small initial attitude, converges to the helix (claim 7);
- saturation: a 50 m step under tight limits, a demand beyond the thrust, a yaw step that
  saturates the yaw torque; NaN estimates; invalid gains.
Bounds were measured (see the report) and set with margin.
"""

import functools
import math

import pytest

from vehicles.control.closed_loop import hover_state, run_reference
from vehicles.control.pid import SAT_YAW
from vehicles.control.references import REFERENCES
from vehicles.control.registry import make_controller
from vehicles.control.setpoint import FlightLimits, Setpoint
from vehicles.control.smc import (
    ChannelGains,
    SlidingChannel,
    SlidingModeController,
    SmcGains,
    switching,
)
from vehicles.environment import DiscreteGust, GpsSpec, SteadyWind
from vehicles.frames import euler_from_quat, quat_from_euler
from vehicles.quadcopter import QuadParams, QuadState
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

P = QuadParams()
START = (0.0, 0.0, -10.0)
DT = 1.0 / PHYSICS_RATE_HZ


def cosine_gust(peak_mps=1.0, t0_s=8.0, duration_s=4.0, direction=(0.6, 0.8, 0.0)):
    """The 1-cosine discrete gust: 0 -> peak -> 0 over duration_s from t0_s, along `direction`."""
    return DiscreteGust(tuple(peak_mps * d for d in direction), t0_s, duration_s)


@functools.cache
def _gust_run(controller: str, reference: str, reaching: str = "power"):
    ctrl = SlidingModeController(P, reaching=reaching) if controller == "smc" else None
    return run_reference(
        controller, reference, REFERENCES[reference](START), 16.0, wind=cosine_gust(), start_ned_m=START,
        settle_s=6.0, controller=ctrl,
    )  # fmt: skip


@pytest.mark.parametrize(
    "reference, rms_m, max_m",
    [("step", 0.06, 0.15), ("circle", 0.06, 0.12), ("helix", 0.15, 0.2)],
)
def test_tracks_references_in_a_1mps_gust(reference, rms_m, max_m):
    m = _gust_run("smc", reference)
    assert m.finite
    assert m.rms_error_m < rms_m
    assert m.max_error_m < max_m


def test_helix_tracking_is_no_worse_than_the_pid():
    """Claim 6: the proposed controller's steady tracking RMS is no larger than PID's."""
    assert _gust_run("smc", "helix").rms_error_m < _gust_run("pid", "helix").rms_error_m


def test_piecewise_power_reaching_chatters_far_less_than_the_sign_law():
    """Claim 5 (Fig. 5 before/after), at comparable tracking error."""
    smooth = _gust_run("smc", "helix", "power")
    plain = _gust_run("smc", "helix", "sign")
    assert smooth.chattering_n_per_s < 0.4 * plain.chattering_n_per_s
    assert plain.rms_error_m < 0.15 and smooth.rms_error_m < 0.15


def test_switching_law_shapes():
    phi = 0.5
    for reaching in ("power", "sat"):
        # continuous at the boundary layer and at zero, odd, equal to 1 at |s| = phi
        assert switching(phi, phi, reaching, 0.5, 1.5, 2.0) == pytest.approx(1.0)
        assert switching(phi * (1 - 1e-9), phi, reaching, 0.5, 1.5, 2.0) == pytest.approx(1.0, abs=1e-6)
        assert switching(1e-12, phi, reaching, 0.5, 1.5, 2.0) == pytest.approx(0.0, abs=1e-5)
        assert switching(-0.3, phi, reaching, 0.5, 1.5, 2.0) == -switching(0.3, phi, reaching, 0.5, 1.5, 2.0)
    assert switching(2.0 * phi, phi, "power", 0.5, 1.5, 2.0) == pytest.approx(
        2.0**1.5 if 2.0**1.5 < 2 else 2.0
    )
    assert switching(1.5 * phi, phi, "power", 0.5, 1.5, 9.0) == pytest.approx(1.5**1.5)  # faster far out
    assert switching(0.25 * phi, phi, "power", 0.5, 1.5, 2.0) == pytest.approx(0.5)  # sqrt near the surface
    assert switching(1e-9, phi, "sign", 0.5, 1.5, 2.0) == 1.0


def _channel_run(reaching: str, rho_hat: float, seconds: float = 3.0):
    """One channel M x'' + h(x, x') = u + d(t) with the controller's nominal Mn = M, hn = h - dh.

    The lumped uncertainty rho = d - dh is known and bounded: |rho / Mn| <= (3 + 4 + 2) e-3 / 7e-3
    = 1.29 rad/s^2. Controller at 1 kHz (zero-order hold), plant integrated at 10 kHz.
    Returns per control tick (t, s, e1) and the bound.
    """
    mn = 0.007
    g = ChannelGains(c=5.0, k1=4.0, phi=0.2, rho_min=rho_hat, w0=(0.0, 0.0, 0.0), w_max=0.0)
    ch = SlidingChannel(g, reaching, SmcGains(), adapt_gain=False)
    x, v = 0.5, 0.0
    dt, sub = 1e-3, 10
    log = []
    for k in range(int(seconds / dt)):
        t = k * dt
        xd, vd, ad = 0.3 * math.sin(2 * t), 0.6 * math.cos(2 * t), -1.2 * math.sin(2 * t)
        hn = 2e-4 * v  # nominal damping
        a_cmd = ch.update(x - xd, v, vd, ad, dt)
        u = mn * a_cmd + hn
        log.append((t, ch.s, x - xd))
        h = dt / sub
        for j in range(sub):
            tt = t + j * h
            d = 3e-3 + 4e-3 * math.sin(5.0 * tt)
            dh = 2e-3 * math.sin(3.0 * x)  # unmodelled stiffness
            acc = (u + d - (hn + dh)) / mn
            v += acc * h
            x += v * h
    return log, 9e-3 / mn


@pytest.mark.parametrize("reaching", ["sign", "power"])
def test_lyapunov_function_decreases_outside_the_boundary_layer(reaching):
    """Claim 3 (eq 38): with rho_hat > sup |rho / Mn|, V = s^2 / 2 decreases while |s| > phi,
    s reaches the layer within the finite-time bound |s0| / (rho_hat - sup|rho|) and stays there,
    and the angle error ends inside phi / c."""
    log, rho_bound = _channel_run(reaching, rho_hat=2.0)
    assert rho_bound < 2.0
    phi, c = 0.2, 5.0
    s0 = abs(log[0][1])
    reached = None
    for (t, s, _), (_, s_next, _) in zip(log, log[1:]):
        if abs(s) > phi:
            assert s_next * s_next < s * s, f"V grew outside the layer at t={t:.3f}"
        elif reached is None:
            reached = t
    assert reached is not None and reached < s0 / (2.0 - rho_bound)
    after = [(s, e) for t, s, e in log if t > reached]
    assert max(abs(s) for s, _ in after) <= phi
    assert max(abs(e) for t, _, e in log if t > 2.0) < phi / c
    if reaching == "sign":  # then the relay holds s in a band of a few rho_hat * dt
        assert max(abs(s) for t, s, _ in log if t > reached + 0.5) < 0.02


def test_lyapunov_decrease_needs_the_gain_above_the_uncertainty():
    """The contrapositive of claim 3: with rho_hat well below |rho| the sign law loses the surface."""
    log, _ = _channel_run("sign", rho_hat=0.05, seconds=3.0)
    assert max(abs(s) for t, s, _ in log if t > 1.0) > 0.15  # measured 0.22; the strong gain keeps < 0.02


def _hold_in_wind(wind_mps: float):
    ctrl = SlidingModeController(P)
    m = run_reference(
        "smc", "hold", lambda t: Setpoint(position_ned_m=START, yaw_rad=0.0), 15.0,
        wind=SteadyWind((wind_mps, 0.0, 0.0)), start_ned_m=START, settle_s=10.0, controller=ctrl,
    )  # fmt: skip
    return ctrl, m


def test_switching_gain_is_positive_bounded_and_grows_with_the_disturbance():
    """Claim 4: the PIDNN-tuned gain of the north channel rises with the headwind."""
    g = SmcGains().pos_xy
    rho = []
    for wind in (0.0, 1.0, 3.0):
        ctrl, m = _hold_in_wind(wind)
        assert m.finite
        gains = ctrl.switching_gains
        assert all(0.0 < r <= rr.rho_min + 3.0 * rr.w_max for r, rr in zip(gains, _channel_gains()))
        rho.append(gains[3])
        assert m.final_error_m < 0.05 + 0.1 * wind  # measured 0.0, 0.09, 0.26
    assert rho[0] == pytest.approx(g.rho_min + 0.0, abs=1e-6)  # no wind: the floor, weights at rest
    assert rho[1] > rho[0] + 0.01
    assert rho[2] > rho[1] + 0.1


def _channel_gains():
    g = SmcGains()
    return (g.roll_pitch, g.roll_pitch, g.yaw, g.pos_xy, g.pos_xy, g.pos_z)


def test_chen_scenario_follower_converges_to_the_helix_and_stays():
    """Claim 7: leader on x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t; the follower's slot starts at
    (1, 1.2) and the follower at (5, 5) with roll/pitch/yaw 0.25/0.15/0.001 deg (spec 4.1)."""
    off_n, off_e = 1.0 - 3.0, 1.2

    def slot(t):
        c, s = math.cos(t), math.sin(t)
        return Setpoint(
            position_ned_m=(3 * c + off_n, 3 * s + off_e, -(2.0 + 0.5 * t)),
            velocity_ned_mps=(-3 * s, 3 * c, -0.5),
            acceleration_ned_mps2=(-3 * c, -3 * s, 0.0),
            yaw_rad=0.0,
        )

    q = quat_from_euler(math.radians(0.25), math.radians(0.15), math.radians(0.001))
    h = P.hover_rpm
    state = QuadState(position_ned_m=(5.0, 5.0, -2.0), attitude_q=tuple(q), rotor_speeds_rpm=(h,) * 4,
                      on_ground=False)  # fmt: skip
    sim = SimulatedQuad(P, state, gps=GpsSpec(fix_delay_s=0.0))
    ctrl = SlidingModeController(P)
    errors, min_alt = [], math.inf
    for k in range(int(20.0 / DT)):
        t = k * DT
        sim.fly(ctrl, slot(t), DT)
        errors.append((t, math.dist(sim.state.position_ned_m, slot(t + DT).position_ned_m)))
        min_alt = min(min_alt, -sim.state.position_ned_m[2])
    assert errors[0][1] > 5.0
    assert min_alt > 1.0  # the 5.5 m transient does not drop it to the ground
    assert max(e for t, e in errors if t >= 5.0) < 0.3  # converged (measured: in by 3.2 s) ...
    late = [e for t, e in errors if t >= 8.0]
    assert math.sqrt(sum(e * e for e in late) / len(late)) < 0.15  # ... and stays near the helix


def _fly(ctrl, sp, seconds, limits=None, state=None):
    sim = SimulatedQuad(P, state or hover_state(START, P), gps=GpsSpec(fix_delay_s=0.0))
    worst = {"tilt": 0.0, "rate_rp": 0.0, "rate_yaw": 0.0, "speed_xy": 0.0}
    outs = []
    for _ in range(int(seconds / DT)):
        outs.append(sim.fly(ctrl, sp, DT))
        s = sim.state
        r, p, _ = euler_from_quat(s.attitude_q)
        worst["tilt"] = max(worst["tilt"], math.acos(math.cos(r) * math.cos(p)))
        worst["rate_rp"] = max(worst["rate_rp"], abs(s.body_rates_radps[0]), abs(s.body_rates_radps[1]))
        worst["rate_yaw"] = max(worst["rate_yaw"], abs(s.body_rates_radps[2]))
        worst["speed_xy"] = max(worst["speed_xy"], math.hypot(*s.velocity_ned_mps[:2]))
        assert all(math.isfinite(v) for v in (*s.position_ned_m, *s.velocity_ned_mps, *s.attitude_q))
    return sim, worst, outs


def test_fifty_metre_step_under_tight_limits_stays_bounded_and_arrives():
    limits = FlightLimits(max_speed_xy_mps=5.0, max_tilt_rad=0.3, max_roll_pitch_rate_radps=0.9,
                          max_yaw_rate_radps=1.8)  # fmt: skip
    ctrl = SlidingModeController(P, limits)
    target = (50.0, -20.0, -10.0)
    sim, worst, _ = _fly(ctrl, Setpoint(position_ned_m=target, yaw_rad=3.0), 25.0)
    assert worst["speed_xy"] < 5.0 + 0.3
    # The tilt command is limited to 0.3 rad; the flown tilt overshoots it in the turn-in.
    assert worst["tilt"] < 0.55
    assert worst["rate_yaw"] < 1.8 + 0.15
    # The rate limits act on the Euler rates (smc.py docstring): at 0.3 rad tilt a 1.8 rad/s yaw
    # adds up to sin(0.3) * 1.8 = 0.53 rad/s to the body p, q (measured 1.19-1.23 rad/s).
    assert worst["rate_rp"] < 0.9 + 0.53 + 0.05
    assert math.dist(sim.state.position_ned_m, target) < 0.1
    assert math.hypot(*sim.state.velocity_ned_mps) < 0.1
    assert max(abs(v) for v in ctrl.last_velocity_sp) < 0.2


def test_demand_beyond_max_thrust_climbs_at_the_thrust_limit_and_stays_level():
    ctrl = SlidingModeController(P)
    sp = Setpoint(position_ned_m=(0.0, 0.0, math.nan), acceleration_ned_mps2=(0.0, 0.0, -30.0), yaw_rad=0.0)
    sim, worst, outs = _fly(ctrl, sp, 2.0)
    a_max = 0.95 * 4.0 * P.rotor_max_thrust_n / P.mass_kg - 9.81  # the loop keeps 5 % for torques
    climb = -sim.state.velocity_ned_mps[2]
    assert 0.7 * a_max * 2.0 < climb < a_max * 2.0  # accelerated near, never beyond, the limit
    assert worst["tilt"] < 0.02
    assert math.hypot(*sim.state.position_ned_m[:2]) < 0.05
    assert all(o.collective_thrust_n <= 4.0 * P.rotor_max_thrust_n for o in outs)


def test_yaw_step_reports_yaw_saturation_and_still_converges():
    ctrl = SlidingModeController(P)
    sim, _, outs = _fly(ctrl, Setpoint(position_ned_m=START, yaw_rad=3.0), 5.0)
    assert any(o.saturated_axes & SAT_YAW for o in outs)
    assert not any(o.saturated_axes & SAT_YAW for o in outs[-400:])
    assert abs(euler_from_quat(sim.state.attitude_q)[2] - 3.0) < 0.05
    assert math.dist(sim.state.position_ned_m, START) < 0.1


def test_nan_estimate_leaves_the_output_and_state_unpoisoned():
    ctrl = make_controller("smc", P)
    sp = Setpoint(position_ned_m=START, yaw_rad=0.0)
    good = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp, 0.002)
    bad = ctrl.update(
        (math.nan, 0.0, -10.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp, 0.002
    )
    assert bad.rotor_cmd_rpm == good.rotor_cmd_rpm
    assert all(math.isfinite(v) for v in ctrl.switching_gains + ctrl.sliding_variables)
    fresh = SlidingModeController(P).update(
        (math.nan,) * 3, (0.0,) * 3, (1.0, 0, 0, 0), (0.0,) * 3, sp, 0.002
    )
    assert sum(fresh.rotor_cmd_rpm) == pytest.approx(4 * P.hover_rpm, rel=1e-6)  # level hover thrust


def test_registry_interface_and_invalid_gains():
    ctrl = make_controller("smc", P, FlightLimits(max_speed_xy_mps=3.0))
    assert isinstance(ctrl, SlidingModeController) and ctrl.inner_rate_hz == 500.0
    assert ctrl.limits.max_speed_xy_mps == 3.0
    ctrl.reset(1.0)
    ctrl.hold_yaw(0.5)
    assert all(math.isnan(v) for v in ctrl.last_velocity_sp)
    with pytest.raises(ValueError):
        SlidingModeController(P, reaching="bang-bang")
    with pytest.raises(ValueError):
        ChannelGains(c=-1.0, k1=1.0, phi=1.0, rho_min=1.0, w0=(0.0, 0.0, 0.0), w_max=1.0)
    with pytest.raises(ValueError):
        ChannelGains(c=1.0, k1=1.0, phi=1.0, rho_min=1.0, w0=(2.0, 0.0, 0.0), w_max=1.0)
    with pytest.raises(ValueError):
        SmcGains(alpha_in=1.2)


# ---------------------------------------------------------------- the flat hot path against the plain law
def _reference_pidnn_step(st, g: ChannelGains, s, dt, learn):
    """The PIDNN gain written straight from the module docstring (eqs 8-9, reconstructed law)."""
    s_ref = g.s_ref or g.phi
    sig = lambda x: 2.0 / (1.0 + math.exp(-x)) - 1.0  # noqa: E731
    st["i"] += (abs(s) - st["i"]) * dt / (g.tau_i_s + dt)
    if st["s_prev"] is not None:
        st["d"] += ((s - st["s_prev"]) / dt - st["d"]) * dt / (g.tau_d_s + dt)
    st["s_prev"] = s
    sigma = (sig(abs(s) / s_ref), sig(st["i"] / s_ref), sig(abs(st["d"]) / (g.sdot_ref_per_s * s_ref)))
    grow = g.gamma * abs(s) if learn and abs(s) < g.learn_window * g.phi else 0.0
    st["w"] = [
        min(max(w + dt * (grow * sj - g.leak * (w - w0)), 0.0), g.w_max)
        for w, sj, w0 in zip(st["w"], sigma, g.w0)
    ]
    return g.rho_min + sum(w * sj for w, sj in zip(st["w"], sigma)), sigma


@pytest.mark.parametrize("reaching", ["power", "sat", "sign"])
def test_channel_matches_the_plain_pidnn_gain_and_switching_law(reaching):
    """SlidingChannel (flat slots, tanh form, skipped no-op weight updates) computes the plain law:
    near the surface (learning), in a transient beyond the learning window, with learning frozen
    (the weights leak back to w0 and then stay), and the output is a_eq - k1 s - rho_hat switching(s)."""
    g = SmcGains().roll_pitch
    smc = SmcGains()
    ch = SlidingChannel(g, reaching, smc)
    st = {"i": 0.0, "d": 0.0, "s_prev": None, "w": list(g.w0)}
    dt = 0.002
    for k in range(3000):
        t = k * dt
        s = 0.4 * math.sin(7.0 * t) + (4.0 if 1.0 < t < 1.5 else 0.0)  # a 4 phi transient at 1 s
        learn = not (t < 0.3 or 2.0 < t < 5.0)  # frozen (saturated actuators): the weights leak to w0
        a_eq = 0.3 * math.cos(3.0 * t)
        out = ch.reach(s, a_eq, dt, learn)
        rho, sigma = _reference_pidnn_step(st, g, s, dt, learn)
        assert ch.rho_hat == pytest.approx(rho, rel=1e-12)
        assert ch.sigma == pytest.approx(sigma, rel=1e-12, abs=1e-15)
        assert ch.w == pytest.approx(tuple(st["w"]), rel=1e-12, abs=1e-15)
        sw = switching(s, g.phi, reaching, smc.alpha_in, smc.alpha_out, smc.switching_cap)
        assert out == pytest.approx(a_eq - g.k1 * s - rho * sw, rel=1e-12, abs=1e-12)
        if t < 0.3:
            assert ch.w == g.w0  # frozen at rest (the skipped update): exactly w0
    assert max(st["w"]) > max(g.w0)  # the learning path moved the weights


def test_limits_replaced_in_flight_take_effect_at_the_next_position_update():
    """The autopilot swaps FlightLimits at run time (AutopilotSettings); the controller follows."""
    ctrl = SlidingModeController(P)
    sp = Setpoint(position_ned_m=(40.0, 0.0, -10.0), yaw_rad=0.0)
    state = (START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp, 0.002)
    ctrl.update(*state)
    assert ctrl.last_velocity_sp[0] == pytest.approx(12.0)  # default MPC_XY_VEL_MAX
    ctrl.limits = FlightLimits(max_speed_xy_mps=2.0)
    for _ in range(5):
        ctrl.update(*state)
    assert ctrl.last_velocity_sp[0] == pytest.approx(2.0)


def test_infinite_estimate_components_are_rejected_like_nan():
    """+inf and -inf in different components (their sum is NaN) still return the last output."""
    ctrl = SlidingModeController(P)
    sp = Setpoint(position_ned_m=START, yaw_rad=0.0)
    good = ctrl.update(START, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), sp, 0.002)
    before = ctrl.switching_gains + ctrl.sliding_variables
    for pos, rates in (((math.inf, 0.0, -10.0), (-math.inf, 0.0, 0.0)), (START, (0.0, math.inf, 0.0))):
        bad = ctrl.update(pos, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), rates, sp, 0.002)
        assert bad is good
    assert ctrl.switching_gains + ctrl.sliding_variables == before
