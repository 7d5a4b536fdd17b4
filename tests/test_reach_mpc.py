"""reach_mpc (Zhao 2012 ch. 6) and the quad attitude targets it flies.

The envelope pieces (reachability.py: the minimum-volume ellipsoid (6.15), the bound scaling
(6.17), the failure fallback the issue's "Bad input" asks for), the vehicle's SET_ATTITUDE_TARGET
for multicopters (sitl/autopilot/quad_attitude.py, both dialects) flown by nn_adaptive, and the
chapter-6 missions in the batch simulator. Method note: docs/methods/zhao2012_ch6_reach.md.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from gcs.mission.loader import load_mission
from gcs.planners.base import FormationReference, PlannerContext, VehicleObservation
from gcs.planners.reach_mpc.config import ReachMpcConfig
from gcs.planners.reach_mpc.planner import ReachMpcPlanner
from gcs.planners.reach_mpc.reachability import ReachabilityEnvelope, ReachFailure, min_volume_ellipsoid
from gcs.report import saturation_windows
from gcs.sim.batch import simulate
from mavproto.modes import FlightMode
from sitl.autopilot import commander as cmdr
from sitl.autopilot.quad_attitude import quad_attitude_setpoint
from sitl.vehicle_process import VehicleConfig, build_autopilot
from vehicles.control.closed_loop import hover_state
from vehicles.control.nn_adaptive import NnAdaptiveController
from vehicles.control.setpoint import Setpoint
from vehicles.frames import euler_from_quat, quat_from_euler
from vehicles.quad_airframes import load_quad_airframe
from vehicles.simulated_quad import SimulatedQuad

ENV_ARGS = dict(tau_s=0.2, step_s=0.1, steps=3, max_speed_mps=6.0, max_tilt_rad=0.75, tilt_sum_max_rad=0.9)


def test_the_ellipsoid_of_a_square_is_its_circumscribed_circle():
    """(6.15) for the unit square's corners: the circle of radius sqrt(2), P = I / 2."""
    p, c = min_volume_ellipsoid(np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]))
    assert c == pytest.approx([0.0, 0.0], abs=1e-6)
    assert p == pytest.approx(np.eye(2) / 2.0, abs=1e-3)


def test_the_envelope_scales_the_bounds_by_at_most_one_and_fails_outside_the_safe_set():
    env = ReachabilityEnvelope(**ENV_ARGS)
    hover = env.envelope(np.zeros(4))
    assert np.all(hover.scale <= 1.0 + 1e-12) and np.all(hover.scale > 0.0)
    # Far faster than the safe set allows: nothing reachable from here can get back into it.
    with pytest.raises(ReachFailure, match="empty intersection"):
        env.envelope(np.array([40.0, 0.0, 0.0, 0.0]))


def test_a_failed_envelope_flies_the_nominal_bounds_and_is_counted_as_its_own_fallback():
    cfg = ReachMpcConfig(type="reach_mpc")
    planner = ReachMpcPlanner(PlannerContext.for_vehicles(["uav1"]), cfg)
    ref = FormationReference(np.array([0.0, 0.0, -2.0]), 0.0, {"uav1": np.zeros(3)}, np.zeros(3))
    fast = {"uav1": VehicleObservation(np.array([0.0, 0.0, -2.0]), np.array([40.0, 0.0, 0.0]), 0.0)}
    cmd = planner.step(0.0, fast, ref)["uav1"]
    assert planner.last_info.fallbacks == {"uav1": "reach_failed"}
    assert planner.last_bounds["uav1"] == (cfg.max_tilt_rad, cfg.max_tilt_rad)
    assert cmd.is_attitude_target and 0.0 <= cmd.thrust_fraction <= 1.0
    calm = {"uav1": VehicleObservation(np.array([0.0, 0.0, -2.0]), np.zeros(3), 0.0)}
    planner.step(0.1, calm, ref)
    assert planner.last_info.fallbacks == {}


def _autopilot(dialect: str):
    ap = build_autopilot(VehicleConfig(sysid=1, dialect=dialect, controller="nn_adaptive"))
    for _ in range(int(3.1 * 400)):
        ap.tick()
    return ap


