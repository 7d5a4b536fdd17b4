"""The in-process batch simulator: the same planner and vehicle models, no sockets."""

import pytest

from gcs.batch_sim import simulate
from gcs.mission.loader import load_mission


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
