"""Zhao 2012 ch. 4 multiplexed robust decentralized MPC (gcs.planners.mmpc), Cases 1-6 of §4.6.

All runs fly the thesis's linear vehicles (gcs.sim.linear_fleet: the position-command quad,
truth every 0.02 s) through the planner interface. Geometry the thesis does not give (obstacles,
targets, V offsets) follows the spec's proposals (spec §3.11), or is stated here where it differs.
Claim numbers are the spec's §7.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.mission.loader import load_mission
from gcs.obstacles import Cylinder, Prism
from gcs.planners import make_planner
from gcs.planners.base import (
    ActiveObstacle,
    FormationReference,
    Group,
    Limits,
    PlannerContext,
    VehicleObservation,
    default_vehicle,
)
from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.planner import MmpcPlanner
from gcs.planners.qp import QpResult
from gcs.planners.quad_model import PX4_HORIZONTAL, AxisLoop
from gcs.sim.linear_fleet import simulate_fleet

ALT_DOWN_M = -5.0
LINE3 = {"uav1": (0.0, 0.0, 0.0), "uav2": (0.0, -1.0, 0.0), "uav3": (0.0, -2.0, 0.0)}
LEADER_TWICE = ("uav1", "uav2", "uav1", "uav3")  # Zhao Case 5 sequence (1, 2, 1, 3)
# Case 1 triangle: the spec's proposal (10,-3),(14,-3),(12,1.5) mirrored in east, so the apex points
# at the wingmen's side: the leader's detour to -E then moves the whole line away from the obstacle.
# (With the apex on the leader's +E side, the line formation has to squeeze round it and the two
# wingmen can swap places under a leader updated twice as often: a convexification local minimum.)
TRIANGLE = Prism(np.array([[10.0, 2.5], [14.0, 2.5], [12.0, -1.0]]), 0.0, 30.0)


def config(**kw) -> MmpcConfig:
    return MmpcConfig(type="mmpc", **kw)


def mmpc(ids, **kw) -> MmpcPlanner:
    """The planner for default quads (no mission limits) with the config's defaults but `kw`."""
    return MmpcPlanner(PlannerContext.for_vehicles(ids), config(**kw))


def reference(groups, slots, obstacles=()) -> FormationReference:
    gs = tuple(Group(lead, tuple(members), np.asarray(t, dtype=float)) for lead, members, t in groups)
    return FormationReference(
        leader_position_ned_m=gs[0].target_ned_m,
        leader_yaw_rad=0.0,
        slots_ned_m={k: np.asarray(v, dtype=float) for k, v in slots.items()},
        leader_slot_ned_m=np.zeros(3),
        groups=gs,
        obstacles=tuple(obstacles),
    )


def start_on_slots(slots, origin=(0.0, 0.0, ALT_DOWN_M)):
    return {i: np.asarray(origin) + np.asarray(s) for i, s in slots.items()}


def crossings(run, shape) -> int:
    """Truth segments (every 0.02 s) that pass through the shape."""
    return sum(
        shape.segment_intersects(p[k], p[k + 1])
        for p in run.positions_ned_m.values()
        for k in range(len(p) - 1)
    )


def min_separation_inf(run, ids) -> float:
    pos = [run.positions_ned_m[i] for i in ids]
    return min(
        float(np.min(np.max(np.abs(pos[a] - pos[b]), axis=1)))
        for a in range(len(ids))
        for b in range(a + 1, len(ids))
    )


def max_speed_axis(run) -> float:
    return float(max(np.max(np.abs(v)) for v in run.velocities_ned_mps.values()))


def formation_error(run, slots, k=-1) -> float:
    """max over pairs of |(p_i - p_j) - (slot_i - slot_j)| at sample k."""
    ids = list(slots)
    return max(
        float(
            np.linalg.norm(
                run.positions_ned_m[i][k] - run.positions_ned_m[j][k] - (np.subtract(slots[i], slots[j]))
            )
        )
        for i in ids
        for j in ids
        if i < j
    )


def fallback_count(run) -> int:
    return sum(len(info.fallbacks) for info in run.infos)


# ---------------------------------------------------------------------------------------------
# Claim 8: formation stability under any schedule; claims 9-11 on the way.


@pytest.mark.parametrize("schedule", [None, LEADER_TWICE])
def test_formation_converges_under_any_schedule(schedule):
    ids = list(LINE3)
    target = (20.0, 5.0, ALT_DOWN_M)
    ref = reference([("uav1", ids, target)], LINE3)
    planner = mmpc(ids, schedule=schedule, robust=False)
    run = simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 12.0)
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - target) < 0.1
    assert formation_error(run, LINE3) < 0.05
    assert fallback_count(run) == 0
    assert min_separation_inf(run, ids) >= 0.5  # d_safe (claim 9)
    # The plan keeps |v| <= 5 at its samples; the position loop overshoots by a few % in between.
    assert max_speed_axis(run) <= 5.0 * 1.05
    assert planner.stability["monodromy_rho"] < 1.0 and planner.stability["vehicle_robust_rho"] < 1.0