@pytest.mark.parametrize("dialect", ["px4", "ardupilot"])
def test_a_quad_takes_attitude_and_thrust_as_its_autopilot_does(dialect):
    ap = _autopilot(dialect)
    q = quat_from_euler(0.1, -0.2, 0.3)
    if dialect == "ardupilot":
        assert "GUIDED only" in quad_attitude_setpoint(ap, q, 7, 0.5)[1]
        assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
        sp, why = quad_attitude_setpoint(ap, q, 7, 0.75)  # default: thrust is a climb rate
        assert why is None and sp.velocity_ned_mps[2] < 0.0 and math.isnan(sp.thrust_n)
        ap.params.set("GUID_OPTIONS", 8)
    sp, why = quad_attitude_setpoint(ap, q, 7, 0.5)
    assert why is None and (sp.roll_rad, sp.pitch_rad, sp.yaw_rad) == pytest.approx((0.1, -0.2, 0.3))
    assert sp.thrust_n == pytest.approx(0.5 * 4.0 * ap.sim.params.rotor_max_thrust_n)
    assert "body-rate" in quad_attitude_setpoint(ap, q, 128, 0.5)[1]
    clamped = quad_attitude_setpoint(ap, q, 7, 1.5)[0]  # both autopilots clamp the thrust
    assert clamped.thrust_n == pytest.approx(4.0 * ap.sim.params.rotor_max_thrust_n)
    assert "not finite" in quad_attitude_setpoint(ap, q, 7, math.nan)[1]
    ignored, why = quad_attitude_setpoint(ap, q, 7 | 64, 0.5)  # THROTTLE_IGNORE
    if dialect == "ardupilot":
        assert ignored is None and "ArduCopter stops" in why
    else:
        assert why is None and ignored.thrust_n == 0.0  # PX4 flies the zero-initialised thrust
    assert "unit quaternion" in quad_attitude_setpoint(ap, (1.0, 1.0, 0.0, 0.0), 7, 0.5)[1]


def test_nn_adaptive_flies_the_attitude_target_and_its_thrust():
    params = load_quad_airframe("hummingbird").params
    sim = SimulatedQuad(params, hover_state((0.0, 0.0, -5.0), params))
    ctl = NnAdaptiveController(params)
    ctl.reset(0.0)
    sp = Setpoint(roll_rad=0.15, pitch_rad=-0.25, yaw_rad=0.0, thrust_n=1.05 * params.weight_n)
    for _ in range(400):  # 1 s
        out = sim.fly(ctl, sp, 1.0 / 400)
    roll, pitch, _ = euler_from_quat(sim.state.attitude_q)
    assert (roll, pitch) == pytest.approx((0.15, -0.25), abs=0.02)
    assert out.collective_thrust_n == pytest.approx(1.05 * params.weight_n, rel=1e-6)
    vn, ve, _ = sim.state.velocity_ned_mps
    assert vn > 1.0 and ve > 0.5  # nose down: north; right wing down: east


@pytest.mark.parametrize("name", ["zhao_ch6_reach", "zhao_ch6_noreach"])
def test_the_chapter6_dash_is_flown_with_attitude_targets(name):
    """Both runs reach the slot after the dash. The thesis's crash without reachability is NOT
    reproduced, and no claim test asserts it: on this script the envelope never tightens the
    bounds and nothing saturates, so such a test could not fail (docs/methods/zhao2012_ch6_reach.md,
    "Open", measured)."""
    trace, metrics = _ch6_flight(name)
    assert metrics["vehicles_lost"] == [] and metrics["formation_error_final_m"] < 0.2
    assert metrics["max_speed_mps"]["uav1"] > 3.0  # it kept up with the > 3 m/s leader
    # The report carries the thrust and pitch-moment saturation windows the vehicle reported
    # (none on this script at the Hummingbird's thrust/weight 2.23: the method note, "Open").
    assert set(metrics["saturation_windows_s"]["uav1"]) == {"thrust", "pitch_moment"}


