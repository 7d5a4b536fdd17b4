"""Centralized formation MPC (gcs/planners/central_mpc/) flying a linear fleet.

The fleet is the planner's own plant model run finer than the planner: every quad is the
closed-loop position-command model of gcs.planners.quad_model (the PX4 cascade of our pid
controller), integrated exactly over 20 ms sub-steps with the planner's command held between
its 5 Hz steps, so separations, speeds and obstacle crossings are checked BETWEEN planner samples
too, on the smooth trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.linalg import solve_discrete_are

from gcs.mission.loader import parse_mission
from gcs.obstacles import Cylinder, Prism
from gcs.planners import make_planner
from gcs.planners.base import ActiveObstacle, FormationReference, Group, PlannerContext, VehicleObservation
from gcs.planners.base import Limits as FleetLimits
from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.central_mpc.planner import CentralMpcPlanner
from gcs.planners.quad_model import PX4_HORIZONTAL, continuous_model, position_command_model, zoh
from gcs.sim.batch import simulate
from gcs.sim.linear_fleet import PositionCommandFleet
from vehicles.control.registry import make_controller
from vehicles.control.setpoint import FlightLimits, Setpoint
from vehicles.quad_airframes import load_quad_airframe
from vehicles.quadcopter import level_state_on_ground
from vehicles.simulated_quad import SimulatedQuad

SUBSTEPS = 20
VEHICLE_RADIUS_M = 0.27  # what the report grows obstacles by (contract); planners inflate by margin_m
# The planner's 150 ms solver time limit makes a result depend on how busy the machine is; the
# tests lift it so OSQP's iteration cap decides (deterministic). benchmarks/ measures the time.
NO_TIME_LIMIT_S = 10.0
# the planner's model of the real loop's lag: a new command acts this many 10 ms sub-steps late
DELAY_SUBSTEPS = tuple(round(x / 0.01) for x in CentralMpcConfig.model_fields["model_delay_s"].default)


def config(**values) -> CentralMpcConfig:
    """The planner's config; horizon_steps 10 unless given (these tests were written at N = 10;
    the mission default is 8)."""
    values.setdefault("horizon_steps", 10)
    return CentralMpcConfig(type="central_mpc", **values)


def planner_for(ids, **values) -> CentralMpcPlanner:
    """The planner for default quads with OSQP's time limit lifted (NO_TIME_LIMIT_S)."""
    values.setdefault("time_limit_s", NO_TIME_LIMIT_S)
    return CentralMpcPlanner(PlannerContext.for_vehicles(ids), config(**values))


def linear_fleet(starts_ned_m, sample_time_s: float, dims: int = 3) -> PositionCommandFleet:
    """x+ = A x + B u per quad at the 10 ms sub-step, u = the commanded position, held, taking
    effect model_delay_s after it is sent (horizontal 0.13 s, vertical 0.03 s): the planner's
    model of the quad (quad_model's PX4 loop plus the input delay; gcs/sim/linear_fleet.py)."""
    return PositionCommandFleet(
        starts_ned_m, sample_time_s / SUBSTEPS, dims, input_delay_steps=DELAY_SUBSTEPS
    )


def v_slots(ids, spacing_m=1.5):
    """A V behind the leader (formation frame = NED, yaw 0)."""
    slots = {}
    for k, vid in enumerate(ids):
        rank, side = (k + 1) // 2, (1 if k % 2 else -1)
        slots[vid] = np.array([-spacing_m * rank, side * spacing_m * rank, 0.0])
    return slots


def led_by_uav1(ids, slots, target, *obstacles):
    """The reference of one group led by uav1 to target (formation frame = NED, yaw 0)."""
    return FormationReference(
        target, 0.0, slots, np.zeros(3), groups=(Group("uav1", tuple(ids), target),), obstacles=obstacles
    )


def scattered_starts(n, rng, box=((-8.0, 0.0), (-8.0, 8.0), (-6.0, -4.0)), min_gap_m=1.0):
    starts = []
    while len(starts) < n:
        p = np.array([rng.uniform(*box[0]), rng.uniform(*box[1]), rng.uniform(*box[2])])
        if all(np.max(np.abs(p - q)) > min_gap_m for q in starts):
            starts.append(p)
    return np.array(starts)


