"""Zhao 2012 ch. 5 input-hold, variable-horizon MPC (gcs/planners/hold_mpc/): spec
zhao2012_mpc_ch5-7.md §9 claims 1-8, on the linear hover model and on the full quad physics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.mission.loader import parse_mission
from gcs.mission.timeline import MissionTimeline
from gcs.obstacles import Prism
from gcs.planners.base import ActiveObstacle, FormationReference, PlannerContext, VehicleObservation
from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.core import HoldMpc
from gcs.planners.hold_mpc.model import NX, hover_model
from gcs.planners.hold_mpc.planner import HoldMpcPlanner
from gcs.sim.linear_fleet import LinearVehicle
from vehicles.control.closed_loop import hover_state
from vehicles.control.registry import make_controller
from vehicles.control.setpoint import Setpoint
from vehicles.environment import DiscreteGust, GpsSpec, build_wind
from vehicles.quadcopter import QuadParams
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

LEADER = np.array([0.0, 0.0, -2.0])
SLOT = np.array([0.0, 0.7, -0.9])
MISSION = Path(__file__).resolve().parents[1] / "mission_files" / "zhao_ch5_wand_obstacle.yaml"
VEHICLE_RADIUS_M = 0.27


def config(**overrides) -> HoldMpcConfig:
    return HoldMpcConfig(type="hold_mpc", **overrides)


def make_core(**overrides) -> HoldMpc:
    """The core on the default airframe (the Hummingbird), no mission limits."""
    return HoldMpc(config(**overrides), QuadParams())


def start_state(offset_ned_m) -> np.ndarray:
    x = np.zeros(NX)
    x[:3] = LEADER + SLOT + np.asarray(offset_ned_m)
    return x


def in_target_set(core: HoldMpc, x, target_pos) -> bool:
    s = core.config
    return bool(
        np.all(np.abs(x[:3] - target_pos) <= s.target_position_m + 1e-6)
        and np.all(np.abs(x[3:6]) <= s.target_velocity_mps + 1e-6)
    )


def linear_loop(core: HoldMpc, x0, updates: int, rng=None, obstacles=()):
    """The two layers on the linear model: each update solves, then the plan is flown for N fine
    steps by the tracking law u = u_plan + K (x - x_plan) (the bottom layer following x_m), with a
    disturbance acceleration drawn uniformly from W when rng is given (the plant: the planner's
    linear model, gcs/sim/linear_fleet.py). Returns the reports and the true fine-step states."""
    s = core.config
    plant = LinearVehicle(core.a, core.b, np.asarray(x0, float), e=core.e)
    x = plant.x
    reports, traj = [], [x.copy()]
    for k in range(updates):
        rep = core.solve(x, LEADER, np.zeros(3), SLOT, t0_s=k * s.update_period_s, obstacles=obstacles)
        reports.append(rep)
        if not rep.ok:
            break
        plan = rep.plan
        for j in range(s.hold_steps):
            u = plan.inputs[j // plan.block_steps] + core.k_tight @ (x - plan.states[j])
            w = None if rng is None else rng.uniform(-s.disturbance_mps2, s.disturbance_mps2, 3)
            x = plant.step(u, w)
            traj.append(x.copy())
    return reports, np.array(traj)


# ---------------------------------------------------------------------------------------------
# Claim 1: input hold


def test_input_hold_has_h_inputs_and_fine_prediction():
    core = make_core(hold_steps=5)
    rep = core.solve(start_state([-2.0, 1.5, 0.5]), LEADER, np.zeros(3), SLOT)
    assert rep.ok
    plan = rep.plan
    h = plan.horizon_blocks
    # H input vectors (4 H variables), prediction at every Td: N H + 1 states.
    assert plan.inputs.shape == (h, 4)
    assert plan.states.shape == (5 * h + 1, NX)
    qp = core.problem(h, 0)
    assert qp.nu == 4 * h
    # The predicted states are the model integrated at Td with the input held over each block.
    x = plan.states[0]
    for j in range(5 * h):
        x = core.a @ x + core.b @ plan.inputs[j // 5]
        assert np.allclose(x, plan.states[j + 1], atol=2e-3)
    # It ends in the formation target set around the slot.
    assert in_target_set(core, plan.states[-1], LEADER + SLOT)


def test_hold_shrinks_the_qp_but_keeps_every_fine_step_row():
    """The decision variables live at block boundaries (U_b, X_b): N = 5 has 4H + 12(H+1)
    variables for N H fine steps, the conventional MPC (N = 1) a state at every Td; both have the
    speed/tilt rows at every fine step."""
    core = make_core(hold_steps=5)
    qp = core.problem(10, 0)
    conv = make_core(fixed_horizon_steps=50).problem(50, 0)
    assert qp.t_steps == conv.t_steps == 50
    assert qp.nvar == 4 * 10 + 12 * 11 and conv.nvar == 4 * 50 + 12 * 51
    rows = len(core.state_rows)
    assert qp.r_input - qp.r_state == rows * 50 == conv.r_input - conv.r_state
    # With obstacles: two rows per obstacle per fine point (the segment before and after it).
    assert core.problem(10, 1).m - qp.m == 2 * 50 - 1


def test_fine_step_rows_bind_inside_the_blocks():
    """A plan limited by the speed octagon: the limit is met (not exceeded) at the fine steps
    between block boundaries too, which are no variables of the QP any more."""
    core = make_core()
    rep = core.solve(start_state([-4.0, 0.0, 0.0]), LEADER, np.zeros(3), SLOT)
    assert rep.ok
    v = rep.plan.states[:, 3:6]
    bound = 2.0 * math.cos(math.pi / 8.0)  # the octagon's face along north, then tightened
    tight = np.array([bound - core.state_margin(k)[0] for k in range(len(v))])
    inner = np.array([k % 5 != 0 for k in range(len(v))])
    active = np.abs(v[:, 0]) >= tight - 5e-3
    assert np.any(active & inner)  # the limit binds between block boundaries
    assert np.all(np.abs(v[:, 0]) <= tight + 2e-3) and np.max(np.hypot(v[:, 0], v[:, 1])) <= 2.0 + 2e-3


def test_search_solves_one_qp_per_update_away_from_the_slot():
    """Theorem 2's candidate H_prev - 1 only: one QP per update while H > 2 (nominal model), a
    few more near the slot; the first update's scan is the only long search."""
    core = make_core()
    reports, _ = linear_loop(core, start_state([-3.0, 2.0, 1.0]), 25)
    assert all(r.ok for r in reports)
    assert reports[0].log[0][0] == "start"
    for prev, r in zip(reports[:-1], reports[1:], strict=True):
        if prev.plan.horizon_blocks > 2:
            assert (
                r.solves == 1
                and r.log[0][0] == "shift"
                and r.plan.horizon_blocks == prev.plan.horizon_blocks - 1
            )
        else:
            assert r.solves <= 3 or any(entry[0] == "rescan" for entry in r.log)


