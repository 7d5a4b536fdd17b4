"""The in-process batch simulator: the same planner and vehicle models, no sockets."""

import pytest
import yaml

from gcs.mission.loader import load_mission, parse_mission
from gcs.sim.batch import simulate


@pytest.fixture(scope="module")
def clean_run():
    return simulate(load_mission("mission_files/liao2014_reconfiguration.yaml"))


def test_batch_flight_of_the_liao_mission_meets_its_criteria(clean_run):
    _, m = clean_run
    assert m["shapes_reached"] == ["alongside", "extended_triangle", "tandem", "triangle"]
    assert m["steady_distance_error_max_m"] < 0.5
    assert m["min_separation_m"] >= 3.5
    assert m["waypoint_miss_max_m"] < 1.0
    assert all(c["held"] for c in m["criteria"].values()), m["criteria"]


def test_uav2_sits_on_the_virtual_leader_when_the_reference_is_steady(clean_run):
    trace, _ = clean_run
    # At t = 304.9 s the leader has been parked at waypoint 5 for 105 s
    # (docs/methods/liao2014_potential_field.md §6, item 4).
    k = min(range(len(trace.t_s)), key=lambda i: abs(trace.t_s[i] - 304.9))
    uav2 = trace.truth_ned_m[k][1]
    assert uav2 == pytest.approx([-26.3810, 0.5227, -5.0], abs=0.05)


def test_a_fleet_of_mixed_controllers_and_airframes_flies_the_liao_mission():
    """Each vehicle's mission `controller:` and `airframe:` fly it: rfl on Chen's leader frame,
    nn_adaptive on the Hummingbird, smc on Chen's follower frame, through the whole mission."""
    data = yaml.safe_load(open("mission_files/liao2014_reconfiguration.yaml", encoding="utf-8"))
    choices = [("rfl", "chen2023_leader"), ("nn_adaptive", "hummingbird"), ("smc", "chen2023_follower")]
    for vehicle, (controller, airframe) in zip(data["vehicles"], choices):
        vehicle["controller"], vehicle["airframe"] = controller, airframe
    _, m = simulate(parse_mission(yaml.safe_dump(data), "mission_files/mixed.yaml"))
    assert m["shapes_reached"] == ["alongside", "extended_triangle", "tandem", "triangle"]
    assert m["steady_distance_error_max_m"] < 0.5
    assert m["min_separation_m"] >= 3.5
    assert m["waypoint_miss_max_m"] < 1.0
    assert all(c["held"] for c in m["criteria"].values()), m["criteria"]