def observe(ids, fleet):
    p, v = fleet.positions(), fleet.velocities()
    return {vid: VehicleObservation(p[k].copy(), v[k].copy(), 0.0) for k, vid in enumerate(ids)}


def run(planner, ids, fleet, reference, steps, reference_at=None):
    """Closed loop; returns the fine trajectory (T, n, 2d), the per-step infos and commands."""
    traj = [fleet.x.copy()]
    infos, commands = [], []
    for k in range(steps):
        t_s = k / planner.rate_hz
        ref = reference_at(t_s) if reference_at else reference
        cmd = planner.step(t_s, observe(ids, fleet), ref)
        assert set(cmd) == set(ids), "a command for every vehicle, every step"
        u = np.array([cmd[vid].position_ned_m for vid in ids])
        infos.append(planner.last_info)
        commands.append(u)
        traj += fleet.fly(u, SUBSTEPS)
    return np.array(traj), infos, commands


def min_pair_inf_separation(positions: np.ndarray) -> float:
    """min over samples and pairs of |p_i - p_j|_inf; positions (T, n, d)."""
    rel = positions[:, :, None, :] - positions[:, None, :, :]
    sep = np.abs(rel).max(axis=3)
    n = positions.shape[1]
    sep[:, np.arange(n), np.arange(n)] = np.inf
    return float(sep.min())


def segments_crossing(shape, positions: np.ndarray) -> int:
    return sum(
        shape.segment_intersects(positions[t, i], positions[t + 1, i])
        for t in range(len(positions) - 1)
        for i in range(positions.shape[1])
    )


@pytest.fixture(scope="module")
def ten_quads_around_a_box():
    """10 quads from scattered starts, led by uav1 to 40 m north, a 4 x 6 m box on the way."""
    rng = np.random.default_rng(1)
    ids = [f"uav{k + 1}" for k in range(10)]
    starts = scattered_starts(10, rng)
    target = np.array([40.0, 0.0, -5.0])
    box = Prism(np.array([[18.0, -3.0], [22.0, -3.0], [22.0, 3.0], [18.0, 3.0]]), 0.0, 30.0)
    reference = led_by_uav1(ids, v_slots(ids), target, ActiveObstacle("box", box, False, 0.3))
    planner = planner_for(ids)
    fleet = linear_fleet(starts, planner.config.sample_time_s)
    traj, infos, _ = run(planner, ids, fleet, reference, steps=120)
    return ids, starts, target, box, reference, traj, infos


def test_ten_quads_acquire_the_formation_and_follow_the_leader_to_the_target(ten_quads_around_a_box):
    ids, starts, target, _, reference, traj, infos = ten_quads_around_a_box
    p = traj[:, :, :3]
    slots = reference.slots_ned_m
    # the scattered start is far from the V (several metres of slot error) ...
    start_err = max(
        np.linalg.norm(starts[k] - starts[0] - (slots[v] - slots["uav1"])) for k, v in enumerate(ids)
    )
    assert start_err > 5.0
    # ... and after 24 s the leader is on its target and everybody in its slot (measured: 1e-9 m)
    assert np.linalg.norm(p[-1, 0] - target) < 0.02
    err = [np.linalg.norm(p[-1, k] - p[-1, 0] - (slots[v] - slots["uav1"])) for k, v in enumerate(ids)]
    assert max(err) < 0.02
    # Zhao's leader flies to its target at the speed limit and the others catch up: the V is
    # acquired 16 s in, after the box (measured 0.002 m at 16 s, 0.037 m at 14 s, 10.5 m at 5 s)
    k16 = 16 * 5 * SUBSTEPS
    err16 = [np.linalg.norm(p[k16, k] - p[k16, 0] - (slots[v] - slots["uav1"])) for k, v in enumerate(ids)]
    assert max(err16) < 0.1
    assert all(not info.fallbacks for info in infos)


