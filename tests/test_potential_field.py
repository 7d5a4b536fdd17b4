"""Checks of the Liao et al. (2014) potential-field planner against the method note, section 6."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.planners import make_planner, planner_class
from gcs.planners.base import FormationReference, Limits, PlannerContext, VehicleObservation
from gcs.planners.potential_field.config import PotentialFieldConfig
from gcs.planners.potential_field.planner import (
    GRAVITY_MPS2,
    PotentialFieldGains,
    PotentialFieldPlanner,
    avoidance_gradient,
    avoidance_potential,
    complete_graph,
    desired_velocities,
    formation_potential,
    inner_loop_accelerations,
    laplacian,
    leader_potential,
    potential_gradient,
    wrap_angles_rad,
    yaw_rates,
)
from vehicles.frames import wrap_angle_rad

GAINS = PotentialFieldGains()
IDS = ["uav1", "uav2", "uav3"]
LEADER_M = np.array([5.0, -3.0, -5.0])
# Triangle of side 10 m (> 2 R_a, so no avoidance at rest); UAV 2 holds the leader's slot.
TRIANGLE_M = np.array([[-8.66, -5.0, 0.0], [0.0, 0.0, 0.0], [-8.66, 5.0, 0.0]]) + [3.0, 4.0, 0.0]


def team(leader_access=None, vehicle_ids=IDS) -> PotentialFieldPlanner:
    """The planner with the paper's gains over the complete graph; c_i given as a list."""
    access = None if leader_access is None else dict(zip(vehicle_ids, map(float, leader_access)))
    config = PotentialFieldConfig(type="potential_field", leader_access=access)
    return PotentialFieldPlanner(PlannerContext.for_vehicles(vehicle_ids), config)


def path_graph(n: int) -> np.ndarray:
    a = np.zeros((n, n))
    for i in range(n - 1):
        a[i, i + 1] = a[i + 1, i] = 1.0
    return a


def reference(slots_m: np.ndarray, leader_yaw_rad: float = 0.0, ids=IDS) -> FormationReference:
    return FormationReference(
        leader_position_ned_m=LEADER_M,
        leader_yaw_rad=leader_yaw_rad,
        slots_ned_m={vid: slots_m[k] for k, vid in enumerate(ids)},
        leader_slot_ned_m=slots_m[1],
    )


def observe(p_m, v_mps=None, yaw_rad=None, ids=IDS) -> dict[str, VehicleObservation]:
    n = len(ids)
    v_mps = np.zeros((n, 3)) if v_mps is None else v_mps
    yaw_rad = np.zeros(n) if yaw_rad is None else yaw_rad
    return {vid: VehicleObservation(p_m[k], v_mps[k], float(yaw_rad[k])) for k, vid in enumerate(ids)}


def min_separation_m(p_m: np.ndarray) -> float:
    d = np.linalg.norm(p_m[:, None] - p_m[None], axis=2)
    return float((d + np.diag(np.full(len(p_m), np.inf))).min())


# ---------------------------------------------------------------------------------------------
# 1. Laplacian (4)-(5)


@pytest.mark.parametrize("adjacency", [complete_graph(3), complete_graph(7), path_graph(5)])
def test_laplacian_of_connected_graph(adjacency):
    n = len(adjacency)
    lap = laplacian(adjacency)
    assert np.array_equal(lap, lap.T)
    assert np.allclose(lap.sum(axis=1), 0.0)
    eig = np.linalg.eigvalsh(lap)
    assert np.sum(np.abs(eig) < 1e-9) == 1 and np.all(eig > -1e-9)
    assert np.linalg.matrix_rank(lap) == n - 1


def test_laplacian_rejects_directed_graph_and_sees_disconnection():
    with pytest.raises(ValueError):
        laplacian(np.array([[0, 1], [0, 0]]))
    two_parts = np.zeros((4, 4))
    two_parts[0, 1] = two_parts[1, 0] = two_parts[2, 3] = two_parts[3, 2] = 1
    assert np.linalg.matrix_rank(laplacian(two_parts)) == 2


# ---------------------------------------------------------------------------------------------
# 2. Potentials and the velocity law (15)