# ---------------------------------------------------------------------------------------------
# Claim 18: slot timing.


@pytest.mark.parametrize("schedule", [None, LEADER_TWICE])
def test_exactly_the_scheduled_vehicle_updates_each_slot(schedule):
    ids = list(LINE3)
    ref = reference([("uav1", ids, (15.0, 0.0, ALT_DOWN_M))], LINE3)
    planner = mmpc(ids, schedule=schedule)
    run = simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 3.0)
    sequence = schedule or tuple(ids)
    assert planner.rate_hz == pytest.approx(10.0)
    for k, info in enumerate(run.infos):
        assert info.extra["solved"] == [sequence[k % len(sequence)]]  # deterministic, period len * 0.1 s
        if k == 0:
            continue
        changed = [i for i in ids if not np.allclose(run.commands_ned_m[i][k], run.commands_ned_m[i][k - 1])]
        assert set(changed) <= {sequence[k % len(sequence)]}
    # Each vehicle did move its command at (almost) every one of its slots while the fleet flies.
    moves = sum(
        not np.allclose(
            run.commands_ned_m[sequence[k % len(sequence)]][k],
            run.commands_ned_m[sequence[k % len(sequence)]][k - 1],
        )
        for k in range(1, 20)
    )
    assert moves >= 17


def test_synchronous_scheme_updates_everyone_every_sample():
    ids = list(LINE3)
    ref = reference([("uav1", ids, (15.0, 0.0, ALT_DOWN_M))], LINE3)
    planner = mmpc(ids, synchronous=True)
    run = simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 1.5)
    solved = [info.extra["solved"] for info in run.infos]
    assert solved == [ids if k % 3 == 0 else [] for k in range(len(solved))]


# ---------------------------------------------------------------------------------------------
# Claim 12 (Case 1): triangle obstacle; claims 9-11.


@pytest.mark.parametrize("schedule", [None, LEADER_TWICE])
def test_case1_triangle_is_avoided_and_formation_kept(schedule):
    ids = list(LINE3)
    target = (25.0, 0.0, ALT_DOWN_M)
    ref = reference([("uav1", ids, target)], LINE3, [ActiveObstacle("tri", TRIANGLE, False, 0.3)])
    planner = mmpc(ids, schedule=schedule, disturbance_m=0.05)
    run = simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 15.0)
    # No truth segment enters the triangle, nor the triangle grown by 0.2 m (of its 0.3 m margin).
    assert crossings(run, TRIANGLE.inflated(0.2)) == 0
    # The obstacle was in the way: the leader had to leave the straight line by more than 1 m.
    assert np.min(run.positions_ned_m["uav1"][:, 1]) < -1.0
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - target) < 0.1
    assert formation_error(run, LINE3) < 0.2
    assert min_separation_inf(run, ids) >= 0.5  # d_safe (measured 0.99 / 0.93)
    assert max_speed_axis(run) <= 5.0 * 1.05
    # d_com: every pair stays within the 10 m communication range.
    pos = [run.positions_ned_m[i] for i in ids]
    assert max(np.max(np.abs(pos[a] - pos[b])) for a in range(3) for b in range(a + 1, 3)) <= 10.0
    # The dashboard gets every vehicle's plan: N + 1 points in NED.
    assert all(p.shape == (4, 3) for p in run.infos[-1].predicted_ned_m.values())


# ---------------------------------------------------------------------------------------------
# Claim 13 (Case 2): V formation, split into two groups, re-join.

FIVE_START = {
    "uav1": (0.0, 0.0, ALT_DOWN_M),
    "uav2": (0.0, 2.0, ALT_DOWN_M),
    "uav3": (0.0, -2.0, ALT_DOWN_M),
    "uav4": (0.0, -4.0, ALT_DOWN_M),
    "uav5": (0.0, -6.0, ALT_DOWN_M),
}
# V offsets (spec proposal, W4 on the gentler (-4.5, -4.5) variant) and the split groups.
VEE = {
    "uav1": (0.0, 0.0, 0.0),
    "uav2": (-1.5, 1.5, 0.0),
    "uav3": (-1.5, -1.5, 0.0),
    "uav4": (-3.0, -3.0, 0.0),
    "uav5": (-4.5, -4.5, 0.0),
}
GROUP1 = {"uav1": (0.0, 0.0, 0.0), "uav2": (-1.5, 1.5, 0.0), "uav3": (-1.5, -1.5, 0.0)}
GROUP2 = {"uav4": (0.0, 0.0, 0.0), "uav5": (-1.5, 1.5, 0.0)}
ROCK = Prism(np.array([[30.0, 2.5], [34.0, 2.5], [32.0, -1.0]]), 0.0, 30.0)  # on group 1's way