def _fly_ch6_with_nn(monkeypatch, **nn_changes):
    """zhao_ch6_reach in the batch simulator with nn_adaptive's NnConfig changed."""
    import vehicles.control.nn_adaptive as nn_module

    build = nn_module.NnAdaptiveController.__init__

    def changed(self, params, limits=None, config=None, translational_gains=None):
        build(self, params, limits, nn_module.NnConfig(**nn_changes), translational_gains)

    monkeypatch.setattr(nn_module.NnAdaptiveController, "__init__", changed)
    mission = load_mission("mission_files/zhao_ch6_reach.yaml")
    return simulate(mission, duration_s=5.0)[1]["nn_weight_norm"]["uav1"]  # the peak comes at 3.5 s


@functools.cache
def _ch6_flight(name: str):
    return simulate(load_mission(f"mission_files/{name}.yaml"))


def test_thanks_to_pch_the_nn_weights_stay_bounded_through_the_dash(monkeypatch):
    """Thesis Fig. 6.11: with PCH the pitch-channel NN weights stay bounded. Measured (largest
    channel norm ||(V, W)||): 1.03 at 3.8 s, 0.31 at the end; the same flight with PCH off
    learns the mixer's saturation: 3.9 (and 9.5, still growing at the end, without PCH and
    without the e-modification)."""
    with_pch = _ch6_flight("zhao_ch6_reach")[1]["nn_weight_norm"]["uav1"]
    assert with_pch["max"] < 2.0 and with_pch["final"] < 0.5 * with_pch["max"]
    without_pch = _fly_ch6_with_nn(monkeypatch, pch=False)
    assert without_pch["max"] > 2.0  # what the bound above guards


def test_saturation_windows_join_consecutive_steps_per_axis():
    bits = [0, 1, 5, 4, 0, 1]  # thrust = 1, pitch moment = 4
    log = [(0.1 * k, {"a": b}) for k, b in enumerate(bits)]
    windows = saturation_windows(log)["a"]
    assert windows == {"thrust": [[0.1, 0.2], [0.5, 0.5]], "pitch_moment": [[0.2, 0.3]]}


def test_the_batch_quad_reports_its_controller_hedge_to_the_planner():
    """PCH (6.17)-(6.18) reads the hedge: the batch vehicle reports it as the SITL's PCH_HEDGE does."""
    from gcs.sim.quad import SimQuadVehicle

    mission = load_mission("mission_files/zhao_ch6_reach.yaml")
    v = SimQuadVehicle(mission.vehicles[0], mission, 0)
    v.take_off_to(1.0)
    for _ in range(400):
        v.tick(1.0 / 400)
    v.setpoint = Setpoint(roll_rad=1.2, pitch_rad=-1.2, yaw_rad=0.0, thrust_n=14.0)  # saturates the mixer
    seen = []
    for _ in range(200):
        v.tick(1.0 / 400)
        obs = v.observation()
        seen.append((obs.controller_saturated_axes, obs.controller_hedge_radps2))
    assert any(bits & 1 for bits, _ in seen)  # thrust saturated (the collective gave way)
    assert any(max(abs(h) for h in hedge) > 0.0 for _, hedge in seen)


def test_an_arducopter_without_attitude_targets_for_guid_timeout_levels_and_holds_height():
    """ArduCopter's angle_control_run: after GUID_TIMEOUT without a target, roll and pitch 0,
    yaw kept, climb 0 (sitl/autopilot/quad_attitude.py)."""
    ap = _autopilot("ardupilot")
    assert ap.request_mode(FlightMode.OFFBOARD) == cmdr.ACCEPTED
    sp, _ = quad_attitude_setpoint(ap, quat_from_euler(0.1, -0.1, 0.3), 7, 0.5)
    ap.set_offboard_setpoint(sp)
    for _ in range(int(3.2 * 400)):
        ap.tick()
    held = ap._offboard_sp
    assert held.is_attitude_target() and (held.roll_rad, held.pitch_rad, held.yaw_rad) == pytest.approx(
        (0, 0, 0.3)
    )
    assert held.velocity_ned_mps[2] == 0.0
