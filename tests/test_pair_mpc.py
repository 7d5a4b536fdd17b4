"""Zhao 2012 ch. 3 pair MPC (gcs/planners/pair_mpc/) and the batch simulator's plane (gcs/sim/plane.py).

Spec: docs/methods/zhao2012_mpc_ch1-4.md section 2 and section 7 claims 1-5. The thesis numbers
(tau_v 5 s, tau_psi 0.75 s, Ts 0.2 s, Nu 3, N2 20, V 2 m/s, x_bar = y_bar = 2 m, 60 deg leader
step) are flown in a closed loop of the NONLINEAR kinematics (3.6)-(3.7) and autopilots
(3.13)-(3.14) (RK4 at 20 substeps per sample); the mission's scaled case is flown by two
SimPlaneVehicles in-process.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.mission.loader import load_mission
from gcs.mission.schema import Environment
from gcs.mission.vehicle_config import planner_context
from gcs.planners.base import FormationReference, Group, PlannerContext, VehicleObservation
from gcs.planners.pair_mpc.config import PairMpcConfig
from gcs.planners.pair_mpc.geometry import pair_measurement
from gcs.planners.pair_mpc.model import (
    PairState,
    autopilot_rates,
    linear_pair_model,
    pair_step,
    settled_pair_rows,
    settled_state_from_lags,
    velocity_form_model,
)
from gcs.planners.pair_mpc.mpc import PairMeasurement, PairMpc
from gcs.planners.pair_mpc.planner import PairMpcPlanner
from gcs.planners.quad_model import zoh
from gcs.report import timing_metrics
from gcs.sim.plane import SimPlaneVehicle
from gcs.sim.vehicle import to_setpoint
from vehicles.control.setpoint import Setpoint
from vehicles.frames import wrap_angle_rad as wrap_rad

MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "zhao_ch3_heading_step.yaml"
TS = 0.2
SUBSTEPS = 20
STEP_60 = math.radians(60.0)


def pair_config(**overrides) -> PairMpcConfig:
    """The pair MPC's config: the thesis's section 3.2.5 numbers unless overridden."""
    return PairMpcConfig(type="pair_mpc", **overrides)


def measure(s: PairState) -> PairMeasurement:
    return PairMeasurement(
        s.x_m, s.y_m, s.wing_speed_mps, s.leader_speed_mps, s.wing_heading_rad, s.leader_heading_rad
    )


def fly_pair(
    params: PairMpcConfig, state: PairState, leader_cmd, steps: int, speed=2.0, x_bar=2.0, y_bar=2.0
):
    """Closed loop: pair MPC on the nonlinear pair. Returns per-sample arrays (samples BEFORE each
    solve) plus the substep separations (to check the bounds between samples too)."""
    mpc = PairMpc(params, speed, x_bar, y_bar)
    cmd = (state.wing_speed_mps, state.wing_heading_rad)
    out = {"t": [], "x": [], "y": [], "psi_e": [], "cmd": [], "dv": [], "dpsi": [], "ok": [], "cost": []}
    sub_x, sub_y = [], []
    h = TS / SUBSTEPS
    for k in range(steps):
        sol = mpc.solve(measure(state), cmd, leader_cmd)
        new = (float(sol.commands[0, 0]), float(sol.commands[0, 1])) if sol.ok else cmd
        out["t"].append(k * TS)
        out["x"].append(state.x_m)
        out["y"].append(state.y_m)
        out["psi_e"].append(wrap_rad(state.leader_heading_rad - state.wing_heading_rad))
        out["dv"].append(new[0] - cmd[0])
        out["dpsi"].append(wrap_rad(new[1] - cmd[1]))
        out["cmd"].append(new)
        out["ok"].append(sol.ok)
        out["cost"].append(sol.cost)
        cmd = new
        for _ in range(SUBSTEPS):
            state = pair_step(state, cmd, leader_cmd, params.tau_v_s, params.tau_psi_s, h)
            sub_x.append(state.x_m)
            sub_y.append(state.y_m)
    res = {k: np.array(v) for k, v in out.items()}
    res["sub_x"], res["sub_y"] = np.array(sub_x), np.array(sub_y)
    return res


@pytest.fixture(scope="module")
def thesis_run():
    """Section 3.2.5: in formation at 2 m/s, the leader's heading command steps 60 deg at t = 0
    (to the right, away from the wingman, which the leader has on its left: y_bar > 0)."""
    start = PairState(2.0, 2.0, 2.0, 2.0, 0.0, 0.0)
    return fly_pair(pair_config(), start, (2.0, STEP_60), steps=150)


# ---------------------------------------------------------------------------------------------
# Model


def test_linear_model_and_zoh_match_the_spec_numbers():
    a_c, b_c, c_c = linear_pair_model(5.0, 0.75, 2.0, 2.0, 2.0)
    a1, b1 = zoh(a_c, b_c, 0.2)
    # spec section 2.5 (computed from the reconstruction with c2d)
    a1_spec = [
        [1, -0.1961, 0.1961, 0, -0.4681, 0],
        [0, 0.9608, 0, 0, 0, 0],
        [0, 0, 0.9608, 0, 0, 0],
        [0, 0, 0, 1, 0.1170, 0.3511],
        [0, 0, 0, 0, 0.7659, 0],
        [0, 0, 0, 0, 0, 0.7659],
    ]
    b1_spec = [
        [-0.0039, 0.4681, 0.0039, 0],
        [0.0392, 0, 0, 0],
        [0, 0, 0.0392, 0],
        [0, -0.5170, 0, 0.0489],
        [0, 0.2341, 0, 0],
        [0, 0, 0, 0.2341],
    ]
    np.testing.assert_allclose(a1, a1_spec, atol=6e-5)
    np.testing.assert_allclose(b1, b1_spec, atol=6e-5)
    assert sorted(np.linalg.eigvals(a_c).real) == pytest.approx([-4 / 3, -4 / 3, -0.2, -0.2, 0, 0], abs=1e-9)


def test_linear_model_is_the_jacobian_of_the_nonlinear_pair():
    """(3.15) against finite differences of (3.6)-(3.7) + (3.13)-(3.14) at the nominal point."""
    a_c, b_c, _ = linear_pair_model(5.0, 0.75, 2.0, 2.0, 2.0)
    x0 = np.array([2.0, 2.0, 2.0, 2.0, 0.3, 0.3])  # [x, V_W, V_L, y, psi_W, psi_L] (any common heading)
    u0 = np.array([2.0, 0.3, 2.0, 0.3])

    def f(x, u):
        vdw, pdw = autopilot_rates(x[1], x[4], u[0], u[1], 5.0, 0.75)
        vdl, pdl = autopilot_rates(x[2], x[5], u[2], u[3], 5.0, 0.75)
        dx = x[2] * math.cos(x[5] - x[4]) - x[1] + pdw * x[3]
        dy = x[2] * math.sin(x[5] - x[4]) - pdw * x[0]
        return np.array([dx, vdw, vdl, dy, pdw, pdl])

    eps = 1e-6
    jac_a = np.column_stack([(f(x0 + eps * e, u0) - f(x0 - eps * e, u0)) / (2 * eps) for e in np.eye(6)])
    jac_b = np.column_stack([(f(x0, u0 + eps * e) - f(x0, u0 - eps * e)) / (2 * eps) for e in np.eye(4)])
    np.testing.assert_allclose(jac_a, a_c, atol=1e-7)
    np.testing.assert_allclose(jac_b, b_c, atol=1e-7)


def test_settled_manifold_rows_describe_where_held_inputs_converge():
    """The terminal rows: a state on them, inputs then held, converges to zero output."""
    a_c, b_c, c_c = linear_pair_model(5.0, 0.75, 2.0, 2.0, 2.0)
    a, _, c = velocity_form_model(*zoh(a_c, b_c, 0.2), c_c)
    xi = settled_state_from_lags([0.3, -0.2, 0.1, -0.05], 5.0, 0.75, 2.0, 2.0, 2.0)
    assert settled_pair_rows(5.0, 0.75, 2.0, 2.0, 2.0) @ xi == pytest.approx(np.zeros(4), abs=1e-12)
    far = np.linalg.matrix_power(a, 1500) @ xi
    assert np.abs(c @ far).max() < 1e-9
    assert np.abs(c @ xi).max() > 0.1  # it was not there to begin with


# ---------------------------------------------------------------------------------------------
# Spec section 7, claims 1-4 (thesis section 3.2.5)


def test_claim1_rate_limits_hold_at_every_step(thesis_run):
    assert thesis_run["ok"].all(), "every QP of the heading step is feasible"
    assert np.abs(thesis_run["dv"]).max() <= 0.2 + 1e-6
    assert np.abs(thesis_run["dpsi"]).max() <= 0.07 + 1e-6


def test_claim2_separations_never_below_one_metre(thesis_run):
    """Claim 2 where the 1 m bound binds: the wingman flies 1.1 m behind (x_bar) and 2 m left
    (y_bar) of its leader, and the leader turns 15 deg TOWARDS it (scenario ours: in the thesis's
    60 deg step away from the wingman the separations never come near 1 m, measured 1.98 m with
    or without the bound, so that run cannot show the bound). Turning in behind the leader, the
    tracking-optimal plan lets x dip to 0.86 m (measured); with x_min = y_min = 1 m the same MPC
    keeps x >= 1 m at every RK4 substep (measured 1.0002 m), every QP feasible."""
    start = PairState(1.1, 2.0, 2.0, 2.0, 0.0, 0.0)
    turn_in = (2.0, math.radians(-15.0))
    bounded = fly_pair(pair_config(), start, turn_in, 100, x_bar=1.1, y_bar=2.0)
    assert bounded["ok"].all()
    assert bounded["sub_x"].min() >= 1.0 and bounded["sub_y"].min() >= 1.0
    assert bounded["sub_x"].min() < 1.01  # the bound binds: x is held right at 1 m
    assert abs(bounded["x"][-1] - 1.1) < 0.01 and abs(bounded["y"][-1] - 2.0) < 0.01  # and recovers
    # The guard: the same MPC without the bound goes below 1 m in this manoeuvre.
    free = fly_pair(
        pair_config(min_separation_x_m=-1e9, min_separation_y_m=-1e9),
        start,
        turn_in,
        100,
        x_bar=1.1,
        y_bar=2.0,
    )
    assert free["sub_x"].min() < 0.95
    # The thesis's own step stays above 1 m too (at samples and between them).
    assert thesis_run["sub_x"].min() >= 1.0 and thesis_run["sub_y"].min() >= 1.0


def test_output_bounds_are_what_holds_the_separations():
    """With x_min = y_min = 1.99 m the bounds bind in the turn: the MPC keeps them (nonlinear
    plant, between samples too) where the same MPC without them dips to 1.98 m (measured)."""
    start = PairState(2.0, 2.0, 2.0, 2.0, 0.0, 0.0)
    tight = fly_pair(
        pair_config(min_separation_x_m=1.99, min_separation_y_m=1.99), start, (2.0, STEP_60), 100
    )
    free = fly_pair(pair_config(min_separation_x_m=-1e9, min_separation_y_m=-1e9), start, (2.0, STEP_60), 100)
    assert tight["ok"].all()
    assert tight["sub_x"].min() >= 1.99 - 1e-3 and tight["sub_y"].min() >= 1.99 - 1e-3  # measured 1.9949
    assert free["x"].min() < 1.985


def test_claim3_formation_recovered_within_20_s(thesis_run):
    t = thesis_run["t"]
    settled = (
        (np.abs(thesis_run["x"] - 2.0) < 0.1)
        & (np.abs(thesis_run["y"] - 2.0) < 0.1)
        & (np.abs(np.degrees(thesis_run["psi_e"])) < 1.0)
    )
    # measured: settled for good from 8.8 s after the step
    first_for_good = t[np.nonzero(~settled)[0].max() + 1]
    assert first_for_good <= 20.0
    assert (
        np.abs(thesis_run["x"][-10:] - 2.0).max() < 1e-3 and np.abs(thesis_run["y"][-10:] - 2.0).max() < 1e-3
    )


def test_claim4_rate_limits_are_active(thesis_run):
    t, dv = thesis_run["t"], thesis_run["dv"]
    # Fig. 3.4: the speed command moves at the limit right at the start (measured: 0, 0.2, 0.4, 0.6 s)
    at_limit = np.abs(np.abs(dv) - 0.2) <= 1e-3
    assert at_limit[t <= 0.6].any()
    # the heading command slews 60 deg at no more than 0.07 rad per step: >= 15 steps
    heading_cmd = np.array([c[1] for c in thesis_run["cmd"]])
    reached = np.nonzero(heading_cmd >= STEP_60 - 1e-6)[0]
    assert len(reached) and reached[0] + 1 >= 15
    assert np.sum(np.abs(np.abs(thesis_run["dpsi"]) - 0.07) <= 1e-6) >= 14


# ---------------------------------------------------------------------------------------------
# Claim 5: terminal equality -> J non-increasing along the nominal closed loop


def _nominal_linear_loop(mpc: PairMpc, start: PairState, leader_cmd, steps: int):
    """The plant is the prediction model itself (nominal, disturbance-free)."""
    a_aug, b_aug, _ = velocity_form_model(mpc.a1, mpc.b1, mpc.c1)
    state, cmd = start, (start.wing_speed_mps, start.wing_heading_rad)
    costs, stage = [], []
    for _ in range(steps):
        meas = measure(state)
        sol = mpc.solve(meas, cmd, leader_cmd)
        assert sol.ok, sol.status
        xi1 = a_aug @ mpc.xi(meas, cmd, leader_cmd) + b_aug[:, :2] @ sol.delta_u[0]
        psi0, vb = state.wing_heading_rad, mpc.speed_mps
        state = PairState(
            xi1[0] + mpc.x_bar_m, xi1[3] + mpc.y_bar_m, xi1[1] + vb, xi1[2] + vb, xi1[4] + psi0, xi1[5] + psi0
        )
        cmd = (float(sol.commands[0, 0]), float(sol.commands[0, 1]))
        y1 = mpc.c1 @ xi1[:6]
        costs.append(sol.cost)
        stage.append(float(y1 @ y1 + mpc.config.effort_weight * sol.delta_u[0] @ sol.delta_u[0]))
    return np.array(costs), np.array(stage), state


@pytest.mark.parametrize(
    "start, leader_cmd",
    [
        (PairState(2.05, 1.97, 2.0, 2.0, 0.0, 0.0), (2.0, 0.0)),  # off its slot
        (PairState(2.0, 2.0, 2.0, 2.0, 0.0, 0.0), (2.0, 0.02)),  # small leader turn
        (PairState(2.0, 2.0, 2.0, 2.0, 0.0, 0.0), (2.1, 0.0)),  # leader speeds up
    ],
)
def test_claim5_terminal_constraint_makes_the_cost_a_lyapunov_function(start, leader_cmd):
    mpc = PairMpc(pair_config(terminal_constraint=True), 2.0, 2.0, 2.0)
    costs, stage, end = _nominal_linear_loop(mpc, start, leader_cmd, steps=80)
    # J(t+1) <= J(t) - q(t) (section 3.2.4), to the solver's accuracy (eps 1e-5)
    tol = 1e-6 + 1e-4 * costs[0]
    assert np.all(costs[1:] <= costs[:-1] - stage[:-1] + tol)
    assert costs[-1] < 1e-2 * costs[0]  # measured 1.4e-3 after 16 s
    assert abs(end.x_m - 2.0) < 5e-3 and abs(end.y_m - 2.0) < 5e-3


def test_terminal_constraint_makes_the_60_deg_step_infeasible_and_the_planner_falls_back():
    """3 moves of 0.07 rad cannot reach a 60 deg turn: a clear not-ok, never an exception."""
    mpc = PairMpc(pair_config(terminal_constraint=True), 2.0, 2.0, 2.0)
    sol = mpc.solve(PairMeasurement(2.0, 2.0, 2.0, 2.0, 0.0, 0.0), (2.0, 0.0), (2.0, STEP_60))
    assert not sol.ok and "infeasible" in sol.status


# ---------------------------------------------------------------------------------------------
# Planner adapter on a NED point-mass pair (the thesis plant: (3.13)-(3.14) in NED)


class PointPlane:
    """A vehicle flying (3.13)-(3.14): speed and course lags toward the velocity setpoint's."""

    def __init__(self, ned, speed, course, tau_v=5.0, tau_psi=0.75):
        self.p = np.array(ned, dtype=float)
        self.v, self.psi = speed, course
        self.cmd = (speed, course)
        self.vd = 0.0
        self.tau = (tau_v, tau_psi)

    def command(self, sp):
        vel = sp.velocity_ned_mps
        self.cmd = (math.hypot(vel[0], vel[1]), math.atan2(vel[1], vel[0]))
        self.vd = float(vel[2])

    def tick(self, dt):
        dv, dpsi = autopilot_rates(self.v, self.psi, *self.cmd, *self.tau)
        self.v += dv * dt
        self.psi += dpsi * dt
        self.p += dt * np.array([self.v * math.cos(self.psi), self.v * math.sin(self.psi), self.vd])

    def obs(self):
        vel = np.array([self.v * math.cos(self.psi), self.v * math.sin(self.psi), self.vd])
        return VehicleObservation(self.p.copy(), vel, self.psi)