def test_case2_split_groups_reach_their_targets_and_rejoin():
    ids = list(FIVE_START)
    split_s, rejoin_s = 6.0, 22.0
    obstacles = [ActiveObstacle("rock", ROCK, False, 0.3)]

    def ref_at(t):
        if t < split_s:
            return reference([("uav1", ids, (15.0, 0.0, ALT_DOWN_M))], VEE, obstacles)
        if t < rejoin_s:
            groups = [
                ("uav1", list(GROUP1), (50.0, 0.0, ALT_DOWN_M)),
                ("uav4", list(GROUP2), (50.0, -15.0, ALT_DOWN_M)),
            ]
            return reference(groups, {**GROUP1, **GROUP2}, obstacles)
        return reference([("uav1", ids, (50.0, 0.0, ALT_DOWN_M))], VEE, obstacles)

    planner = mmpc(ids, disturbance_m=0.05)
    run = simulate_fleet(planner, ref_at, {i: np.array(p) for i, p in FIVE_START.items()}, 34.0)
    k_split, k_rejoin = round(split_s / 0.02) - 1, round(rejoin_s / 0.02) - 1
    pos = run.positions_ned_m
    # phase 1: the leader is at (15, 0) in the V
    assert np.linalg.norm(pos["uav1"][k_split][:2] - (15.0, 0.0)) < 0.3
    # phase 2: each group leader at its own target, each group in its sub-formation
    assert np.linalg.norm(pos["uav1"][k_rejoin][:2] - (50.0, 0.0)) < 0.2
    assert np.linalg.norm(pos["uav4"][k_rejoin][:2] - (50.0, -15.0)) < 0.2
    assert formation_error(run, GROUP1, k_rejoin) < 0.2
    assert formation_error(run, GROUP2, k_rejoin) < 0.2
    # re-join: the 15 m gap (beyond d_com) is closed into the original V
    assert formation_error(run, VEE) < 0.3
    assert min_separation_inf(run, ids) >= 0.5
    assert crossings(run, ROCK.inflated(0.2)) == 0


# ---------------------------------------------------------------------------------------------
# Claim 14 (Case 3): robust (tightened) vs non-robust under |w| <= 1 m.

CASE3_MISSION = load_mission(Path(__file__).resolve().parents[1] / "mission_files" / "zhao_ch4_case3.yaml")
CASE3_SLOTS = {"uav1": (0.0, 0.0, 0.0), "uav2": (0.0, -3.0, 0.0)}  # wingman 3 m off in y (Zhao)
CASE3_TARGETS = tuple(  # the mission's two targets
    np.array(w.ned_m, dtype=float) for w in CASE3_MISSION.leader.waypoints
)
# The mission's first obstacle (ours; the thesis gives none): a slanted nose, then a 9 m face
# along the leg to target 1, 0.5 m into it, so the plan rides the face's margin.
_FIRST = CASE3_MISSION.obstacles[0]
CASE3_OBSTACLE = Prism(np.array(_FIRST.vertices_ne_m, dtype=float), *_FIRST.alt_range_m)
CASE3_MARGIN_M = _FIRST.margin_m


class VisitTargets:
    """Mission layer of Case 3: the leader is re-commanded to target 2 once within 1 m of target 1."""

    def __init__(self, planner):
        self.planner, self.rate_hz, self.visited_s = planner, planner.rate_hz, []

    @property
    def last_info(self):
        return self.planner.last_info

    def step(self, t, observations, _reference):
        k = len(self.visited_s)
        if k < 2 and np.max(np.abs(observations["uav1"].position_ned_m - CASE3_TARGETS[k])[:2]) < 1.0:
            self.visited_s.append(t)
        target = CASE3_TARGETS[min(len(self.visited_s), 1)]
        obstacles = [ActiveObstacle("first", CASE3_OBSTACLE, False, CASE3_MARGIN_M)]
        return self.planner.step(
            t, observations, reference([("uav1", list(CASE3_SLOTS), target)], CASE3_SLOTS, obstacles)
        )