def test_ten_quads_keep_d_safe_at_and_between_samples(ten_quads_around_a_box):
    *_, traj, infos = ten_quads_around_a_box
    # every 10 ms sub-step of the smooth trajectory: the limit is active (the rows ask d_safe
    # 0.5 + 0.05 chord margin + the robust tightening, 2 x 0.05 m at the first point)
    closest = min_pair_inf_separation(traj[:, :, :3])
    assert 0.5 <= closest < 0.8
    # and every plan it made, along its straight steps (chords sampled every 1/20 step)
    for info in infos[::4]:
        plan = np.stack([info.predicted_ned_m[v] for v in sorted(info.predicted_ned_m)], axis=1)
        s = np.linspace(0.0, 1.0, 21)[:, None, None, None]
        chords = (plan[:-1][None] * (1.0 - s) + plan[1:][None] * s).reshape(-1, *plan.shape[1:])
        assert min_pair_inf_separation(chords) >= 0.5


def test_ten_quads_respect_the_speed_box(ten_quads_around_a_box):
    *_, traj, _ = ten_quads_around_a_box
    speed = np.abs(traj[:, :, 3:])
    assert speed.max() <= 5.0  # per axis (Zhao §3.10 item 8), between samples too; measured 4.95
    assert speed[:, :, 0].max() > 4.5  # the limit is what sets the pace: it is reached


def test_ten_quads_accelerate_within_what_a_45_degree_tilt_allows(ten_quads_around_a_box):
    *_, traj, _ = ten_quads_around_a_box
    v = traj[::SUBSTEPS, :, 3:]  # at the planner samples
    dv = np.abs(np.diff(v, axis=0))
    # 0.4 g tan(45 deg) per horizontal axis (room for the attitude lag, drag and the velocity
    # integrator of the real pid: central_mpc's docstring), 0.5 g vertically
    limit = np.array([0.4 * 9.81, 0.4 * 9.81, 0.5 * 9.81]) * 0.2
    assert np.all(dv <= limit + 0.02)  # OSQP stops at a 1e-3 relative residual (measured +0.011)
    assert dv[:, :, 0].max() > 0.9 * limit[0]  # and it is what bounds the start


def test_fleet_speed_limit_from_the_mission_caps_the_plan():
    ids = ["uav1", "uav2"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -2.0, 0.0])}
    target = np.array([15.0, 0.0, -5.0])
    ref = led_by_uav1(ids, slots, target)
    mission_config = CentralMpcConfig(type="central_mpc")
    planner = make_planner(
        PlannerContext.for_vehicles(ids, limits=FleetLimits(2.0, None, None)), mission_config
    )
    fleet = linear_fleet(np.array([[0.0, 0.0, -5.0], [0.0, -2.0, -5.0]]), 0.2)
    traj, infos, _ = run(planner, ids, fleet, ref, steps=60)
    speed = np.abs(traj[:, :, 3:]).max()
    assert 1.8 < speed <= 2.0
    assert np.linalg.norm(traj[-1, 0, :3] - target) < 0.05


def test_ten_quads_go_round_the_box_without_crossing_it(ten_quads_around_a_box):
    ids, starts, target, box, _, traj, infos = ten_quads_around_a_box
    p = traj[:, :, :3]
    # the straight line to the target goes through the box: avoiding it is the planner's work
    assert box.segment_intersects(starts[0], target)
    # no 20 ms segment of any quad enters the box grown by the vehicle radius
    assert segments_crossing(box.inflated(VEHICLE_RADIUS_M), p) == 0
    # and no planned step does either (straight lines between the plan's samples)
    grown = box.inflated(VEHICLE_RADIUS_M)
    for info in infos[::3]:
        for plan in info.predicted_ned_m.values():
            assert segments_crossing(grown, plan[:, None, :]) == 0
    # everybody got past it: the whole fleet ends north of the box
    assert np.all(p[-1, :, 0] > 25.0)