def reference(yaw, speed, slots, leader="lead", alt_down=-40.0):
    c, s = math.cos(yaw), math.sin(yaw)
    rot = {i: np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]) for i, v in slots.items()}
    target = np.array([0.0, 0.0, alt_down])
    return FormationReference(
        leader_position_ned_m=target,
        leader_yaw_rad=yaw,
        slots_ned_m=rot,
        leader_slot_ned_m=np.zeros(3),
        leader_speed_mps=speed,
        groups=(Group(leader, tuple(slots), target),),
    )


def thesis_config(**overrides):
    cfg = dict(
        rate_hz=5.0,
        tau_v_s=5.0,
        tau_psi_s=0.75,
        horizon_steps=20,
        control_horizon_steps=3,
        effort_weight=0.5,
        max_delta_speed_mps=0.2,
        max_delta_heading_rad=0.07,
        min_separation_x_m=1.0,
        min_separation_y_m=1.0,
        terminal_constraint=False,
        max_speed_mps=None,
        min_speed_mps=None,
    )
    cfg.update(overrides)
    return pair_config(**cfg)


def pair_planner(config: PairMpcConfig) -> PairMpcPlanner:
    return PairMpcPlanner(PlannerContext.for_vehicles(["lead", "wing"], kind="plane"), config)