def test_n1_is_the_conventional_mpc():
    """Remark 5: N = 1 gives a new input at every fine step (N H = H decisions)."""
    core = make_core(hold_steps=1, max_horizon_blocks=40)
    rep = core.solve(start_state([-1.0, 0.5, 0.0]), LEADER, np.zeros(3), SLOT)
    assert rep.ok
    h = rep.plan.horizon_blocks
    assert rep.plan.states.shape == (h + 1, NX) and rep.plan.inputs.shape == (h, 4)
    # The inputs really change step to step (no hold).
    assert np.max(np.abs(np.diff(rep.plan.inputs[:, 1:3], axis=0))) > 1e-3
    # The benchmark's conventional MPC: fixed 50 steps of Td, no hold.
    conv = make_core(fixed_horizon_steps=50)
    rep = conv.solve(start_state([-1.0, 0.5, 0.0]), LEADER, np.zeros(3), SLOT)
    assert rep.ok and rep.plan.inputs.shape == (50, 4) and rep.plan.states.shape == (51, NX)


def test_hover_model_signs():
    a, b = hover_model(0.04, QuadParams())
    # Nose up (theta > 0) accelerates south, right roll east, thrust up.
    x = np.zeros(NX)
    x[7] = 0.1
    assert (a @ x)[3] < 0
    x = np.zeros(NX)
    x[6] = 0.1
    assert (a @ x)[4] > 0
    assert (b @ np.array([1.0, 0, 0, 0]))[5] < 0
    with pytest.raises(ValueError):
        config(hold_steps=0)
    with pytest.raises(ValueError):
        config(target_position_m=float("nan"))
    with pytest.raises(ValueError, match="empty"):
        make_core(target_position_m=0.02)


