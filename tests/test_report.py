"""Metrics of a run, on hand-made traces whose answers are known."""

import json
import math

import numpy as np
import pytest

from gcs.mission.loader import load_mission
from gcs.mission.timeline import MissionTimeline
from gcs.report import (
    Trace,
    _point_to_polyline_m,
    _segment_min_distance,
    compute_metrics,
    timing_metrics,
    write_report,
)

MISSION = load_mission("mission_files/liao2014_reconfiguration.yaml")


def perfect_trace(mission, dt=0.5, offsets=None) -> Trace:
    """Every vehicle exactly on its target (plus optional per-vehicle offsets) at every sample."""
    timeline = MissionTimeline(mission)
    trace = Trace(mission.vehicle_ids)
    for t in np.arange(0.0, mission.duration_s + 1e-9, dt):
        targets = timeline.targets_ned_m(t)
        pos = np.stack([targets[v] for v in mission.vehicle_ids])
        if offsets is not None:
            pos = pos + offsets
        trace.add(t, pos, np.zeros_like(pos))
        trace.solve_ms.append(0.1)
    return trace


def test_a_perfect_flight_meets_every_criterion():
    m = compute_metrics(perfect_trace(MISSION), MISSION)
    assert m["steady_distance_error_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert m["shapes_reached"] == ["alongside", "extended_triangle", "tandem", "triangle"]
    assert m["waypoint_miss_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert all(c["held"] for c in m["criteria"].values())
    assert timing_metrics(perfect_trace(MISSION))["planner_solve_ms"]["median"] == pytest.approx(0.1)
    assert "planner_solve_ms" not in m  # what the machine measured is not an outcome of the mission


def test_shape_errors_are_measured_per_pair():
    offsets = np.zeros((3, 3))
    offsets[2] = [0.0, 0.0, -0.8]  # uav3 flies 0.8 m high: a vertical, not horizontal, error
    m = compute_metrics(perfect_trace(MISSION, offsets=offsets), MISSION)
    assert m["steady_vertical_distance_error_max_m"] == pytest.approx(0.8, abs=1e-9)
    assert m["steady_horizontal_distance_error_max_m"] == pytest.approx(0.0, abs=1e-9)
    # The 3-D distance barely changes (10 m apart, 0.8 m higher: +0.032 m), which is why the
    # flight-test criteria split horizontal and vertical errors.
    assert m["steady_distance_error_max_m"] == pytest.approx(10.032 - 10.0, abs=2e-3)


def test_closest_approach_between_samples_is_not_missed():
    # Two vehicles cross: 10 m apart at both samples, 0.2 m apart in between.
    r0 = np.array([[-5.0, 0.2, 0.0]])
    r1 = np.array([[5.0, 0.2, 0.0]])
    assert _segment_min_distance(r0, r1)[0] == pytest.approx(0.2)
    assert _segment_min_distance(r0, r0)[0] == pytest.approx(math.hypot(5.0, 0.2))


def test_polyline_distance():
    path = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [10.0, 10.0, 0.0]])
    assert _point_to_polyline_m(np.array([5.0, 3.0, 0.0]), path) == pytest.approx(3.0)
    assert _point_to_polyline_m(np.array([12.0, 5.0, 0.0]), path) == pytest.approx(2.0)
    assert _point_to_polyline_m(np.array([-3.0, -4.0, 0.0]), path) == pytest.approx(5.0)


def test_a_collision_fails_the_run():
    trace = perfect_trace(MISSION)
    for k, t in enumerate(trace.t_s):
        if 50.0 <= t <= 51.0:
            trace.truth_ned_m[k][2] = trace.truth_ned_m[k][0] + [0.1, 0.0, 0.0]
    m = compute_metrics(trace, MISSION)
    assert m["collisions"] == 1 and m["min_separation_m"] < 0.2
    assert not m["criteria"]["no_collisions"]["held"] and not m["criteria"]["min_separation_m"]["held"]


def test_report_is_strict_json(tmp_path):
    path = tmp_path / "r.json"
    write_report(str(path), {"a": math.inf, "b": [math.nan, 1.0], "c": np.float64(2.5)})
    text = path.read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": 2.5}