SLOTS = {"lead": np.zeros(3), "wing": np.array([-2.0, -2.0, 0.0])}


def fly_points(planner, yaw_of_t, steps, speed=2.0, drop=None):
    lead = PointPlane([0.0, 0.0, -40.0], speed, 0.0)
    wing = PointPlane([-2.0, -2.0, -40.0], speed, 0.0)
    log = []
    for k in range(steps):
        t = k * TS
        obs = {"lead": lead.obs(), "wing": wing.obs()}
        if drop is not None:
            obs = drop(k, obs)
        cmds = planner.step(t, obs, reference(yaw_of_t(t), speed, SLOTS))
        assert set(cmds) == {"lead", "wing"}
        for sp in cmds.values():
            assert np.all(np.isfinite(sp.velocity_ned_mps))
        lead.command(cmds["lead"])
        wing.command(cmds["wing"])
        m = pair_measurement(wing.obs(), lead.obs())
        released = planner.last_info.extra.get("wing", {}).get("released", ())
        log.append((t, m.x_m, m.y_m, dict(planner.last_info.fallbacks), wing.cmd, released))
        for _ in range(SUBSTEPS):
            lead.tick(TS / SUBSTEPS)
            wing.tick(TS / SUBSTEPS)
    return log


def test_planner_flies_the_thesis_step_from_observations():
    planner = pair_planner(thesis_config())
    assert planner.rate_hz == 5.0
    log = fly_points(planner, lambda t: 0.0 if t < 2.0 else STEP_60, steps=125)
    xs, ys = np.array([r[1] for r in log]), np.array([r[2] for r in log])
    assert xs.min() >= 1.0 and ys.min() >= 1.0
    assert not any(r[3] for r in log), "no fallbacks"
    assert abs(xs[-1] - 2.0) < 0.1 and abs(ys[-1] - 2.0) < 0.1
    speeds = np.array([r[4][0] for r in log])
    headings = np.array([r[4][1] for r in log])
    assert np.abs(np.diff(speeds)).max() <= 0.2 + 1e-6
    assert np.abs(np.diff(np.unwrap(headings))).max() <= 0.07 + 1e-6