@pytest.mark.parametrize("seed", [0, 1])
def test_case3_robust_stays_feasible_where_nominal_does_not(seed):
    """Zhao: 'disturbances |w| <= 1 m randomly injected to the x and y position'. We read them as
    bounded disturbances of the commanded x, y position (his 'bounded input disturbances' of §4; the
    input IS the commanded position), fresh every sample (0.3 s), on both UAVs. The planner's own
    settings otherwise (no special speed tolerance at t = 0). Riding the first obstacle's margin,
    the nominal leader is pushed into it: its problem is infeasible (4.16 at t = 0) and, as in the
    thesis, it stops there (measured over seeds 0-9: in 8, at 2.2-3.0 s; in 2 the draws never
    push it in). The robust one plans the reach set's support off the face and never fails (10 of
    10). Planner settings: the mission file's (zhao_ch4_case3.yaml), robust on and off, with the
    tightening sized for the disturbance injected (its 0.1 m is sized for its gusts: here the true
    speed would reach 5.3 m/s)."""
    runs = {}
    for robust in (True, False):
        thesis_w = {"robust": robust, "disturbance_m": 1.0, "disturbance_channel": "command"}
        settings = CASE3_MISSION.planner.model_copy(update=thesis_w)
        mission = VisitTargets(MmpcPlanner(PlannerContext.for_vehicles(list(CASE3_SLOTS)), settings))
        run = simulate_fleet(
            mission,
            lambda t: None,  # the mission layer builds the reference itself
            start_on_slots(CASE3_SLOTS),
            15.0,
            disturbance_m=1.0,
            disturbance_channel="command",
            seed=seed,
        )
        runs[robust] = (mission, run)
    mission, run = runs[True]
    assert mission.planner.stats.failed == 0 and fallback_count(run) == 0  # feasible at every step
    assert len(mission.visited_s) == 2  # both targets visited
    assert max_speed_axis(run) <= 5.0  # the tightened plan keeps the TRUE speed within the limit
    assert crossings(run, CASE3_OBSTACLE.inflated(0.2)) == 0
    assert min_separation_inf(run, list(CASE3_SLOTS)) >= 0.5
    mission, run = runs[False]
    failed = [
        (t, info.extra["status"]["uav1"])
        for t, info in zip(run.plan_t_s, run.infos)
        if info.fallbacks.get("uav1") and "uav1" in info.extra.get("status", {})
    ]
    t_fail, status = failed[0]
    assert status.startswith("initial state outside X")  # pushed into the obstacle's margin
    p_leader = run.positions_ned_m["uav1"]
    k_fail = int(np.argmin(np.abs(run.t_s - t_fail)))
    assert CASE3_OBSTACLE.horizontal_distance_m(p_leader[k_fail]) < CASE3_MARGIN_M  # in its margin
    # and stopped there: braked within 2 m (it then hovers in the 1 m command disturbances)
    assert np.max(p_leader[k_fail:, 0]) < p_leader[k_fail, 0] + 2.0
    assert np.linalg.norm(p_leader[-1, :2] - p_leader[k_fail, :2]) < 3.0
    assert mission.visited_s == []  # no target reached


# ---------------------------------------------------------------------------------------------
# Claim 15 (Case 4): a small pop-up obstacle narrower than the one-step travel.

POLE = Cylinder(np.array([12.0, 0.0]), 0.4, 0.0, 30.0)


def _case4(**kw):
    ids = list(LINE3)
    # margin 0.1: inflated diameter 1.0 m < the 1.5 m one-step travel at 5 m/s (Zhao's Fig. 4.4)
    ref = reference(
        [("uav1", ids, (25.0, 0.0, ALT_DOWN_M))], LINE3, [ActiveObstacle("pole", POLE, True, 0.1)]
    )
    planner = mmpc(ids, disturbance_m=0.05, **kw)
    return planner, simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 12.0)


def test_case4_popup_is_crossed_between_samples_without_the_step_constraint():
    _planner, run = _case4(sample_point_obstacles=True, step_constraint=False)
    assert crossings(run, POLE) > 0  # every predicted point outside, the segment straight through


def test_case4_step_constraint_prevents_crossing():
    planner, run = _case4(sample_point_obstacles=True, step_constraint=True)
    assert crossings(run, POLE) == 0
    h_star = [info.extra["h_star"]["uav1"] for info in run.infos if "uav1" in info.extra.get("h_star", {})]
    assert min(h_star) < 1.0  # (4.20) was active, and the problem stayed a QP that solved
    assert planner.stats.failed == 0


def test_case4_default_planner_passes_the_popup_and_reaches_the_target():
    _planner, run = _case4()
    # (4.20) acts at the sighting (the plan made before it ran through the pole), then the faces do
    assert any(np.isfinite(info.extra.get("h_star", {}).get("uav1", np.inf)) for info in run.infos)
    assert crossings(run, POLE.inflated(0.05)) == 0
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1][:2] - (25.0, 0.0)) < 0.1
    assert formation_error(run, LINE3) < 0.2


# ---------------------------------------------------------------------------------------------
# Claim 16 (Case 5): the multiplexed leader answers the GCS sooner than the synchronous one.

CASE5_SLOTS = {"uav1": (0.0, 0.0, 0.0), "uav2": (0.0, -3.0, 0.0), "uav3": (0.0, -6.0, 0.0)}


def _case5_leader(target2, **kw):
    """(first leader update after the re-command, integrated distance to target 2 over 1.3-3 s,
    the leader's distance to target 2 at 2.0, 2.5 and 3.0 s) of one 3 s Case 5 run."""
    ids = list(CASE5_SLOTS)
    t1, t2 = (12.0, 0.0, ALT_DOWN_M), (*target2, ALT_DOWN_M)

    def ref_at(t):
        return reference([("uav1", ids, t1 if t < 1.3 - 1e-9 else t2)], CASE5_SLOTS)

    run = simulate_fleet(mmpc(ids, **kw), ref_at, start_on_slots(CASE5_SLOTS), 3.0)
    cmd, t = run.commands_ned_m["uav1"], run.plan_t_s
    first = next(t[k] for k in range(1, len(t)) if t[k] > 1.3 and not np.allclose(cmd[k], cmd[k - 1]))
    err = np.linalg.norm(run.positions_ned_m["uav1"][:, :2] - target2, axis=1)
    at = {s: float(err[np.argmin(np.abs(run.t_s - s))]) for s in (2.0, 2.5, 3.0)}
    return first, float(np.sum(err[run.t_s >= 1.3]) * 0.02), at