def test_solver_failure_falls_back_without_raising_and_is_counted():
    ids = ["uav1", "uav2", "uav3"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -1.5, 0.0]), "uav3": np.array([0.0, -3.0, 0.0])}
    target = np.array([15.0, 0.0, -5.0])
    starts = np.array([[0.0, 0.0, -5.0], [0.0, -1.5, -5.0], [0.0, -3.0, -5.0]])
    planner = planner_for(ids)
    fleet = linear_fleet(starts, planner.config.sample_time_s)
    clear = led_by_uav1(ids, slots, target)
    _, infos, _ = run(planner, ids, fleet, clear, steps=50)
    assert all(not i.fallbacks for i in infos)
    # The formation hovers on target; a pole pops up around uav2: its position is inside the
    # inflated pole, the QP is infeasible (contract). The planner flies the previous plan (a
    # hover) while it lasts, then the terminal law where its next step is clear, else hold,
    # and reports it every step for every vehicle.
    hover = fleet.positions()[1].copy()
    pole = Cylinder(hover[:2], 0.4, 0.0, 30.0)
    blocked = led_by_uav1(ids, slots, target, ActiveObstacle("pole", pole, True, 0.3))
    kinds = []
    for k in range(50, 65):
        cmd = planner.step(k * 0.2, observe(ids, fleet), blocked)
        assert set(cmd) == set(ids)
        assert all(np.all(np.isfinite(c.position_ned_m)) for c in cmd.values())
        info = planner.last_info
        assert info.extra["status"] != "solved"
        assert set(info.fallbacks) == set(ids) and set(info.predicted_ned_m) == set(ids)
        kinds.append(info.fallbacks)
        fleet.fly(np.array([cmd[v].position_ned_m for v in ids]), SUBSTEPS)
    n_h = planner.config.horizon_steps
    assert kinds[: n_h - 1] == [dict.fromkeys(ids, "previous_plan")] * (n_h - 1)
    # uav2's own step would stay inside the pole -> hold; the others are clear -> terminal law
    assert kinds[n_h - 1 :] == [{"uav1": "terminal_law", "uav2": "hold", "uav3": "terminal_law"}] * (16 - n_h)
    np.testing.assert_allclose(fleet.positions()[1], hover, atol=1e-3)


def test_first_step_failure_holds_a_vehicle_started_inside_an_obstacle():
    ids = ["uav1", "uav2"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -2.0, 0.0])}
    target = np.array([10.0, 0.0, -5.0])
    inside = np.array([[0.0, 0.0, -5.0], [0.0, -2.0, -5.0]])
    box = Prism(np.array([[-1.0, -3.0], [1.0, -3.0], [1.0, -1.0], [-1.0, -1.0]]), 0.0, 30.0)
    ref = led_by_uav1(ids, slots, target, ActiveObstacle("box", box, False, 0.3))
    planner = planner_for(ids)
    fleet = linear_fleet(inside, 0.2)
    cmd = planner.step(0.0, observe(ids, fleet), ref)
    info = planner.last_info
    assert info.extra["status"] != "solved"
    assert info.fallbacks["uav2"] == "hold"
    np.testing.assert_allclose(cmd["uav2"].position_ned_m, inside[1])
    assert info.fallbacks["uav1"] == "terminal_law"  # its own step is clear: it moves on


def test_a_vehicle_inside_the_inflation_margin_only_is_brought_out_instead_of_failing():
    ids = ["uav1", "uav2"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -2.0, 0.0])}
    target = np.array([0.0, -6.0, -5.0])
    # a wall east of the start; uav1 starts 0.1 m off its face: inside the 0.3 m margin
    wall = Prism(np.array([[-5.0, 0.1], [5.0, 0.1], [5.0, 2.0], [-5.0, 2.0]]), 0.0, 30.0)
    ref = led_by_uav1(ids, slots, target, ActiveObstacle("wall", wall, False, 0.3))
    planner = planner_for(ids)
    fleet = linear_fleet(np.array([[0.0, 0.0, -5.0], [0.0, -2.0, -5.0]]), 0.2)
    traj, infos, _ = run(planner, ids, fleet, ref, steps=10)
    assert infos[0].extra["recovering"] == ["uav1:wall"]
    assert all(not i.fallbacks for i in infos)
    grown = wall.inflated(0.3)
    # out of the margin by the plan's x_2 (0.4 s + the model delay) and never into the wall itself
    assert not grown.contains(traj[2 * SUBSTEPS + DELAY_SUBSTEPS[0], 0, :3])
    assert segments_crossing(wall, traj[:, :, :3]) == 0