def test_planner_setpoints_predictions_and_single_build():
    planner = pair_planner(thesis_config())
    lead = PointPlane([0.0, 0.0, -38.0], 2.0, 0.0)  # 2 m below its 40 m altitude
    wing = PointPlane([-2.0, -2.0, -40.0], 2.0, 0.0)
    ref = reference(0.5, 2.0, SLOTS)
    cmds = planner.step(0.0, {"lead": lead.obs(), "wing": wing.obs()}, ref)
    v = cmds["lead"].velocity_ned_mps
    assert v[:2] == pytest.approx([2.0 * math.cos(0.5), 2.0 * math.sin(0.5)])
    assert v[2] < 0.0  # climbs back to the leader's altitude
    assert cmds["wing"].position_ned_m is None and cmds["wing"].velocity_ned_mps[2] == pytest.approx(0.0)
    info = planner.last_info
    assert info.predicted_ned_m["lead"].shape == (21, 3) and info.predicted_ned_m["wing"].shape == (21, 3)
    np.testing.assert_allclose(info.predicted_ned_m["wing"][0], wing.p)
    # the leader's prediction turns toward its commanded heading
    d = np.diff(info.predicted_ned_m["lead"][:, :2], axis=0)
    assert math.atan2(d[-1, 1], d[-1, 0]) == pytest.approx(0.5, abs=0.05)
    assert info.solve_ms > 0.0
    mpc = planner._wingmen["wing"].mpc
    for k in range(1, 5):
        planner.step(k * TS, {"lead": lead.obs(), "wing": wing.obs()}, ref)
        assert planner._wingmen["wing"].mpc is mpc  # built once: only q, l, u change
    wider = {"lead": np.zeros(3), "wing": np.array([-3.0, -2.0, 0.0])}
    planner.step(1.0, {"lead": lead.obs(), "wing": wing.obs()}, reference(0.5, 2.0, wider))
    new = planner._wingmen["wing"].mpc
    assert new is not mpc and (new.x_bar_m, new.y_bar_m) == pytest.approx((3.0, 2.0))