# ---------------------------------------------------------------------------------------------
# Claims 2-3: variable horizon, Theorem 2


@pytest.mark.parametrize("offset", [[-3.0, 2.0, 1.0], [2.5, -1.0, -0.5]])
def test_cost_drops_by_one_per_update_and_enters_target_in_time(offset):
    core = make_core()
    reports, traj = linear_loop(core, start_state(offset), 40)
    assert all(r.ok for r in reports)
    costs = [r.plan.cost for r in reports]
    horizons = [r.plan.horizon_blocks for r in reports]
    n_max = math.floor(costs[0])
    entered = next(k for k in range(1, len(traj)) if in_target_set(core, traj[k], LEADER + SLOT))
    entry_update = math.ceil(entered / core.config.hold_steps)
    assert entry_update <= n_max
    # Until the entry, J* falls by at least 1 per update (the time term) and H shrinks.
    for k in range(entry_update - 1):
        assert costs[k + 1] <= costs[k] - 1.0 + 1e-3, (k, costs[k], costs[k + 1])
        assert horizons[k + 1] < horizons[k]
    assert horizons[0] >= 8
    # Near the formation H is 1-2 (Q_f is not invariant: now and then a plan has to leave it, and
    # the rescan finds 5-7: its probes are capped at PROBE_ITER, so a shorter H that OSQP cannot
    # settle within the cap loses; measured 6 with every QP at 1000 iterations, 7 now).
    after = np.array(horizons[entry_update:])
    assert min(after) == 1 and np.mean(after <= 2) >= 0.5 and max(after) <= 8, after


# ---------------------------------------------------------------------------------------------
# Claims 4-5: robust feasibility and limits at every fine step


def test_robust_feasibility_under_disturbances_in_w():
    rng = np.random.default_rng(3)
    for offset in ([-3.0, 2.0, 1.0], [1.5, 2.5, -0.8], [-0.5, -3.0, 0.4]):
        core = make_core()
        reports, traj = linear_loop(core, start_state(offset), 40, rng=rng)
        assert len(reports) == 40 and all(r.ok for r in reports)
        # The limits hold on the TRUE disturbed trajectory at every fine step.
        assert np.max(np.hypot(traj[:, 3], traj[:, 4])) <= 2.0 + 1e-3
        assert np.max(np.abs(traj[:, 5])) <= 1.2 + 1e-3
        # And it stays near the slot: inside a box twice Q_f after acquisition.
        assert np.max(np.abs(traj[-50:, :3] - (LEADER + SLOT))) < 0.2


def test_planned_speed_limits_hold_at_every_fine_step():
    core = make_core()
    rep = core.solve(start_state([-4.0, 2.5, 1.0]), LEADER, np.zeros(3), SLOT)
    assert rep.ok and rep.plan.horizon_blocks >= 10
    v = rep.plan.states[:, 3:6]
    # Speed-limited: the 8-gon lets 1.85-2 m/s, minus the tightening margin.
    assert 1.5 < np.max(np.hypot(v[:, 0], v[:, 1])) <= 2.0
    assert np.max(np.abs(v[:, 2])) <= 1.2


def test_no_segment_crosses_the_obstacle():
    box = Prism(np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]), 0.0, 5.0)
    grown = box.inflated(0.35)
    core = make_core()
    # Start 3 m south of the slot, the obstacle right on the straight line to it.
    target = LEADER + SLOT
    x0 = np.zeros(NX)
    x0[:3] = target + np.array([-3.0, 0.0, 0.0])
    shifted = Prism(grown.vertices_ne_m + target[:2] + np.array([-1.5, 0.0]), 0.0, 5.0)
    reports, traj = linear_loop(core, x0, 30, obstacles=(shifted,))
    assert all(r.ok for r in reports)
    for p0, p1 in zip(traj[:-1, :3], traj[1:, :3], strict=True):
        assert not shifted.segment_intersects(p0, p1)
    for r in reports:  # and every plan too
        for p0, p1 in zip(r.plan.states[:-1, :3], r.plan.states[1:, :3], strict=True):
            assert not shifted.segment_intersects(p0, p1)
    assert np.linalg.norm(traj[-1, :3] - target) < 0.15