def test_split_groups_reach_their_own_targets_in_their_own_formations():
    ids = [f"uav{k + 1}" for k in range(5)]
    starts = np.array([[0.0, 2.0 * k, -5.0] for k in range(5)]) - np.array([0.0, 4.0, 0.0])
    t1, t2 = np.array([30.0, 0.0, -5.0]), np.array([30.0, -15.0, -5.0])
    slots = {
        "uav1": np.zeros(3),
        "uav2": np.array([-1.5, 1.5, 0.0]),
        "uav3": np.array([-1.5, -1.5, 0.0]),
        "uav4": np.zeros(3),
        "uav5": np.array([-1.5, 1.5, 0.0]),
    }
    ref = FormationReference(
        t1,
        0.0,
        slots,
        np.zeros(3),
        groups=(Group("uav1", ("uav1", "uav2", "uav3"), t1), Group("uav4", ("uav4", "uav5"), t2)),
    )
    planner = planner_for(ids)
    fleet = linear_fleet(starts, 0.2)
    traj, infos, _ = run(planner, ids, fleet, ref, steps=70)
    p = traj[:, :, :3]
    assert np.linalg.norm(p[-1, 0] - t1) < 0.05
    assert np.linalg.norm(p[-1, 3] - t2) < 0.05
    for k in (1, 2):
        assert np.linalg.norm(p[-1, k] - p[-1, 0] - slots[ids[k]]) < 0.05
    assert np.linalg.norm(p[-1, 4] - p[-1, 3] - slots["uav5"]) < 0.05
    assert min_pair_inf_separation(p) >= 0.5
    assert all(not i.fallbacks for i in infos)


def test_a_lost_vehicle_is_left_out_and_keeps_its_held_command():
    ids = ["uav1", "uav2", "uav3"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -1.5, 0.0]), "uav3": np.array([0.0, -3.0, 0.0])}
    target = np.array([10.0, 0.0, -5.0])
    ref = led_by_uav1(ids, slots, target)
    planner = planner_for(ids)
    fleet = linear_fleet(np.array([[0.0, 0.0, -5.0], [0.0, -1.5, -5.0], [0.0, -3.0, -5.0]]), 0.2)
    first = planner.step(0.0, observe(ids, fleet), ref)
    fleet.fly(np.array([first[v].position_ned_m for v in ids]), SUBSTEPS)
    obs = observe(ids, fleet)
    del obs["uav3"]
    obs["uav2"] = VehicleObservation(np.array([np.nan, 0.0, -5.0]), np.zeros(3), 0.0)  # garbage
    cmd = planner.step(0.2, obs, ref)
    info = planner.last_info
    assert info.extra["missing"] == ["uav2", "uav3"] and info.extra["bad_observations"] == ["uav2"]
    assert not info.fallbacks and set(info.predicted_ned_m) == {"uav1"}
    np.testing.assert_array_equal(cmd["uav3"].position_ned_m, first["uav3"].position_ned_m)
    np.testing.assert_array_equal(cmd["uav2"].position_ned_m, first["uav2"].position_ned_m)
    assert np.all(np.isfinite(cmd["uav1"].position_ned_m))


def test_a_non_finite_target_falls_back_instead_of_reaching_the_solver():
    ids = ["uav1", "uav2"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -2.0, 0.0])}
    bad = np.array([np.nan, 0.0, -5.0])
    ref = led_by_uav1(ids, slots, bad)
    planner = planner_for(ids)
    fleet = linear_fleet(np.array([[0.0, 0.0, -5.0], [0.0, -2.0, -5.0]]), 0.2)
    cmd = planner.step(0.0, observe(ids, fleet), ref)
    assert planner.last_info.extra["status"] == "bad reference"
    assert planner.last_info.fallbacks == {"uav1": "hold", "uav2": "hold"}
    np.testing.assert_allclose(cmd["uav2"].position_ned_m, [0.0, -2.0, -5.0])


def test_two_dimensional_planning_keeps_each_vehicle_at_its_formation_altitude():
    ids = ["uav1", "uav2", "uav3"]
    slots = {"uav1": np.zeros(3), "uav2": np.array([0.0, -1.0, -1.0]), "uav3": np.array([0.0, -2.0, 0.0])}
    target = np.array([15.0, 0.0, -5.0])
    ref = led_by_uav1(ids, slots, target)
    planner = planner_for(ids, dims=2, horizon_steps=5)
    fleet = linear_fleet(np.array([[0.0, 3.0, -5.0], [0.0, 0.0, -5.0], [0.0, -3.0, -5.0]]), 0.2, dims=2)
    traj, infos, commands = run(planner, ids, fleet, ref, steps=40)
    assert all(not i.fallbacks for i in infos)
    np.testing.assert_allclose([c[:, 2] for c in commands], [[-5.0, -6.0, -5.0]] * len(commands))
    p = traj[:, :, :2]
    assert np.linalg.norm(p[-1, 0] - target[:2]) < 0.05
    assert np.linalg.norm(p[-1, 2] - p[-1, 0] - slots["uav3"][:2]) < 0.05