# ---------------------------------------------------------------------------------------------
# Bad input


def test_params_refuse_bad_numbers():
    with pytest.raises(ValueError):
        pair_config(tau_v_s=math.nan)
    with pytest.raises(ValueError):
        pair_config(control_horizon_steps=5, horizon_steps=3)
    with pytest.raises(ValueError):
        pair_config(min_speed_mps=20.0, max_speed_mps=10.0)
    with pytest.raises(ValueError):
        PairMpc(pair_config(), 2.0, math.nan, 2.0)


def test_nan_measurement_gives_not_ok_without_raising():
    mpc = PairMpc(pair_config(), 2.0, 2.0, 2.0)
    sol = mpc.solve(PairMeasurement(math.nan, 2.0, 2.0, 2.0, 0.0, 0.0), (2.0, 0.0), (2.0, 0.0))
    assert not sol.ok and sol.commands is None


def test_nan_observation_falls_back_to_the_previous_plan_then_the_terminal_law():
    def drop(k, obs):
        if 10 <= k < 16:
            o = obs["wing"]
            obs["wing"] = VehicleObservation(np.full(3, math.nan), o.velocity_ned_mps, o.yaw_rad)
        return obs

    planner = pair_planner(thesis_config())
    log = fly_points(planner, lambda t: 0.0 if t < 1.0 else 0.3, steps=40, drop=drop)
    kinds = [r[3].get("wing") for r in log[10:16]]
    # Nu = 3: the last plan has 2 unused moves, then the terminal law (match the leader)
    assert kinds == ["previous_plan", "previous_plan"] + ["terminal_law"] * 4
    assert not any(r[3] for r in log[16:])  # back on the MPC once observed again
    headings = np.array([r[4][1] for r in log])
    assert np.abs(np.diff(headings)).max() <= 0.07 + 1e-6  # fallbacks keep the rate limit