# ---------------------------------------------------------------------------------------------
# Planner interface and the real quad (claims 6, 8)


def wand_path():
    """The mission's leader (the wand) as the runner flies it: (position, velocity) at t."""
    timeline = MissionTimeline(parse_mission(MISSION.read_text(), MISSION.name))
    return lambda t: (timeline.leader_position_ned_m(t), timeline.leader_velocity_ned_mps(t))


def fly_mission(duration_s: float, start_ned_m):
    """The mission file's scenario in-process: SimulatedQuad + rfl at 400 Hz, HoldMpcPlanner at 50 Hz."""
    mission = yaml.safe_load(MISSION.read_text())
    ob = mission["obstacles"][0]
    shape = Prism(np.array(ob["vertices_ne_m"], float), *ob["alt_range_m"])
    slot = np.array(mission["formations"]["wand"]["slots_m"]["uav1"], float)
    g = mission["environment"]["gusts"][0]
    wind = build_wind(
        gusts=[DiscreteGust(tuple(g["peak_ned_mps"]), g["start_s"], g["duration_s"], g["period_s"])]
    )
    params = QuadParams()
    sim = SimulatedQuad(params, hover_state(start_ned_m, params), wind=wind, gps=GpsSpec(fix_delay_s=0.0))
    ctrl = make_controller("rfl", params)
    ctrl.reset(0.0)
    planner = HoldMpcPlanner(PlannerContext.for_vehicles(["uav1"]), HoldMpcConfig(**mission["planner"]))
    path = wand_path()
    obstacles = (ActiveObstacle("box", shape, False, ob["margin_m"]),)
    per = int(round(PHYSICS_RATE_HZ / planner.rate_hz))
    dt = 1.0 / PHYSICS_RATE_HZ
    out = {"t": [], "p": [], "target": [], "solve_ms": [], "fallbacks": 0, "horizons": [], "deviation": []}
    sp = None
    for k in range(int(duration_s * PHYSICS_RATE_HZ)):
        t = k * dt
        if k % per == 0:
            s = sim.state
            lp, lv = path(t)
            ref = FormationReference(
                lp, 0.0, {"uav1": slot}, np.zeros(3), leader_velocity_ned_mps=lv, obstacles=obstacles
            )
            obs = {"uav1": VehicleObservation(np.array(s.position_ned_m), np.array(s.velocity_ned_mps), 0.0)}
            cmd = planner.step(t, obs, ref)["uav1"]
            # Theorem 3: the deviation of the vehicle from x_m between re-plans (0 at each re-plan).
            out["deviation"].append(float(np.linalg.norm(np.array(s.position_ned_m) - cmd.position_ned_m)))
            info = planner.last_info
            if info.extra["updated"]:
                out["solve_ms"].append(info.solve_ms)
                out["horizons"].append(info.extra["horizon_blocks"]["uav1"])
            out["fallbacks"] += len(info.fallbacks)
            sp = Setpoint(
                tuple(cmd.position_ned_m),
                tuple(cmd.velocity_ned_mps),
                tuple(cmd.acceleration_ned_mps2),
                yaw_rad=0.0,
            )
        sim.fly(ctrl, sp, dt)
        if k % 8 == 0:  # 50 Hz truth log
            out["t"].append(t)
            out["p"].append(sim.state.position_ned_m)
            out["target"].append(path(t)[0] + slot)
    out = {k: np.array(v) if isinstance(v, list) else v for k, v in out.items()}
    out["shape"] = shape
    return out


