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


def decaying_offset_trace(mission, amplitude_m=3.0, tau_s=2.0) -> Trace:
    """A perfect flight but uav3 starts amplitude_m north of its slot, the error decaying as
    exp(-t / tau_s), and flies at 1 + its index m/s."""
    trace = perfect_trace(mission)
    for k, t in enumerate(trace.t_s):
        trace.truth_ned_m[k][2] = trace.truth_ned_m[k][2] + [amplitude_m * math.exp(-t / tau_s), 0.0, 0.0]
        trace.truth_velocity_ned_mps[k] = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    return trace


def test_settling_times_and_speeds_are_measured():
    m = compute_metrics(decaying_offset_trace(MISSION), MISSION)
    # Its slot error 3 exp(-t/2) is first <= 0.5 m (the default: its slot is ~10 m from the
    # leader's, 2 % of it is 0.2 m) at t = 2 ln 6 = 3.58 s: the next 0.5 s sample, 4.0 s.
    assert m["formation_error_settle_s"] == pytest.approx(4.0)
    # A pair distance error is at most the offset, so its distances settle no later.
    assert 0.0 < m["pair_distance_settle_s"] <= 4.0
    assert m["max_speed_mps"] == {"uav1": 1.0, "uav2": 2.0, "uav3": 3.0}
    assert m["max_speed_fleet_mps"] == 3.0


def test_settling_criteria_use_the_missions_tolerance():
    mission = MISSION.model_copy(
        update={
            "criteria": MISSION.criteria.model_copy(
                update={
                    "formation_error_tolerance_m": 1.5,  # 3 exp(-t/2) <= 1.5 from t = 1.39 s: 1.5 s
                    "formation_error_settle_max_s": 1.0,
                    "max_speed_max_mps": 2.5,
                }
            )
        }
    )
    m = compute_metrics(decaying_offset_trace(mission), mission)
    assert m["formation_error_settle_s"] == pytest.approx(1.5)
    assert not m["criteria"]["formation_error_settle_max_s"]["held"]
    assert not m["criteria"]["max_speed_max_mps"]["held"]


def test_a_run_that_never_settles_has_no_settling_time():
    m = compute_metrics(decaying_offset_trace(MISSION, tau_s=1e9), MISSION)
    assert math.isnan(m["formation_error_settle_s"])
