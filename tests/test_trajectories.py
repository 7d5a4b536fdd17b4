"""The leaders' closed-form paths: positions, and derivatives that match them numerically."""

import math

import numpy as np
import pytest

from gcs.mission.loader import MissionError, parse_mission
from gcs.mission.timeline import MissionTimeline
from gcs.mission.trajectories import CircleTrajectory, EightTrajectory, LineTrajectory

SHAPES = [
    LineTrajectory(type="line", start_ned_m=(1, 2, -30), constant_velocity_ned_mps=(15, 0, -1)),
    CircleTrajectory(
        type="circle", center_ned_m=(0, 0, -2), radius_m=3, angular_rate_radps=1, climb_rate_mps=0.5
    ),
    CircleTrajectory(
        type="circle", center_ned_m=(0, 0, -50), radius_m=60, radius_rate_mps=8, angular_rate_radps=0.2
    ),
    EightTrajectory(type="eight", center_ned_m=(0, 0, -50), half_length_m=200, period_s=60, axis_yaw_rad=0.5),
]


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: s.type)
def test_derivatives_match_the_path(shape):
    h = 1e-4
    for t in (0.0, 3.3, 11.7):
        v = (shape.position_ned_m(t + h) - shape.position_ned_m(t - h)) / (2 * h)
        a = (shape.velocity_ned_mps(t + h) - shape.velocity_ned_mps(t - h)) / (2 * h)
        assert np.allclose(shape.velocity_ned_mps(t), v, atol=1e-5)
        assert np.allclose(shape.acceleration_ned_mps2(t), a, atol=1e-4)


def test_chen_helix():
    # Chen & Deng 2023: x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t (up): 3.04 m/s along it.
    helix = SHAPES[1]
    t = 2.0
    assert np.allclose(helix.position_ned_m(t), [3 * math.cos(t), 3 * math.sin(t), -2.0 - 0.5 * t])
    assert np.linalg.norm(helix.velocity_ned_mps(t)) == pytest.approx(math.sqrt(9 + 0.25))


def test_a_spirals_speed_grows_with_its_radius():
    spiral = SHAPES[2]  # omega R: 12 m/s at t = 0, 20 m/s at t = 5 s, 44 m/s at t = 20 s
    assert np.linalg.norm(spiral.velocity_ned_mps(0.0)) == pytest.approx(math.hypot(12.0, 8.0))
    assert np.linalg.norm(spiral.velocity_ned_mps(20.0)) > 40.0


MISSION = """
name: t
origin: {{lat_deg: 47.0, lon_deg: 8.0, alt_m: 400.0}}
duration_s: 20
takeoff_alt_m: 5
vehicles:
  - {{id: a, type: quad, spawn_ned_m: [0, 0, 0]}}
  - {{id: b, type: quad, spawn_ned_m: [-3, 0, 0]}}
formations: {{pair: {{slots_m: {{a: [0, 0, 0], b: [-3, 0, 0]}}}}}}
leader:
{leader}
planner: {{type: potential_field}}
events: [{{type: formation, t_s: 0, formation: pair}}]
"""


def test_a_virtual_leader_on_a_trajectory_moves_along_it():
    text = MISSION.format(
        leader="  {type: virtual, slot_of: a, trajectory: "
        "{type: line, start_ned_m: [0, 0, -5], constant_velocity_ned_mps: [2, 0, 0]}}"
    )
    timeline = MissionTimeline(parse_mission(text))
    ref = timeline.reference(3.0)
    assert np.allclose(ref.leader_position_ned_m, [6.0, 0.0, -5.0])
    assert np.allclose(ref.leader_velocity_ned_mps, [2.0, 0.0, 0.0])
    assert timeline.steady_windows(1.0) == []  # it never stops
    assert timeline.leader_path_ned_m().shape[1] == 3


def test_a_leader_with_both_waypoints_and_a_trajectory_is_refused():
    text = MISSION.format(
        leader="  {type: virtual, waypoints: [{t_s: 0, ned_m: [0, 0, -5]}], "
        "trajectory: {type: line, start_ned_m: [0, 0, -5], constant_velocity_ned_mps: [2, 0, 0]}}"
    )
    with pytest.raises(MissionError, match="exactly one"):
        parse_mission(text)
    with pytest.raises(MissionError, match="trajectory"):
        parse_mission(MISSION.format(leader="  {type: virtual, trajectory: {type: spiral}}"))


def test_a_leader_ahead_of_its_timetable_is_still_on_its_path():
    from gcs.report import Trace, compute_metrics

    text = MISSION.format(
        leader="  {type: virtual, slot_of: a, trajectory: "
        "{type: line, start_ned_m: [0, 0, -5], constant_velocity_ned_mps: [2, 0, 0]}}"
    )
    mission = parse_mission(text)
    trace = Trace(mission.vehicle_ids)
    for t in np.arange(0.0, 20.01, 0.5):
        a = np.array([2.0 * (t + 5.0), 0.3, -5.0])  # 10 m ahead of the timetable, 0.3 m aside
        trace.add(t, np.stack([a, a + [-3.0, 0.0, 0.0]]), np.zeros((2, 3)))
    m = compute_metrics(trace, mission)
    assert m["leader_tracking_error_m"]["max"] == pytest.approx(math.hypot(10.0, 0.3))
    assert m["leader_path_deviation_max_m"] == pytest.approx(0.3, abs=1e-6)