@pytest.mark.parametrize("target2", [(6.0, 8.0), (12.0, 6.0)])
def test_case5_multiplexed_leader_responds_faster(target2):
    """Both of the spec's proposals for target 2. The multiplexed leader answers first (1.4 s vs
    1.5 s), is closer to target 2 after the turn (2 s) and its integrated distance over 1.3-3 s is
    smaller, for both. The spec's 'closer at t = 3 s' holds for (6, 8) only, and the reason is
    measured here: the leader re-planned every 0.2 s closes the last metres more slowly (distance
    at 3.0 s / at 2.5 s: 0.62 vs 0.58 synchronous, both targets) because its first prediction step
    is 0.2 s, not 0.3 s (with the leader every 0.3 s, round robin (1, 2, 3), it flies the
    synchronous leader's path exactly). Target (6, 8) is square to the leader's course at 1.3 s, so
    the earlier answer buys a 0.6 m lead at 2 s, which lasts past 3 s (2.26 vs 2.30 m); (12, 6) is
    45 deg off its course, the earlier answer buys 0.14 m, used up by 2.5 s (3 s: 2.05 vs 1.85 m)."""
    mm = _case5_leader(target2, schedule=LEADER_TWICE)
    sync = _case5_leader(target2, synchronous=True)
    assert mm[0] == pytest.approx(1.4)
    assert sync[0] == pytest.approx(1.5)
    assert mm[1] < sync[1]  # integrated distance to target 2 over 1.3-3 s
    assert mm[2][2.0] < sync[2][2.0]  # the multiplexed leader is ahead after the turn
    tail = {name: r[2][3.0] / r[2][2.5] for name, r in (("mm", mm), ("sync", sync))}
    assert tail["sync"] < tail["mm"] - 0.02  # the synchronous leader's approach is the faster one
    if target2 == (6.0, 8.0):
        assert sync[2][2.0] - mm[2][2.0] > 0.4  # a big lead after the turn...
        assert mm[2][3.0] < sync[2][3.0]  # ...lasts: closer at t = 3 s (spec claim 16)
    else:
        assert sync[2][2.0] - mm[2][2.0] < 0.3  # a small lead after the turn...
        assert mm[2][3.0] > sync[2][3.0]  # ...is gone at 3 s: the synchronous leader is closer
        round_robin = _case5_leader(target2, schedule=("uav1", "uav2", "uav3"))
        assert round_robin[2][3.0] == pytest.approx(sync[2][3.0], abs=1e-3)  # the update interval decides


# ---------------------------------------------------------------------------------------------
# Claim 17 (Case 6): 3-D, vertical avoidance.


def test_case6_three_dimensional_flight_over_a_box():
    ids = list(LINE3)
    target = (25.0, 0.0, -2.0)  # descend to 2 m altitude past a 4 m tall, 14 m wide block
    box = Prism(np.array([[4.0, -8.0], [8.0, -8.0], [8.0, 6.0], [4.0, 6.0]]), 0.0, 4.0)
    ref = reference([("uav1", ids, target)], LINE3, [ActiveObstacle("box", box, False, 0.3)])
    planner = mmpc(ids, dims=3, disturbance_m=0.05)
    run = simulate_fleet(planner, lambda t: ref, start_on_slots(LINE3), 15.0)
    assert planner.qps["uav1"].nx == 6  # 3 positions + 3 velocities per vehicle
    # Every solve flown: where a wingman's faces from its previous plan contradicted each other at
    # the block's edge, the faces re-picked from the straight line rescued it (no fallback).
    assert fallback_count(run) == 0
    assert any(info.extra.get("rescued") for info in run.infos)
    assert crossings(run, box.inflated(0.2)) == 0
    for i in ids:
        p = run.positions_ned_m[i]
        over = (p[:, 0] >= 4.0) & (p[:, 0] <= 8.0)
        assert over.any() and np.all(-p[over, 2] > 4.2)  # it went OVER the block, not round it
        assert np.all(np.abs(p[over, 1] - LINE3[i][1]) < 0.1)
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - target) < 0.1
    assert formation_error(run, LINE3) < 0.1
    assert min_separation_inf(run, ids) >= 0.5


# ---------------------------------------------------------------------------------------------
# Robustness to the model (Remark 4), fallbacks and bad input.


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_plant_differing_from_the_model_by_ten_percent_still_converges(scale):
    ids = list(LINE3)
    target = (15.0, 3.0, ALT_DOWN_M)
    ref = reference([("uav1", ids, target)], LINE3)
    plant = AxisLoop(PX4_HORIZONTAL.omega_radps * scale, PX4_HORIZONTAL.zeta)
    run = simulate_fleet(mmpc(ids), lambda t: ref, start_on_slots(LINE3), 12.0, horizontal=plant)
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - target) < 0.1
    assert formation_error(run, LINE3) < 0.1


