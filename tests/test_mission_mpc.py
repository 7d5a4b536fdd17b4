"""Mission files for the MPC planners: vehicle leaders, obstacles, splits and re-joins, pop-ups.

Validation must refuse what cannot fly (an obstacle over a start or a target, a split that
leaves a vehicle out, a planner given the wrong leader or vehicles) with the field path, and
the timeline must give the planners the groups and obstacles of each instant.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs.mission.loader import MissionError, load_mission, parse_mission
from gcs.mission.timeline import MissionTimeline
from gcs.report import Trace, compute_metrics

BASE = {
    "name": "mmpc_split",
    "origin": {"lat_deg": 1.3, "lon_deg": 103.7, "alt_m": 10.0},
    "duration_s": 40,
    "takeoff_alt_m": 5.0,
    "vehicles": [
        {"id": "l", "type": "quad", "spawn_ned_m": [0, 0, 0]},
        {"id": "w1", "type": "quad", "spawn_ned_m": [0, 2, 0]},
        {"id": "w2", "type": "quad", "spawn_ned_m": [0, -2, 0]},
        {"id": "w3", "type": "quad", "spawn_ned_m": [0, -4, 0]},
    ],
    "formations": {
        "vee": {"slots_m": {"l": [0, 0, 0], "w1": [-1.5, 1.5, 0], "w2": [-1.5, -1.5, 0], "w3": [-3, -3, 0]}}
    },
    "leader": {"type": "vehicle", "vehicle": "l", "waypoints": [{"t_s": 0, "ned_m": [15, 0, -5]}]},
    "planner": {"type": "mmpc"},
    "obstacles": [
        {"id": "tri", "type": "prism", "vertices_ne_m": [[8, -3], [11, -3], [9.5, 1]],
         "alt_range_m": [0, 20]},
        {"id": "pole", "type": "cylinder", "center_ne_m": [30, 2], "radius_m": 0.4, "alt_range_m": [0, 20],
         "appears_s": 12.0, "sensed": True},
    ],
    "events": [
        {"type": "formation", "t_s": 0, "formation": "vee"},
        {
            "type": "split",
            "t_s": 10,
            "groups": [
                {"leader": "l", "target_ned_m": [50, 0, -5],
                 "slots_m": {"l": [0, 0, 0], "w1": [-1.5, 1.5, 0]}},
                {"leader": "w2", "target_ned_m": [50, -15, -5],
                 "slots_m": {"w2": [0, 0, 0], "w3": [-1.5, 1.5, 0]}},
            ],
        },
        {"type": "rejoin", "t_s": 30, "formation": "vee"},
    ],
}  # fmt: skip


def data():
    return copy.deepcopy(BASE)


def problems(d) -> list[str]:
    with pytest.raises(MissionError) as info:
        parse_mission(yaml.safe_dump(d, sort_keys=False))
    return info.value.problems


def has(found: list[str], path: str, *words: str) -> bool:
    return any(p.startswith(path + ": ") and all(w in p for w in words) for p in found)


def test_the_example_is_valid():
    mission = parse_mission(yaml.safe_dump(data(), sort_keys=False))
    assert mission.planner.rate_hz == pytest.approx(10.0)
    assert [o.id for o in mission.obstacles] == ["tri", "pole"]


def test_groups_split_and_rejoin_on_the_timeline():
    timeline = MissionTimeline(parse_mission(yaml.safe_dump(data(), sort_keys=False)))
    before, during, after = (timeline.reference(t) for t in (5.0, 20.0, 35.0))
    assert [(g.leader_id, g.member_ids) for g in before.groups] == [("l", ("l", "w1", "w2", "w3"))]
    assert np.allclose(before.groups[0].target_ned_m, [15, 0, -5])
    assert [(g.leader_id, g.member_ids) for g in during.groups] == [("l", ("l", "w1")), ("w2", ("w2", "w3"))]
    assert np.allclose(during.groups[1].target_ned_m, [50, -15, -5])
    assert np.allclose(during.slots_ned_m["w3"] - during.slots_ned_m["w2"], [-1.5, 1.5, 0])
    assert len(after.groups) == 1 and after.formation_name == "vee"
    # Each group leader must reach its target while its group exists.
    assert [(v, tuple(p), t0) for v, p, t0, _ in timeline.leader_targets()] == [
        ("l", (15.0, 0.0, -5.0), 0.0),
        ("l", (50.0, 0.0, -5.0), 10.0),
        ("w2", (50.0, -15.0, -5.0), 10.0),
        ("l", (15.0, 0.0, -5.0), 30.0),
    ]


def test_a_pop_up_exists_only_from_its_time():
    timeline = MissionTimeline(parse_mission(yaml.safe_dump(data(), sort_keys=False)))
    assert [o.id for o in timeline.reference(11.9).obstacles] == ["tri"]
    popped = timeline.reference(12.0).obstacles
    assert [o.id for o in popped] == ["tri", "pole"] and popped[1].sensed and popped[1].margin_m == 0.3
    assert 12.0 in timeline.change_times()


@pytest.mark.parametrize(
    "where, obstacle",
    [
        ("vehicles.1.spawn_ned_m", {"type": "cylinder", "center_ne_m": [0, 2], "radius_m": 0.5}),
        ("leader.waypoints.0.ned_m", {"type": "prism", "vertices_ne_m": [[14, -1], [16, -1], [15, 1]]}),
        # w3's slot behind the leader's target: (15, 0) + (-3, -3)
        ("leader.waypoints.0.ned_m", {"type": "cylinder", "center_ne_m": [12, -3], "radius_m": 0.2}),
        (
            "events.1.groups.1.target_ned_m",
            {"type": "cylinder", "center_ne_m": [48.5, -13.5], "radius_m": 0.2},
        ),
    ],
)
def test_an_obstacle_over_a_start_or_target_is_refused(where, obstacle):
    d = data()
    d["obstacles"].append({"id": "bad", "alt_range_m": [0, 20], **obstacle})
    found = problems(d)
    assert has(found, where, "inside obstacle 'bad'"), found


def test_the_takeoff_column_counts_as_a_start():
    d = data()
    # Hangs 2-3 m above w2's spawn: the spawn itself is clear, the climb is not.
    d["obstacles"].append({"id": "roof", "type": "cylinder", "center_ne_m": [0, -2], "radius_m": 0.5,
                           "alt_range_m": [2, 3]})  # fmt: skip
    assert has(problems(d), "vehicles.2.spawn_ned_m", "takeoff column", "'roof'")


def test_bad_obstacles_and_splits_report_every_problem():
    d = data()
    d["obstacles"][0]["vertices_ne_m"] = [[0, 0], [4, 0], [1, 1], [0, 4]]
    d["obstacles"][1]["alt_range_m"] = [5, 1]
    d["obstacles"].append(dict(d["obstacles"][1], alt_range_m=[0, 20]))
    d["events"][1]["groups"][1]["slots_m"].pop("w3")
    d["events"][1]["groups"][0]["leader"] = "w3"
    d["events"].append({"type": "rejoin", "t_s": 35, "formation": "vee"})
    found = problems(d)
    assert has(found, "obstacles.0.vertices_ne_m", "not convex")
    assert has(found, "obstacles.1.alt_range_m", "must be above the bottom")
    assert has(found, "obstacles.2.id", "duplicate obstacle id 'pole'")
    assert has(found, "events.1.groups", "w3 is in none")
    assert has(found, "events.1.groups.0.leader", "must be one of the group's slots_m")
    assert has(found, "events.3.type", "a rejoin needs an earlier split")


def test_planner_leader_and_vehicles_must_match():
    d = data()
    d["leader"] = {"type": "virtual", "waypoints": [{"t_s": 0, "ned_m": [15, 0, -5]}]}
    assert has(problems(d), "leader.type", "planner mmpc needs a vehicle leader")
    d = data()
    d["planner"] = {"type": "pair_mpc"}
    d["events"] = d["events"][:1]
    found = problems(d)
    assert has(found, "vehicles.0.type", "pair_mpc flies planes")
    assert has(found, "leader.heading", "heading commands")
    d = data()
    d["planner"] = {"type": "hold_mpc"}
    assert has(problems(d), "events.1.type", "cannot split")
    d = data()
    d["planner"] = {"type": "mmpc", "schedule": ["l", "w1", "l", "w9"]}
    found = problems(d)
    assert has(found, "planner.schedule.3", "unknown vehicle 'w9'")
    assert has(found, "planner.schedule", "never updates w2, w3")
    d["planner"] = {"type": "mmpc", "slot_s": 0.1, "sample_time_s": 0.25}
    assert has(problems(d), "planner", "whole number of slots")


def test_a_linear_virtual_leader_moves_between_waypoints():
    d = data()
    d.update(planner={"type": "hold_mpc"}, events=d["events"][:1], obstacles=[])
    d["vehicles"] = d["vehicles"][1:2]
    d["formations"] = {"f": {"slots_m": {"w1": [0, 0.7, -0.9]}}}
    d["events"] = [{"type": "formation", "t_s": 0, "formation": "f"}]
    waypoints = [{"t_s": 0, "ned_m": [0, 0, -1]}, {"t_s": 10, "ned_m": [2, 0, -1]}]
    d["leader"] = {"type": "virtual", "motion": "linear", "waypoints": waypoints}
    timeline = MissionTimeline(parse_mission(yaml.safe_dump(d, sort_keys=False)))
    ref = timeline.reference(5.0)
    assert np.allclose(ref.leader_position_ned_m, [1, 0, -1])
    assert np.allclose(ref.leader_velocity_ned_mps, [0.2, 0, 0])
    assert np.allclose(
        timeline.targets_ned_m(5.0)["w1"], [1, 0.7, -1.9]
    )  # slot_of omitted: offset from the leader
    assert np.allclose(timeline.reference(20.0).leader_velocity_ned_mps, 0)
    assert timeline.steady_windows(1.0) == [(11.0, 40.0, "f")]


def test_report_counts_fallbacks_obstacle_hits_and_only_same_group_pairs():
    d = data()
    d["criteria"] = {"steady_state_settle_s": 5.0}
    mission = parse_mission(yaml.safe_dump(d, sort_keys=False))
    ids = mission.vehicle_ids
    trace = Trace(ids)
    timeline = MissionTimeline(mission)
    for k in range(401):
        t = k * 0.1
        # The leader flies north at 1.5 m/s along e = -1, straight through the triangle; w1 sits
        # in its slot; w2 and w3 keep their vee slots but 6 m further south, always.
        ref = timeline.reference(t)
        lead = np.array([min(1.5 * t, 50.0), -1.0, -5.0])
        slots = ref.slots_ned_m
        pos = {
            "l": lead,
            "w1": lead + slots["w1"] - slots["l"] if len(ref.groups) == 1 else lead + [-1.5, 1.5, 0],
        }
        south = lead + np.array([0.0, -6.0, 0.0])
        pos["w2"] = south + np.array([-1.5, -1.5, 0.0])
        pos["w3"] = south + np.array([-3.0, -3.0, 0.0])
        trace.add(t, np.stack([pos[v] for v in ids]), np.zeros((4, 3)))
        trace.solve_ms.append(0.5)
    trace.count_fallbacks({"w1": "previous_plan", "w2": "hold"})
    trace.count_fallbacks({"w1": "previous_plan"})
    m = compute_metrics(trace, mission)
    expected = {"previous_plan": 2, "terminal_law": 0, "hold": 1, "reach_failed": 0, "total": 3}
    assert m["planner_fallbacks"] == expected
    assert m["obstacle_violations"] > 0 and "l:tri" in m["obstacle_violations_by_vehicle"]
    assert m["criteria"]["no_obstacle_violations"]["held"] is False
    # w2 and w3 sit 6 m south of where the whole vee wants them: that counts while the fleet is
    # one group (settled: 5-10 s and 35-40 s), not while split (w3 is in its slot behind w2 then).
    assert m["slot_error_max_m"] == pytest.approx(6.0, abs=1e-6)
    assert 3.0 < m["slot_error_rms_m"] < 6.0


def test_shipped_mpc_missions_validate():
    root = Path(__file__).resolve().parents[1] / "mission_files"
    for path in sorted(root.glob("zhao_*.yaml")):
        load_mission(path)  # raises with every problem if not