def test_wand_mission_holds_formation_and_avoids_the_obstacle():
    run = fly_mission(60.0, (-2.5, 0.5, -1.5))
    grown = run["shape"].inflated(VEHICLE_RADIUS_M)
    p = run["p"]
    # Never touches the obstacle grown by the vehicle radius (truth, 50 Hz segments).
    for p0, p1 in zip(p[:-1], p[1:], strict=True):
        assert not grown.segment_intersects(p0, p1)
    err = np.linalg.norm(p - run["target"], axis=1)
    settled = run["t"] >= 8.0
    # The slot passes through the obstacle once per lap (t = 10-22 s, 46-58 s): the follower
    # waits beside it by design. Away from it (slot > 1 m from the box) it holds the formation.
    clear = np.array([run["shape"].horizontal_distance_m(q) > 1.0 for q in run["target"]])
    rms = float(np.sqrt(np.mean(err[settled & clear] ** 2)))
    assert rms < 0.2, rms  # measured 0.10 m
    assert np.max(err[settled]) < 1.5  # measured 0.71 m (waiting beside the obstacle)
    # The avoidance really happened: the slot was inside the grown obstacle at times.
    assert any(grown.contains(q) for q in run["target"])
    assert run["fallbacks"] <= 5  # measured 0
    # Theorem 3: between re-plans the vehicle stays within a bounded distance of x_m in the gusts.
    assert np.max(run["deviation"]) < 0.08  # measured 0.017 m
    assert max(run["horizons"]) <= 20 and 1 in run["horizons"]  # (0: a hold fallback)


def test_planner_streams_plan_between_updates_and_survives_bad_input():
    planner = HoldMpcPlanner(PlannerContext.for_vehicles(["a"]), config())
    ref = FormationReference(LEADER, 0.0, {"a": SLOT}, np.zeros(3))
    p0 = LEADER + SLOT + np.array([-2.0, 0.0, 0.0])
    obs = {"a": VehicleObservation(p0, np.zeros(3), 0.0)}
    cmds = []
    updated = []
    for k in range(10):  # 0.2 s at 50 Hz: one update at k = 0 and one at k = 10
        c = planner.step(k * 0.02, obs, ref)["a"]
        cmds.append(c)
        updated.append(bool(planner.last_info.extra["updated"]))
    assert updated == [True] + [False] * 9
    # x_m (position + velocity) and the plan's acceleration as the feed-forward a_r of (5.37).
    plan = planner.plans["a"]
    for k, c in enumerate(cmds):
        x = plan.state_at(k * 0.02)
        assert np.allclose(c.acceleration_ned_mps2[:2], [-9.81 * x[7], 9.81 * x[6]])
    assert np.allclose(cmds[0].position_ned_m, p0)
    vn = [c.velocity_ned_mps[0] for c in cmds]
    assert cmds[-1].position_ned_m[0] > p0[0] and vn[-1] > 0.02 and np.all(np.diff(vn) > 0)
    assert planner.last_info.predicted_ned_m["a"].shape[1] == 3
    assert planner.last_info.extra["horizon_blocks"]["a"] >= 5
    # NaN observation at the next update: no crash, the previous plan's tail is flown.
    bad = {"a": VehicleObservation(np.array([np.nan, 0, 0]), np.zeros(3), 0.0)}
    c = planner.step(0.2, bad, ref)["a"]
    assert planner.last_info.fallbacks == {"a": "previous_plan"}
    assert np.all(np.isfinite(c.position_ned_m))
    # A vehicle missing from the observations gets its last command again.
    c2 = planner.step(0.22, {}, ref)["a"]
    assert np.allclose(c2.position_ned_m, c.position_ned_m)
    # The schema's config builds it.
    built = HoldMpcPlanner(PlannerContext.for_vehicles(["a"]), config(hold_steps=6))
    assert built.config.hold_steps == 6 and built.rate_hz == 50.0 and built.config.acceleration_feedforward
    literal = HoldMpcPlanner(PlannerContext.for_vehicles(["a"]), config(acceleration_feedforward=False))
    c = literal.step(0.0, obs, ref)["a"]
    assert c.acceleration_ned_mps2 is None and c.velocity_ned_mps is not None  # the thesis's uplink


# ---------------------------------------------------------------------------------------------
# The mission's airframe and limits