def test_infeasible_start_is_a_counted_fallback_not_an_exception():
    """x = 1.1 m and closing at 1 m/s: x >= 1 cannot be kept (the wingman cannot slow in time)."""
    planner = pair_planner(thesis_config())
    lead = PointPlane([0.0, 0.0, -40.0], 2.0, 0.0)
    wing = PointPlane([-1.1, -2.0, -40.0], 3.0, 0.0)
    cmds = planner.step(0.0, {"lead": lead.obs(), "wing": wing.obs()}, reference(0.0, 2.0, SLOTS))
    assert planner.last_info.fallbacks == {"wing": "terminal_law"}
    assert "infeasible" in planner.last_info.extra["wing"]["status"]
    v = cmds["wing"].velocity_ned_mps
    assert math.hypot(v[0], v[1]) == pytest.approx(3.0 - 0.2)  # toward the leader's speed, rate-limited


def test_lost_leader_and_bad_leader_command():
    planner = pair_planner(thesis_config())
    lead = PointPlane([0.0, 0.0, -40.0], 2.0, 0.0)
    wing = PointPlane([-2.0, -2.0, -40.0], 2.0, 0.0)
    planner.step(0.0, {"lead": lead.obs(), "wing": wing.obs()}, reference(0.0, 2.0, SLOTS))
    cmds = planner.step(0.2, {"wing": wing.obs()}, reference(0.0, 2.0, SLOTS))  # leader link lost
    assert set(cmds) == {"lead", "wing"} and planner.last_info.fallbacks["wing"] == "previous_plan"
    bad = reference(math.nan, 2.0, SLOTS)
    for k in range(4):
        cmds = planner.step(0.4 + k * TS, {"lead": lead.obs(), "wing": wing.obs()}, bad)
        assert set(cmds) == {"lead", "wing"}
        assert all(np.all(np.isfinite(c.velocity_ned_mps)) for c in cmds.values())
    assert planner.last_info.fallbacks == {"wing": "hold", "lead": "hold"}