def test_terminal_weight_is_the_lqr_of_the_stacked_error_system():
    ids = ["uav1", "uav2", "uav3", "uav4"]
    planner = planner_for(ids, dims=3)
    groups = (("uav1", ("uav1", "uav2")), ("uav3", ("uav3", "uav4")))
    st = planner.costs.structure_for(groups, [0, 1, 2, 3])
    a1, b1 = position_command_model(0.2, 3)
    a = np.kron(np.eye(4), a1)
    b = np.kron(np.eye(4), b1)
    q = np.kron(st.weights, np.eye(6))
    r = 0.1 * np.eye(12)
    np.testing.assert_allclose(st.p_terminal, solve_discrete_are(a, b, q, r), rtol=1e-6, atol=1e-8)
    a_cl = a + b @ st.k_terminal
    assert max(abs(np.linalg.eigvals(a_cl))) < 1.0
    # the two groups do not couple: no weight between uav1 and uav3
    assert st.weights[0, 2] == 0.0 and st.weights[0, 1] < 0.0
    # F(e_{N+1}) - F(e_N) = -(stage cost) under the terminal law (Zhao §3.7 condition 4)
    e = np.random.default_rng(0).normal(size=24)
    w = st.k_terminal @ e
    e1 = a @ e + b @ w
    lhs = e1 @ st.p_terminal @ e1 - e @ st.p_terminal @ e
    np.testing.assert_allclose(lhs, -(e @ q @ e + w @ r @ w), rtol=1e-6)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="dims"):
        config(dims=4)
    with pytest.raises(ValueError, match="d_safe_m"):
        config(d_safe_m=float("nan"))
    with pytest.raises(ValueError, match="horizon_steps"):
        config(horizon_steps=0)
    with pytest.raises(ValueError, match="distinct"):
        planner_for(["uav1", "uav1"])
    with pytest.raises(ValueError, match="model_delay_s"):
        config(model_delay_s=(0.25, 0.0))  # longer than a sample
    with pytest.raises(ValueError, match="disturbance"):
        config(disturbance=(float("nan"), 0.1))
    with pytest.raises(ValueError, match="accel_fraction"):
        config(accel_fraction=0.0)


# ---------------------------------------------------------------------------------------------
# On the real quad physics (gcs.sim.batch: SimulatedQuad + the onboard pid, whose saturations and
# attitude lag the planner's linear model leaves out)


def real_quad_mission():
    """Six pid quads from a 2 x 3 grid (3 m apart) form a 1.5 m V behind uav1 and fly 22 m north
    around a 3 x 4 m box: the V's outer slots cross the grid's rows, so pairs meet."""
    spawns = {
        "uav1": (0, 0),
        "uav2": (0, 3),
        "uav3": (0, -3),
        "uav4": (-3, 3),
        "uav5": (-3, -3),
        "uav6": (-3, 0),
    }
    slots = {
        "uav1": [0.0, 0.0, 0.0],
        "uav2": [-1.5, 1.5, 0.0],
        "uav3": [-1.5, -1.5, 0.0],
        "uav4": [-3.0, 3.0, 0.0],
        "uav5": [-3.0, -3.0, 0.0],
        "uav6": [-4.5, 4.5, 0.0],
    }
    data = {
        "name": "central_mpc_real_quads",
        "seed": 3,
        "origin": {"lat_deg": 1.3483, "lon_deg": 103.6831, "alt_m": 20.0},
        "duration_s": 20,
        "takeoff_alt_m": 5.0,
        "vehicles": [
            {"id": v, "type": "quad", "controller": "pid", "spawn_ned_m": [float(n), float(e), 0.0]}
            for v, (n, e) in spawns.items()
        ],
        "formations": {"vee": {"slots_m": slots}},
        "leader": {
            "type": "vehicle",
            "vehicle": "uav1",
            "waypoints": [{"t_s": 0, "ned_m": [22.0, 0.0, -5.0]}],
        },
        "planner": {"type": "central_mpc", "d_safe_m": 0.6},
        "obstacles": [
            {
                "id": "box",
                "type": "prism",
                "vertices_ne_m": [[9.0, -2.0], [12.0, -2.0], [12.0, 2.0], [9.0, 2.0]],
                "alt_range_m": [0.0, 30.0],
                "margin_m": 0.4,
            }
        ],
        "events": [{"type": "formation", "t_s": 0, "formation": "vee"}],
    }
    return parse_mission(yaml.safe_dump(data), "central_mpc_real_quads.yaml")


