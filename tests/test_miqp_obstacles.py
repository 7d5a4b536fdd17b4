"""`obstacle_method: miqp` (Zhao 2012 §4.5's face binaries, gcs/planners/miqp.py): it finds the
way round a block met head-on where the convexified faces stop the vehicle, a search stopped
by its limit flies the convexified plan and is counted in the report, and the mission checks
the new fields. Method note: docs/methods/zhao2012_mpc_ch1-4.md "Exact mixed-integer obstacles".
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs.mission.loader import MissionError, parse_mission
from gcs.sim.batch import simulate

# One quad flies at a 4 m deep block straight ahead (its centre line 1 m off the block's, so the
# shorter way round is -E); the target is 10 m behind it. Full quad physics (gcs/sim/batch.py).
HEAD_ON = """
name: miqp_head_on
seed: 1
origin: {lat_deg: 1.3483, lon_deg: 103.6831, alt_m: 20.0}
duration_s: 12
takeoff_alt_m: 5.0
vehicles:
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}
formations:
  solo: {slots_m: {uav1: [0.0, 0.0, 0.0]}}
leader:
  type: vehicle
  vehicle: uav1
  waypoints:
    - {t_s: 0, ned_m: [15.0, 0.0, -5.0]}
planner:
  type: mmpc
  obstacle_method: METHOD
  EXTRA
obstacles:
  - {id: block, type: prism, vertices_ne_m: [[4.0, -1.0], [6.0, -1.0], [6.0, 3.0], [4.0, 3.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.5}
events:
  - {type: formation, t_s: 0, formation: solo}
"""
TARGET = np.array([15.0, 0.0, -5.0])


# Project choice: a small disturbance bound (0.02 m) leaves the 3-step plan room to reach the side
# face; with the missions' 0.05 m (or at 2-3 m/s) no 3-step plan gets round, and the exact MIQP
# stops in front too (measured): the short horizon's local minimum, not the face choice.
PLANNER = "disturbance_m: 0.02"


def fly(method: str, extra: str = ""):
    mission = parse_mission(HEAD_ON.replace("METHOD", method).replace("EXTRA", PLANNER + extra))
    trace, metrics = simulate(mission)
    final = np.asarray(trace.truth_ned_m[-1][0])
    return float(np.linalg.norm(final - TARGET)), metrics


def test_miqp_goes_round_a_block_the_convexified_faces_stop_in_front_of():
    convex_miss, convex = fly("convexified")
    miqp_miss, miqp = fly("miqp")
    # convexified: the only face the vehicle is outside of is the front one, for every segment;
    # it brakes against it (and the real quad, overshooting into the margin, holds: fallbacks)
    assert convex_miss > 10.0
    assert miqp_miss < 0.5
    assert miqp["obstacle_clearance_min_m"] > 0.0  # never inside the block
    assert miqp["planner_counters"].get("miqp_improved", 0) >= 1
    assert miqp["planner_fallbacks"]["total"] < convex["planner_fallbacks"]["total"] / 5


def test_a_stopped_search_flies_the_convexified_plan_and_is_counted():
    # one relaxation per solve: the tree is never searched, every solve that meets the block
    # stops at its limit, flies the convexified plan (today's method, with today's fallbacks when
    # that fails too) and is counted in the report's planner counters.
    miss, metrics = fly("miqp", "\n  miqp_max_nodes: 1")
    convex_miss, convex = fly("convexified")
    counters = metrics["planner_counters"]
    assert counters.get("miqp_timeouts", 0) > 0
    assert counters.get("miqp_improved", 0) == 0
    assert miss == convex_miss  # the convexified flight, exactly (lockstep: deterministic)
    assert metrics["planner_fallbacks"] == convex["planner_fallbacks"]


@pytest.mark.parametrize(
    ("planner_text", "field", "words"),
    [
        ("obstacle_method: milp", "planner.obstacle_method", "'convexified' or 'miqp'"),
        ("{obstacle_method: miqp, sample_point_obstacles: true}", "planner", "choose one"),
        ("miqp_max_nodes: 0", "planner.miqp_max_nodes", "greater than or equal to 1"),
        ("miqp_time_limit_s: -1", "planner.miqp_time_limit_s", "greater than 0"),
    ],
)
def test_mission_validation_names_a_bad_obstacle_method_field(planner_text, field, words):
    text = HEAD_ON.replace("obstacle_method: METHOD\n  EXTRA", planner_text.strip("{}").replace(", ", "\n  "))
    with pytest.raises(MissionError) as info:
        parse_mission(text)
    problems = "\n".join(info.value.problems)
    assert field in problems and words in problems, problems


def test_real_time_flights_stop_the_search_on_wall_time_and_count_it():
    # Racing the clock (context.real_time), a search over its wall-time limit flies the best plan
    # found so far (the convexified one here: the limit is below one relaxation) and is counted.
    from dataclasses import replace

    from gcs.obstacles import Prism
    from gcs.planners.base import ActiveObstacle, FormationReference, Group, PlannerContext
    from gcs.planners.mmpc.config import MmpcConfig
    from gcs.planners.mmpc.planner import MmpcPlanner
    from gcs.sim.linear_fleet import simulate_fleet

    block = Prism(np.array([[4.0, -1.0], [6.0, -1.0], [6.0, 3.0], [4.0, 3.0]]), 0.0, 30.0)
    ref = FormationReference(
        leader_position_ned_m=TARGET,
        leader_yaw_rad=0.0,
        slots_ned_m={"uav1": np.zeros(3)},
        leader_slot_ned_m=np.zeros(3),
        groups=(Group("uav1", ("uav1",), TARGET),),
        obstacles=(ActiveObstacle("block", block, False, 0.3),),
    )

    def final_miss(real_time: bool, limit_s: float) -> tuple[float, dict]:
        ctx = replace(PlannerContext.for_vehicles(["uav1"]), real_time=real_time)
        planner = MmpcPlanner(ctx, MmpcConfig(type="mmpc", obstacle_method="miqp", miqp_time_limit_s=limit_s))
        run = simulate_fleet(planner, lambda t: ref, {"uav1": np.array([0.0, 0.0, -5.0])}, 6.0)
        counters: dict = {}
        for info in run.infos:
            for k, v in info.extra.get("_counters", {}).items():
                counters[k] = counters.get(k, 0) + v
        return float(np.linalg.norm(run.positions_ned_m["uav1"][-1] - TARGET)), counters

    miss_rt, counters_rt = final_miss(True, 1e-9)
    miss_lockstep, counters_lockstep = final_miss(False, 1e-9)  # lockstep: no wall-time limit
    assert counters_rt.get("miqp_timeouts", 0) > 0 and counters_rt.get("miqp_improved", 0) == 0
    assert miss_rt > 10.0  # stopped in front of the block, as the convexified plan does
    assert counters_lockstep.get("miqp_timeouts", 0) == 0 and miss_lockstep < 0.5


def test_central_mpc_refuses_miqp_with_a_clear_message():
    from pydantic import ValidationError

    from gcs.planners.central_mpc.config import CentralMpcConfig

    with pytest.raises(ValidationError, match="not implemented for central_mpc"):
        CentralMpcConfig(type="central_mpc", obstacle_method="miqp")