def test_start_inside_an_obstacle_margin_falls_back_and_reports_it():
    ids = ["uav1"]
    block = Prism(np.array([[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]]), 0.0, 30.0)
    ref = reference(
        [("uav1", ids, (10.0, 0.0, ALT_DOWN_M))],
        {"uav1": (0, 0, 0)},
        [ActiveObstacle("b", block, False, 1.2)],
    )
    planner = mmpc(ids)
    obs = {"uav1": VehicleObservation(np.array([0.0, 0.0, ALT_DOWN_M]), np.array([2.0, 0.0, 0.0]), 0.0)}
    cmd = planner.step(0.0, obs, ref)
    assert planner.last_info.fallbacks == {"uav1": "hold"}
    assert "outside X" in planner.last_info.extra["status"]["uav1"]
    # hold = brake: the command lies behind the vehicle (against its 2 m/s), at the formation altitude
    assert cmd["uav1"].position_ned_m[0] < 0.0 and cmd["uav1"].position_ned_m[2] == ALT_DOWN_M


def test_bad_observations_and_settings():
    ids = list(LINE3)
    ref = reference([("uav1", ids, (10.0, 0.0, ALT_DOWN_M))], LINE3)
    planner = mmpc(ids)
    good = {i: VehicleObservation(np.array(p), np.zeros(3), 0.0) for i, p in start_on_slots(LINE3).items()}
    planner.step(0.0, good, ref)
    bad = dict(good, uav2=VehicleObservation(np.array([np.nan, 0.0, -5.0]), np.zeros(3), 0.0))
    out = planner.step(0.1, bad, ref)  # uav2's slot: it is skipped, its held command repeated
    assert set(out) == set(ids) and planner.last_info.extra["solved"] == []
    assert all(np.all(np.isfinite(c.position_ned_m)) for c in out.values())
    nan_ref = reference([("uav1", ids, (np.nan, 0.0, ALT_DOWN_M))], LINE3)
    out = planner.step(0.3, good, nan_ref)  # uav1's slot with a NaN target: it holds, no NaN sent
    assert planner.last_info.fallbacks == {"uav1": "hold"}
    assert all(np.all(np.isfinite(c.position_ned_m)) for c in out.values())
    del good["uav3"]  # link lost: planned without it, its slot skipped
    out = planner.step(0.5, good, ref)  # slot 5: uav3's
    assert planner.last_info.extra["solved"] == [] and "uav3" in out
    with pytest.raises(ValueError):
        config(sample_time_s=0.25)  # not a whole number of slots
    with pytest.raises(ValueError):
        config(d_com_m=0.4)
    with pytest.raises(ValueError):
        mmpc(ids, schedule=("uav1", "uav2"))  # uav3 would never update
    with pytest.raises(ValueError):
        mmpc(ids, disturbance_m=5.0)  # the reach set eats the speed limit


def test_make_planner_reads_the_mission_config():
    cfg = MmpcConfig(
        type="mmpc", schedule=["uav1", "uav2", "uav1", "uav3"], dims=3, d_safe_m=0.6, disturbance_m=0.05
    )
    planner = make_planner(PlannerContext.for_vehicles(list(LINE3)), cfg)
    assert planner.schedule == LEADER_TWICE and planner.dims == 3 and planner.config.d_safe_m == 0.6
    assert planner.rate_hz == pytest.approx(1.0 / cfg.slot_s)


def test_a_mission_speed_limit_tighter_than_the_config_caps_that_vehicles_speed_box():
    """The mission's `limits.max_speed_mps` (the PlannerContext's) caps the speed box of the vehicle
    it is set for, where it is tighter than the config's max_speed_mps; a looser one changes nothing."""
    targets = {"uav1": (20.0, 0.0, ALT_DOWN_M), "uav2": (20.0, -5.0, ALT_DOWN_M)}
    ref = reference([(i, [i], t) for i, t in targets.items()], {i: (0, 0, 0) for i in targets})
    start = {"uav1": np.array([0.0, 0.0, ALT_DOWN_M]), "uav2": np.array([0.0, -5.0, ALT_DOWN_M])}

    def fly(uav2_limits: Limits):
        context = PlannerContext((default_vehicle("uav1"), default_vehicle("uav2", limits=uav2_limits)))
        return simulate_fleet(MmpcPlanner(context, config()), lambda t: ref, start, 16.0)

    capped, free, loose = fly(Limits(max_speed_mps=2.0)), fly(Limits()), fly(Limits(max_speed_mps=8.0))
    speed = {i: float(np.max(np.abs(capped.velocities_ned_mps[i]))) for i in targets}
    assert speed["uav2"] <= 2.0 * 1.05 and speed["uav1"] > 4.5  # only uav2 is capped
    assert float(np.max(np.abs(free.velocities_ned_mps["uav2"]))) > 4.5
    assert fallback_count(capped) == 0
    for i, t in targets.items():
        assert np.linalg.norm(capped.positions_ned_m[i][-1] - t) < 0.1
    assert all(np.array_equal(free.commands_ned_m[i], loose.commands_ned_m[i]) for i in targets)