def total_potential(p, slots, adjacency, c):
    return (
        formation_potential(p, slots, adjacency)
        + avoidance_potential(p, GAINS)
        + leader_potential(p, slots, LEADER_M, slots[1], c)
    )


def test_velocity_law_is_gradient_descent_on_printed_potentials():
    rng = np.random.default_rng(2)
    adjacency = np.array([[0, 1, 1, 0], [1, 0, 1, 1], [1, 1, 0, 0], [0, 1, 0, 0]], float)
    c = np.array([0.5, 0.0, 2.0, 1.0])
    slots = rng.uniform(-10, 10, (4, 3))
    checked_inside = 0
    while checked_inside < 20:
        p = rng.uniform(-4, 4, (4, 3))
        d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(4, 1)]
        # Stay off the discontinuity at R_a and out of the 1e9-steep core.
        if np.any(np.abs(d - GAINS.r_a_m) < 0.05) or np.any(d < 3.0):
            continue
        checked_inside += int(np.any(d < GAINS.r_a_m))
        h = 1e-6
        numeric = np.zeros_like(p)
        for idx in np.ndindex(p.shape):
            dp = np.zeros_like(p)
            dp[idx] = h
            numeric[idx] = (
                total_potential(p + dp, slots, adjacency, c) - total_potential(p - dp, slots, adjacency, c)
            ) / (2 * h)
        law = GAINS.k_f * potential_gradient(p, slots, LEADER_M, slots[1], adjacency, c, GAINS)
        np.testing.assert_allclose(law, GAINS.k_f * numeric, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("d_m", [4.9, 4.75, 4.5, 4.25])
def test_avoidance_is_repulsive_with_paper_magnitude(d_m):
    direction = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
    p = np.array([[1.0, 2.0, -5.0], [1.0, 2.0, -5.0] + d_m * direction])
    term = GAINS.k_f * avoidance_gradient(p, GAINS)
    expected_mps = 0.4605 * 10 ** (9 - 2 * d_m)
    for i, away in ((0, -direction), (1, direction)):
        assert np.linalg.norm(term[i]) == pytest.approx(expected_mps, rel=1e-4)
        assert np.dot(term[i], away) == pytest.approx(np.linalg.norm(term[i]))
    # With both vehicles on their slots and the leader consistent, (15) reduces to that term.
    v = desired_velocities(p, p, p[0], p[0], complete_graph(2), [1.0, 1.0], GAINS)
    np.testing.assert_allclose(v, term, atol=1e-12)


def test_avoidance_jumps_at_r_a_and_vanishes_outside():
    at_r_a = GAINS.k_f * avoidance_gradient(np.array([[0, 0, 0], [5.0, 0, 0]]), GAINS)
    assert np.linalg.norm(at_r_a[0]) == pytest.approx(0.046, abs=5e-4)
    for d_m in (5.001, 6.0, 50.0):
        assert not np.any(avoidance_gradient(np.array([[0, 0, 0], [0, d_m, 0]]), GAINS))


def test_avoidance_acts_between_vehicles_that_are_not_graph_neighbours():
    p = np.array([[0.0, 0, 0], [20.0, 0, 0], [0.0, 4.5, 0]])
    # Path 1-2-3: vehicles 1 and 3 do not talk, but still repel (D_i of (6) is not N_i).
    v = desired_velocities(p, p, p[1], p[1], path_graph(3), [0, 1, 0], GAINS)
    assert v[0, 1] < -0.4 and v[2, 1] > 0.4


def test_coincident_vehicles_are_pushed_apart_without_nan():
    p = np.array([[1.0, 1.0, -5.0]] * 2 + [[30.0, 0.0, -5.0]])
    v = desired_velocities(p, p, p[2], p[2], complete_graph(3), np.ones(3), GAINS)
    assert np.all(np.isfinite(v))
    assert np.linalg.norm(v[0]) == pytest.approx(GAINS.max_speed_mps)
    np.testing.assert_allclose(v[0], -v[1])
    assert not np.any(v[2])


# ---------------------------------------------------------------------------------------------
# 5. Linear closed loop: (L_G + C_f) (x) K_f and (x) K_v


def time_constants_s(c, k):
    lc = laplacian(complete_graph(3)) + np.diag(c)
    eig = np.linalg.eigvals(np.kron(lc, k * np.eye(3))).real
    assert np.all(eig < 0)
    return sorted({round(-1.0 / e, 2) for e in eig}, reverse=True)


def test_closed_loop_time_constants():
    assert time_constants_s([1, 1, 1], GAINS.k_f) == [10.0, 2.5]
    assert time_constants_s([1, 1, 1], GAINS.k_v) == [2.86, 0.71]
    assert time_constants_s([0, 1, 0], GAINS.k_f) == [37.32, 3.33, 2.68]
    assert time_constants_s([0, 1, 0], GAINS.k_v) == [10.66, 0.95, 0.77]


@pytest.mark.parametrize("c", [[1.0, 1.0, 1.0], [0.0, 1.0, 0.0]])
def test_code_linearisation_is_the_analysed_matrix(c):
    """Far apart and unsaturated, the code's laws are exactly (L_G + C_f) (x) K."""
    lc = laplacian(complete_graph(3)) + np.diag(c)
    p0 = TRIANGLE_M + LEADER_M - TRIANGLE_M[1]
    h = 1e-3
    jac_f = np.zeros((9, 9))
    jac_v = np.zeros((9, 9))
    for col in range(9):
        dx = np.zeros(9)
        dx[col] = h
        dp = dx.reshape(3, 3)
        jac_f[:, col] = (
            desired_velocities(
                p0 + dp, TRIANGLE_M, LEADER_M, TRIANGLE_M[1], complete_graph(3), c, GAINS
            ).ravel()
            / h
        )
        jac_v[:, col] = (
            inner_loop_accelerations(dp, np.zeros((3, 3)), complete_graph(3), c, GAINS).ravel() / h
        )
    np.testing.assert_allclose(jac_f, np.kron(lc, GAINS.k_f * np.eye(3)), atol=1e-9)
    np.testing.assert_allclose(jac_v, np.kron(lc, GAINS.k_v * np.eye(3)), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# 6. Limits


def test_saturation_bounds_and_keeps_direction():
    rng = np.random.default_rng(6)
    adjacency, c = complete_graph(5), np.ones(5)
    p = rng.uniform(-200, 200, (5, 3))
    slots = rng.uniform(-200, 200, (5, 3))
    v = desired_velocities(p, slots, LEADER_M, slots[0], adjacency, c, GAINS)
    raw = GAINS.k_f * potential_gradient(p, slots, LEADER_M, slots[0], adjacency, c, GAINS)
    speed = np.linalg.norm(v, axis=1)
    assert np.all(speed <= GAINS.max_speed_mps + 1e-12) and np.any(speed > GAINS.max_speed_mps - 1e-9)
    np.testing.assert_allclose(np.sum(v * raw, axis=1), speed * np.linalg.norm(raw, axis=1))

    vel = rng.uniform(-20, 20, (5, 3))
    acc = inner_loop_accelerations(vel, v, adjacency, c, GAINS)
    raw_acc = GAINS.k_v * (laplacian(adjacency) + np.diag(c)) @ (vel - v)
    horizontal = np.linalg.norm(acc[:, :2], axis=1)
    assert GAINS.max_accel_mps2 == pytest.approx(GRAVITY_MPS2 * math.tan(0.3))
    assert np.all(horizontal <= GAINS.max_accel_mps2 + 1e-12)
    assert np.all(np.abs(acc[:, 2]) <= GAINS.max_accel_mps2 + 1e-12)
    np.testing.assert_allclose(
        np.sum(acc[:, :2] * raw_acc[:, :2], axis=1), horizontal * np.linalg.norm(raw_acc[:, :2], axis=1)
    )

    rates = yaw_rates(rng.uniform(-np.pi, np.pi, 5), 2.0, adjacency, c * 5, GAINS)
    assert np.all(np.abs(rates) <= GAINS.max_yaw_rate_radps)


# ---------------------------------------------------------------------------------------------
# Yaw (24)


def test_array_wrap_matches_frames_wrap():
    angles = np.concatenate([np.linspace(-13, 13, 1001), [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0]])
    np.testing.assert_allclose(wrap_angles_rad(angles), [wrap_angle_rad(a) for a in angles], atol=1e-12)


def test_yaw_wrap_gives_small_rate_across_pi():
    yaws = np.array([np.pi - 0.05, -np.pi + 0.05, np.pi])
    rates = yaw_rates(yaws, -np.pi + 0.02, complete_graph(3), np.ones(3), GAINS)
    assert np.all(np.abs(rates) < 0.15)
    # UAV 1 is "behind" everybody across +pi: it must turn positive, UAV 2 negative.
    assert rates[0] > 0 and rates[1] < 0


def test_yaws_converge_to_leader_yaw():
    yaws = np.array([3.0, -3.0, 0.5])
    for _ in range(600):
        yaws = wrap_angles_rad(yaws + 0.1 * yaw_rates(yaws, -2.9, complete_graph(3), [0, 1, 0], GAINS))
    assert np.all(np.abs(wrap_angles_rad(yaws + 2.9)) < 1e-3)


# ---------------------------------------------------------------------------------------------
# 4., 7. Kinematic closed loop with the planner (p_dot = desired velocity, 10 Hz)


def fly(planner, p_m, slots_m, duration_s):
    ref = reference(slots_m)
    dt_s = 1.0 / planner.rate_hz
    closest_m = min_separation_m(p_m)
    for k in range(int(duration_s * planner.rate_hz)):
        cmds = planner.step(k * dt_s, observe(p_m), ref)
        p_m = p_m + dt_s * np.array([cmds[vid].velocity_ned_mps for vid in IDS])
        closest_m = min(closest_m, min_separation_m(p_m))
    return p_m, closest_m


@pytest.mark.parametrize("c", [[1.0, 1.0, 1.0], [0.0, 1.0, 0.0]])
def test_triangle_converges_from_scattered_start(c):
    planner = team(c)
    start_m = np.array([[12.0, -7.0, -3.0], [-4.0, 9.0, -8.0], [-15.0, -12.0, -5.0]])
    p_m, closest_m = fly(planner, start_m, TRIANGLE_M, 400.0)
    target_m = LEADER_M + TRIANGLE_M - TRIANGLE_M[1]
    assert np.all(np.linalg.norm(p_m - target_m, axis=1) < 0.05)
    assert np.linalg.norm(p_m[1] - LEADER_M) < 0.05  # UAV 2 has the leader's slot
    assert closest_m > 3.9


@pytest.mark.parametrize("lateral_offset_m", [0.0, 0.3])
def test_slot_swap_never_collides(lateral_offset_m):
    planner = team()
    swapped_m = TRIANGLE_M[[2, 1, 0]]
    mid_m = LEADER_M + (TRIANGLE_M[0] + TRIANGLE_M[2]) / 2 - TRIANGLE_M[1]
    # UAV 1 and 3 start 6 m apart, each heading for the other's slot.
    start_m = np.array([mid_m + [0, -3, 0], LEADER_M, mid_m + [lateral_offset_m, 3, 0]])
    p_m, closest_m = fly(planner, start_m, swapped_m, 200.0)
    assert closest_m > 3.9
    if lateral_offset_m:
        # Any asymmetry lets them slide past each other; an exact head-on start is a saddle
        # where they stop ~4.2 m apart (a known limit of gradient laws), still without collision.
        assert np.all(np.linalg.norm(p_m - (LEADER_M + swapped_m - swapped_m[1]), axis=1) < 0.05)


# ---------------------------------------------------------------------------------------------
# Planner interface


def test_step_commands_velocity_acceleration_and_yaw_rate():
    planner = team()
    p_m = np.array([[0.0, 0, -5], [10, 0, -5], [0, 10, -5]])
    v_mps = np.array([[1.0, 0, 0], [0, 0, 0], [0, -1, 0.5]])
    yaws = np.array([0.1, 0.2, 0.3])
    cmds = planner.step(0.0, observe(p_m, v_mps, yaws), reference(TRIANGLE_M, 0.4))
    assert set(cmds) == set(IDS)
    v_r = desired_velocities(p_m, TRIANGLE_M, LEADER_M, TRIANGLE_M[1], complete_graph(3), np.ones(3), GAINS)
    acc = inner_loop_accelerations(v_mps, v_r, complete_graph(3), np.ones(3), GAINS)
    rates = yaw_rates(yaws, 0.4, complete_graph(3), np.ones(3), GAINS)
    for k, vid in enumerate(IDS):
        cmd = cmds[vid]
        assert cmd.position_ned_m is None and cmd.yaw_rad is None
        np.testing.assert_allclose(cmd.velocity_ned_mps, v_r[k])
        np.testing.assert_allclose(cmd.acceleration_ned_mps2, acc[k])
        assert cmd.yaw_rate_radps == pytest.approx(rates[k])
    assert planner.last_info.solve_ms > 0.0


def test_missing_observation_drops_the_vehicle_from_the_team():
    c = np.array([1.0, 0.5, 2.0])
    planner = team(c)
    p_m = np.array([[0.0, 0, -5], [3, 1, -5], [0, 10, -5]])
    obs = observe(p_m)
    del obs["uav2"]
    cmds = planner.step(0.0, obs, reference(TRIANGLE_M))
    assert set(cmds) == {"uav1", "uav3"}
    assert planner.last_info.extra["missing"] == ["uav2"]
    # Same as a team made of uav1 and uav3 only: uav2 is neither a neighbour nor an obstacle.
    rest = [0, 2]
    v_r = desired_velocities(
        p_m[rest], TRIANGLE_M[rest], LEADER_M, TRIANGLE_M[1], complete_graph(2), c[rest], GAINS
    )
    np.testing.assert_allclose(cmds["uav1"].velocity_ned_mps, v_r[0])
    np.testing.assert_allclose(cmds["uav3"].velocity_ned_mps, v_r[1])
    assert planner.step(0.1, {}, reference(TRIANGLE_M)) == {}


def planner_config(**overrides) -> PotentialFieldConfig:
    return PotentialFieldConfig(type="potential_field", **overrides)


def test_make_planner_from_config_and_limits():
    assert planner_class("potential_field") is PotentialFieldPlanner
    planner = make_planner(PlannerContext.for_vehicles(IDS), planner_config())
    assert planner.rate_hz == 10.0 and planner.gains == GAINS
    np.testing.assert_array_equal(planner.adjacency, complete_graph(3))
    np.testing.assert_array_equal(planner.leader_access, np.ones(3))

    cfg = planner_config(
        rate_hz=5.0, graph={"edges": [["uav1", "uav2"], ["uav3", "uav2"]]}, leader_access={"uav2": 1.0}
    )
    limits = Limits(max_speed_mps=3.0, max_tilt_rad=0.2, max_yaw_rate_radps=None)
    planner = make_planner(PlannerContext.for_vehicles(IDS, limits=limits), cfg)
    assert planner.rate_hz == 5.0
    np.testing.assert_array_equal(planner.adjacency, path_graph(3))
    np.testing.assert_array_equal(planner.leader_access, [0.0, 1.0, 0.0])
    assert planner.gains.max_speed_mps == 3.0
    assert planner.gains.max_accel_mps2 == pytest.approx(GRAVITY_MPS2 * math.tan(0.2))
    assert planner.gains.max_yaw_rate_radps == 1.8


def test_bad_configs_are_rejected():
    context = PlannerContext.for_vehicles(IDS)
    with pytest.raises(ValueError, match="unknown planner type 'nope'"):
        make_planner(context, SimpleNamespace(type="nope"))
    with pytest.raises(ValueError, match="Assumption 1"):  # uav3 isolated
        make_planner(context, planner_config(graph={"edges": [["uav1", "uav2"]]}))
    with pytest.raises(ValueError, match="positive sum"):  # nobody hears the leader
        make_planner(context, planner_config(leader_access={"uav1": 0.0}))
    with pytest.raises(ValueError, match="less than 0"):
        planner_config(k_f=0.1)