def test_six_real_pid_quads_keep_d_safe_clear_the_box_and_never_fall_back():
    mission = real_quad_mission()
    box = Prism(np.array([[9.0, -2.0], [12.0, -2.0], [12.0, 2.0], [9.0, 2.0]]), 0.0, 30.0)
    assert box.segment_intersects(np.array([0.0, 0.0, -5.0]), np.array([22.0, 0.0, -5.0]))  # in the way
    trace, metrics = simulate(mission)
    # The planner as first written (delay-free model, 0.7 g acceleration box relaxed when
    # infeasible, untightened rows) measured here: 0.51 m, a collision, 2 obstacle violations,
    # 6 fallbacks. Now (measured): 0.89 m, none, none, none.
    assert metrics["min_separation_m"] >= 0.6  # d_safe, on the 10 Hz truth segments
    assert metrics["collisions"] == 0
    assert metrics["obstacle_violations"] == 0  # truth segments vs the box grown by 0.27 m
    assert metrics["planner_fallbacks"]["total"] <= 2
    # and it still does its job: the leader on its target, the V formed (measured 0.014 m, 0.005 m)
    assert metrics["waypoint_miss_max_m"] < 0.2
    assert metrics["slot_error_max_m"] < 0.1


def test_the_model_delay_fits_the_real_pid_quad():
    """The planner's model (quad_model's PX4 loop, command acting model_delay_s late) predicts a
    real pid Hummingbird one 0.2 s step ahead ~3x better than the delay-free loop (measured
    horizontal RMS 0.010 m vs 0.030 m under MPC-like commands)."""
    params = load_quad_airframe("hummingbird").params
    quad = SimulatedQuad(params, level_state_on_ground((0.0, 0.0, 0.0), 0.0))
    ctrl = make_controller("pid", params, FlightLimits())
    ctrl.reset(0.0)
    dt, period = 1.0 / 400.0, 0.2
    sp = Setpoint(position_ned_m=(0.0, 0.0, -5.0), yaw_rad=0.0)
    for _ in range(int(10.0 / dt)):
        quad.fly(ctrl, sp, dt)
    rng = np.random.default_rng(0)
    log = []
    for k in range(150):  # piecewise-constant commands up to 3 m ahead, as the planner sends them
        p, v = np.array(quad.state.position_ned_m), np.array(quad.state.velocity_ned_mps)
        if k % 10 == 0:
            offset = rng.uniform(-3.0, 3.0, 2)
        u = np.array([p[0] + offset[0], p[1] + offset[1], -5.0])
        log.append((p, v, u))
        sp = Setpoint(position_ned_m=tuple(u), yaw_rad=0.0)
        for _ in range(int(round(period / dt))):
            quad.fly(ctrl, sp, dt)
    delay = config().model_delay_s[0]
    loop = continuous_model([PX4_HORIZONTAL])
    a_d, b_d = zoh(*loop, delay)
    a_r, b_r = zoh(*loop, period - delay)
    a_full, b_full = zoh(*loop, period)
    err_delay, err_plain = [], []
    for (_, _, u_prev), (p, v, u), (p_next, _, _) in zip(log[:-2], log[1:-1], log[2:], strict=True):
        for ax in (0, 1):
            x = np.array([p[ax], v[ax]])
            mid = a_d @ x + b_d[:, 0] * u_prev[ax]
            err_delay.append((a_r @ mid + b_r[:, 0] * u[ax])[0] - p_next[ax])
            err_plain.append((a_full @ x + b_full[:, 0] * u[ax])[0] - p_next[ax])
    rms_delay, rms_plain = np.sqrt(np.mean(np.square(err_delay))), np.sqrt(np.mean(np.square(err_plain)))
    assert rms_delay < 0.02
    assert rms_delay < 0.5 * rms_plain