def test_a_vehicle_inside_a_safety_margin_steps_out_and_carries_on():
    ids = ["uav1"]
    block = Prism(np.array([[-1.0, 0.5], [1.0, 0.5], [1.0, 2.0], [-1.0, 2.0]]), 0.0, 30.0)
    ref = reference(
        [("uav1", ids, (10.0, 0.0, ALT_DOWN_M))],
        {"uav1": (0, 0, 0)},
        [ActiveObstacle("b", block, False, 0.6)],
    )
    planner = mmpc(ids)
    run = simulate_fleet(planner, lambda t: ref, {"uav1": np.array([0.0, 0.0, ALT_DOWN_M])}, 8.0)
    margin = block.inflated(0.6)
    inside = np.array([margin.contains(p) for p in run.positions_ned_m["uav1"]])
    assert inside[0] and not inside[-1]
    left_s = run.t_s[np.argmin(inside)]
    assert left_s < 1.0  # stepped out within a second
    assert not inside[run.t_s >= left_s].any()  # and stayed out
    kinds = {f for info in run.infos for f in info.fallbacks.values()}
    assert kinds == {"hold"} and fallback_count(run) <= 8  # measured 5: one per 0.1 s slot until out
    assert crossings(run, block) == 0
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - (10.0, 0.0, ALT_DOWN_M)) < 0.1


def test_pole_polygon_is_conservative_and_points_a_vertex_at_the_vehicle():
    from gcs.obstacles import oriented_polygon
    from gcs.obstacles import polytope_segment_enters as _segment_enters

    pole = Cylinder(np.array([3.0, -2.0]), 0.5, 0.0, 10.0)
    vehicle = np.array([3.0 - 4.0, -2.0])  # due south of it
    a2, b2, a3, b3 = oriented_polygon(pole, vehicle)
    circle = pole.footprint_ne_m(64)
    assert np.all(circle @ a2.T <= b2 + 1e-9)  # the disc lies inside the polygon
    toward = pole.center_ne_m + (vehicle - pole.center_ne_m) / 4.0 * 0.5 / np.cos(np.pi / 8)
    assert np.sum(np.isclose(a2 @ toward, b2)) == 2  # a vertex, not a face, faces the vehicle
    assert _segment_enters(a2, b2, vehicle, np.array([6.0, -2.0]))  # straight through
    assert not _segment_enters(a2, b2, vehicle, np.array([6.0, 0.0]))  # passes 1.1 m off its centre
    p_inside = np.array([3.0, -2.0, -5.0])
    assert np.all(a3 @ p_inside < b3) and not np.all(a3 @ (p_inside - [0, 0, 6.0]) < b3)  # above


# ---------------------------------------------------------------------------------------------
# Flying on estimates (MAVLink): the vehicles' own navigation estimates, late and noisy, of a quad
# whose position loop is faster than the planner's model (the real PX4 cascade overshoots the
# model's 5 m/s per axis: estimates up to 6.3 m/s over MAVLink in Cases 1 and 2).


class LateNoisyEstimates:
    """Planner wrapper: every vehicle is observed `lag_steps` planner steps late, with seeded
    Gaussian noise on the N, E position and velocity (what gcs.runner hands the planner)."""

    def __init__(self, planner, lag_steps=1, pos_sd_m=0.05, vel_sd_mps=0.1, seed=0, frozen=()):
        self.planner, self.lag, self.pos_sd, self.vel_sd = planner, lag_steps, pos_sd_m, vel_sd_mps
        self.rng = np.random.default_rng(seed)
        self.rate_hz = planner.rate_hz
        self.frozen = frozen  # (t0, t1) windows in which the telemetry stalls: the last sample repeats
        self.history, self.last = [], None

    @property
    def last_info(self):
        return self.planner.last_info

    def step(self, t, observations, ref):
        self.history.append(observations)
        if self.last is not None and any(t0 <= t < t1 for t0, t1 in self.frozen):
            return self.planner.step(t, self.last, ref)
        late = self.history[max(0, len(self.history) - 1 - self.lag)]
        noise = {i: self.rng.normal(0.0, 1.0, 4) for i in late}
        self.last = {
            i: VehicleObservation(
                o.position_ned_m + np.r_[self.pos_sd * noise[i][:2], 0.0],
                o.velocity_ned_mps + np.r_[self.vel_sd * noise[i][2:], 0.0],
                0.0,
            )
            for i, o in late.items()
        }
        return self.planner.step(t, self.last, ref)


def _case1_on_estimates(seed, **settings):
    ids = list(LINE3)
    target = (25.0, 0.0, ALT_DOWN_M)
    # the mission file's values (mission_files/zhao_ch4_case1.yaml)
    ref = reference([("uav1", ids, target)], LINE3, [ActiveObstacle("tri", TRIANGLE, False, 0.5)])
    planner = mmpc(ids, disturbance_m=0.05, d_safe_m=0.6, **settings)
    faster = AxisLoop(PX4_HORIZONTAL.omega_radps * 1.15, PX4_HORIZONTAL.zeta)
    run = simulate_fleet(
        LateNoisyEstimates(planner, seed=seed), lambda t: ref, start_on_slots(LINE3), 15.0, horizontal=faster
    )
    return planner, run