def wand_mission_planner(airframe: str = "hummingbird", limits: dict | None = None) -> HoldMpcPlanner:
    """The wand mission's planner as the runner builds it, the vehicle on `airframe` with `limits`."""
    from gcs.mission.vehicle_config import planner_context
    from gcs.planners import make_planner

    data = yaml.safe_load(MISSION.read_text())
    data["vehicles"][0]["airframe"] = airframe
    if limits:
        data["vehicles"][0]["limits"] = limits
    mission = parse_mission(yaml.safe_dump(data, sort_keys=False), MISSION.name)
    planner = make_planner(planner_context(mission, MissionTimeline(mission)), mission.planner)
    assert isinstance(planner, HoldMpcPlanner)
    return planner


def test_planner_plans_with_the_missions_airframe():
    from vehicles.quad_airframes import load_quad_airframe

    default = make_core(
        **{k: v for k, v in yaml.safe_load(MISSION.read_text())["planner"].items() if k != "type"}
    )
    hummingbird = wand_mission_planner().cores["uav1"]
    # The Hummingbird (the QuadParams defaults): exactly the model and bounds of a default core.
    for name in ("a", "b", "k_tight", "input_limits"):
        assert np.array_equal(getattr(hummingbird, name), getattr(default, name)), name
    assert hummingbird.input_limits.tolist() == [0.5 * 0.68 * 9.81, 0.35, 0.35, 0.05]
    heavy = wand_mission_planner("generic_1500g").cores["uav1"]
    params = load_quad_airframe("generic_1500g").params
    assert heavy.params == params and params.mass_kg == 1.5
    # Its own hover model: thrust moves 1.5 kg, torques turn its inertias.
    a, b = hover_model(0.04, params)
    assert np.array_equal(heavy.b, b) and np.array_equal(heavy.a, a)
    assert math.isclose(heavy.b[5, 0] / hummingbird.b[5, 0], 0.68 / 1.5)
    assert not np.allclose(heavy.b[9:, 1:], hummingbird.b[9:, 1:])
    # Its own input bounds: half its weight; more torque (longer arms, stronger rotors).
    assert math.isclose(heavy.input_limits[0], 0.5 * 1.5 * 9.81)
    assert np.all(heavy.input_limits[1:] > hummingbird.input_limits[1:])
    # The plans differ: the same start, another airframe.
    x0 = start_state([-2.0, 1.5, 0.5])
    plan_light = hummingbird.solve(x0, LEADER, np.zeros(3), SLOT).plan
    plan_heavy = heavy.solve(x0, LEADER, np.zeros(3), SLOT).plan
    assert plan_light is not None and plan_heavy is not None
    assert not np.allclose(plan_light.inputs[:, 0], plan_heavy.inputs[:, 0])


def test_mission_limits_cap_the_planned_speed_and_tilt():
    x0 = start_state([-2.0, 1.0, 0.3])

    def plan_with(limits=None):
        core = wand_mission_planner(limits=limits).cores["uav1"]
        rep = core.solve(x0, LEADER, np.zeros(3), SLOT)
        assert rep.ok
        v, tilt = rep.plan.states[:, 3:5], rep.plan.states[:, 6:8]
        return core, rep.plan.horizon_blocks, np.max(np.hypot(v[:, 0], v[:, 1])), np.max(np.abs(tilt))

    _, h_free, speed_free, tilt_free = plan_with()
    assert speed_free > 1.1  # measured 1.22 m/s within the planner's own 2 m/s
    # The mission's max_speed_mps, tighter than max_horizontal_speed_mps, caps the plan.
    core, h, speed, _ = plan_with({"max_speed_mps": 1.0})
    assert core.envelope.max_horizontal_speed_mps == 1.0
    assert speed <= 1.0 + 2e-3 and h > h_free
    # Its max_tilt_rad, tighter than the planner's 0.35 rad, caps the tilt rows.
    core, h, _, tilt = plan_with({"max_tilt_rad": 0.15})
    assert core.envelope.max_tilt_rad == 0.15 and core.limits.state_limits[-2:].tolist() == [0.15, 0.15]
    assert tilt <= 0.15 and tilt < tilt_free and h > h_free
    # Limits looser than the planner's own bounds leave them.
    loose = wand_mission_planner(limits={"max_speed_mps": 5.0, "max_tilt_rad": 0.6}).cores["uav1"]
    assert loose.envelope.max_horizontal_speed_mps == 2.0 and loose.envelope.max_tilt_rad == 0.35