def test_turn_toward_the_wingman_is_infeasible_but_the_pair_recovers():
    """-60 deg: y >= 1 cannot be kept (measured); the planner falls back, then releases the violated
    bound and brings the wingman back to its slot instead of staying out of formation."""
    planner = pair_planner(thesis_config())
    log = fly_points(planner, lambda t: 0.0 if t < 1.0 else -STEP_60, steps=200)
    assert sum(1 for r in log if r[3]) > 0
    assert min(r[2] for r in log) < 1.0  # the bound was lost...
    assert any("y" in r[5] for r in log)  # ...released while violated...
    assert not any(r[3] for r in log[-50:]) and not log[-1][5]
    assert abs(log[-1][1] - 2.0) < 0.1 and abs(log[-1][2] - 2.0) < 0.1  # ...and the formation recovered


# ---------------------------------------------------------------------------------------------
# The plane of the batch simulator, and the mission's scaled case


def _plane(vid, ned, yaw=0.0, alt=40.0):
    mission = SimpleNamespace(seed=0, takeoff_alt_m=alt, environment=Environment())
    return SimPlaneVehicle(SimpleNamespace(id=vid, spawn_ned_m=ned, spawn_yaw_rad=yaw), mission, 0)


def _fit_tau(t, y, y0, y1):
    f = (y - y0) / (y1 - y0)
    m = (f > 0.1) & (f < 0.9)
    slope = np.polyfit(t[m], np.log(1.0 - f[m]), 1)[0]
    return -1.0 / slope


def _step_response(speed, course, duration):
    plane = _plane("p", (0.0, 0.0, 0.0))
    dt = 1.0 / 400.0
    plane.setpoint = Setpoint(velocity_ned_mps=(speed * math.cos(course), speed * math.sin(course), 0.0))
    t, v, c = [], [], []
    for k in range(int(duration / dt)):
        plane.tick(dt)
        if k % 8 == 7:
            _, vel = plane.truth()
            t.append((k + 1) * dt)
            v.append(math.hypot(vel[0], vel[1]))
            c.append(math.atan2(vel[1], vel[0]))
    return np.array(t), np.array(v), np.array(c)


def test_plane_starts_airborne_and_flies_on():
    plane = _plane("p", (5.0, -3.0, 0.0), yaw=0.4, alt=40.0)
    p, v = plane.truth()
    assert p == pytest.approx([5.0, -3.0, -40.0]) and v[:2] == pytest.approx(
        [15 * math.cos(0.4), 15 * math.sin(0.4)]
    )
    for _ in range(4000):  # 10 s on its initial "fly on" setpoint
        plane.tick(1.0 / 400.0)
    p1, v1 = plane.truth()
    assert p1[2] == pytest.approx(-40.0, abs=0.01) and np.linalg.norm(v1 - v) < 1e-6
    o = plane.observation()
    np.testing.assert_allclose(o.position_ned_m, p1, atol=1e-9)
    assert o.yaw_rad == pytest.approx(0.4)


def test_plane_time_constants_are_the_missions():
    """Step responses of the plane under velocity setpoints -> the mission's tau_v_s, tau_psi_s."""
    planner = load_mission(MISSION).planner
    t, v, _ = _step_response(16.0, 0.0, 25.0)
    assert _fit_tau(t, v, 15.0, 16.0) == pytest.approx(planner.tau_v_s, rel=0.03)  # measured 5.00 s
    t, _, c = _step_response(15.0, math.radians(10.0), 6.0)
    assert _fit_tau(t, c, 0.0, math.radians(10.0)) == pytest.approx(planner.tau_psi_s, rel=0.05)  # 0.75 s