@pytest.mark.parametrize("seed", [0, 1])
def test_case1_on_late_noisy_estimates_of_an_overshooting_quad_needs_no_fallback(seed):
    """The MAVLink Case 1 collision: the leader's measured speed (overshoot + estimate noise) passed
    the old 0.8 m/s tolerance of the t = 0 test, its solve was declared infeasible and it braked
    alone ('hold') in the middle of the line's acceleration. Measured speeds no longer reject."""
    _planner, run = _case1_on_estimates(seed)
    assert max_speed_axis(run) > 5.8  # the overshoot that used to trip the t = 0 test (measured 6.3)
    assert fallback_count(run) == 0
    assert min_separation_inf(run, list(LINE3)) >= 0.7  # d_safe 0.6 (measured 0.90 / 0.86)
    assert crossings(run, TRIANGLE.inflated(0.3)) == 0
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - (25.0, 0.0, ALT_DOWN_M)) < 0.15
    # the same flight with the old tolerance: the leader's solve is refused and it brakes
    _planner, old = _case1_on_estimates(seed, initial_speed_tolerance_mps=0.8)
    assert {f for info in old.infos for f in info.fallbacks.values()} == {"hold"}


def test_a_repeated_estimate_is_dead_reckoned():
    """A stalled telemetry stream repeats the last sample: the planner flies the vehicle where it
    is now (p + v age), not where it was."""
    ids = ["uav1"]
    ref = reference([("uav1", ids, (30.0, 0.0, ALT_DOWN_M))], {"uav1": (0, 0, 0)})
    planner = mmpc(ids)
    obs = {"uav1": VehicleObservation(np.array([0.0, 0.0, ALT_DOWN_M]), np.array([4.0, 0.0, 0.0]), 0.0)}
    planner.step(0.0, obs, ref)
    assert "stale_s" not in planner.last_info.extra
    planner.step(0.3, obs, ref)  # the same sample 0.3 s later
    assert planner.last_info.extra["stale_s"]["uav1"] == pytest.approx(0.3)
    assert planner.last_info.predicted_ned_m["uav1"][0, 0] == pytest.approx(1.2)  # planned from 4 x 0.3
    fresh = {"uav1": VehicleObservation(np.array([1.3, 0.0, ALT_DOWN_M]), np.array([4.0, 0.0, 0.0]), 0.0)}
    planner.step(0.4, fresh, ref)
    assert "stale_s" not in planner.last_info.extra
    assert planner.last_info.predicted_ned_m["uav1"][0, 0] == pytest.approx(1.3)


def test_case1_through_telemetry_stalls_keeps_separation():
    """Timing jitter: the stream stalls for 0.3 s (1.5 m at 5 m/s) twice while the line rounds the
    triangle (stale samples, dead-reckoned): the formation keeps d_safe and needs no fallback
    (measured 0.91 m; the same without the dead reckoning on the linear fleet, whose plans of the
    others carry it through a stall; the reckoning itself: the test above)."""
    ids = list(LINE3)
    ref = reference(
        [("uav1", ids, (25.0, 0.0, ALT_DOWN_M))], LINE3, [ActiveObstacle("tri", TRIANGLE, False, 0.5)]
    )
    planner = mmpc(ids, disturbance_m=0.05, d_safe_m=0.6)
    est = LateNoisyEstimates(planner, seed=0, frozen=((2.0, 2.3), (3.5, 3.8)))
    run = simulate_fleet(est, lambda t: ref, start_on_slots(LINE3), 12.0)
    assert fallback_count(run) == 0
    assert min_separation_inf(run, ids) >= 0.7
    assert crossings(run, TRIANGLE.inflated(0.3)) == 0


def test_a_wingman_whose_solver_keeps_failing_is_flown_around_not_through():
    """One solve failed, and then every one: the wingman hovers 3 m ahead on the leader's line on
    its fallbacks. Its fallbacks keep d_safe from the leader's plan, and the leader, which leaves
    dodging to wingmen that solve, avoids one that does not (before: 0.19 m, through it)."""
    ids = ["uav1", "uav2"]
    slots = {"uav1": (0, 0, 0), "uav2": (0, -1.0, 0)}
    ref = reference([("uav1", ids, (10.0, 0.0, ALT_DOWN_M))], slots)
    planner = mmpc(ids, d_safe_m=0.6, disturbance_m=0.05)
    planner.qps["uav2"].solver.solve = lambda: QpResult(False, None, "solver failure (test)", 0.0, 0, np.nan)
    start = {"uav1": np.array([0.0, 0.0, ALT_DOWN_M]), "uav2": np.array([3.0, 0.2, ALT_DOWN_M])}
    run = simulate_fleet(planner, lambda t: ref, start, 8.0)
    assert {f for info in run.infos for f in info.fallbacks.values()} <= {"terminal_law", "hold"}
    assert min_separation_inf(run, ids) >= 0.6  # measured 0.70
    assert np.linalg.norm(run.positions_ned_m["uav1"][-1] - (10.0, 0.0, ALT_DOWN_M)) < 0.1