def _fly_mission_planes(heading_sign=1.0):
    mission = load_mission(MISSION)
    planes = {v.id: SimPlaneVehicle(v, mission, k) for k, v in enumerate(mission.vehicles)}
    planner = PairMpcPlanner(planner_context(mission), mission.planner)
    slots = {i: np.array(s) for i, s in mission.formations["pair"].slots_m.items()}
    steps = [(h.t_s, heading_sign * h.yaw_rad) for h in mission.leader.heading]
    speed = mission.leader.speed_mps
    dt = 1.0 / 400.0
    per_plan = int(round(400.0 / planner.rate_hz))
    log, fallbacks, dist = [], 0, []
    for k in range(int(round(mission.duration_s / dt))):
        t = k * dt
        if k % per_plan == 0:
            yaw = [y for ts, y in steps if ts <= t + 1e-9][-1]
            obs = {i: p.observation() for i, p in planes.items()}
            cmds = planner.step(t, obs, reference(yaw, speed, slots, alt_down=-mission.takeoff_alt_m))
            fallbacks += len(planner.last_info.fallbacks)
            for i, p in planes.items():
                p.setpoint = to_setpoint(cmds[i], p.home_ned_m)
            m = pair_measurement(obs["wing"], obs["lead"])
            log.append(
                (
                    t,
                    m.x_m,
                    m.y_m,
                    wrap_rad(m.leader_heading_rad - m.wing_heading_rad),
                    planner.last_info.solve_ms,
                )
            )
        for p in planes.values():
            p.tick(dt)
        if k % 40 == 0:
            dist.append(np.linalg.norm(planes["wing"].truth()[0] - planes["lead"].truth()[0]))
    return mission, np.array(log), fallbacks, np.array(dist)


def test_mission_planes_hold_the_bounds_and_recover_after_the_60_deg_turn():
    mission, log, fallbacks, dist = _fly_mission_planes()
    p = mission.planner
    t, x, y, psi_e = log[:, 0], log[:, 1], log[:, 2], log[:, 3]
    assert fallbacks == 0
    assert x.min() >= p.min_separation_x_m and y.min() >= p.min_separation_y_m  # measured 14.9, 15.0 m
    assert dist.min() >= mission.criteria.min_separation_m  # measured 21.1 m
    assert x.max() > 20.0  # the turn does open the formation (measured 22.2 m)
    x_bar, y_bar = 15.0, 15.0
    turn_s = mission.leader.heading[-1].t_s
    settled = (np.abs(x - x_bar) < 0.75) & (np.abs(y - y_bar) < 0.75) & (np.abs(np.degrees(psi_e)) < 1.0)
    assert t[np.nonzero(~settled)[0].max() + 1] - turn_s <= 20.0  # measured 9.8 s
    assert np.abs(x[-25:] - x_bar).max() < 0.05 and np.abs(y[-25:] - y_bar).max() < 0.05


def test_plane_boots_airborne_with_noisy_sensors_and_wind():
    """GPS + typical IMU/baro/AHRS noise in a 2.2 m/s wind: the estimate stays on the truth (the
    barometer is zeroed at the airborne boot point, as the filter expects) and the plane makes
    good its course at the commanded ground speed."""
    env = Environment(
        gps_noise={
            "horizontal_sigma_m": 1.0,
            "vertical_sigma_m": 3.0,
            "velocity_sigma_mps": 0.1,
            "rate_hz": 5,
        },
        sensor_noise={"preset": "typical"},
        wind_ned_mps=(2.0, 1.0, 0.0),
    )
    mission = SimpleNamespace(seed=3, takeoff_alt_m=40.0, environment=env)
    plane = SimPlaneVehicle(
        SimpleNamespace(id="p", spawn_ned_m=(0.0, 0.0, 0.0), spawn_yaw_rad=0.3), mission, 0
    )
    worst = 0.0
    for k in range(400 * 30):
        plane.tick(1.0 / 400.0)
        if k % 400 == 399:
            worst = max(worst, float(np.linalg.norm(plane.observation().position_ned_m - plane.truth()[0])))
    p, v = plane.truth()
    assert worst < 2.5  # measured 1.1 m (1 m GPS sigma)
    assert p[2] == pytest.approx(-40.0, abs=1.0)
    assert math.atan2(v[1], v[0]) == pytest.approx(0.3, abs=0.01) and math.hypot(v[0], v[1]) == pytest.approx(
        15.0, abs=0.3
    )


def test_batch_simulator_flies_the_mission():
    """The whole in-process path: gcs.sim.batch with `type: plane` vehicles -> SimPlaneVehicle,
    the planner from the registry (gcs/planners/__init__.py)."""
    from gcs.sim import batch as batch_sim

    trace, metrics = batch_sim.simulate(load_mission(MISSION))
    crit = metrics["criteria"]
    assert crit["min_separation_m"]["held"] and crit["min_separation_m"]["value"] > 15.0  # measured 21.1 m
    assert crit["slot_error_max_m"]["held"]  # measured 8e-5 m after 35 s
    assert metrics["planner_fallbacks"]["total"] == 0
    assert timing_metrics(trace)["planner_solve_ms"]["median"] < 1.0
