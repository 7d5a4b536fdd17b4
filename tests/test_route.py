"""The route trajectory (gcs/mission/route.py) and a formation measured in its leader's course frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from gcs.mission.route import RouteArc, RouteLine, RouteTrajectory
from gcs.mission.schema import Mission
from gcs.report import Trace, compute_metrics

ZHU = {
    "type": "route",
    "speed_mps": 39.0,
    "waypoints_ned_m": [[0, 0, -100], [9600, 6400, -500], [0, 6400, -400], [987.72, 156.25, -100]],
    "turn_radius_m": 500.0,
    "circle": {"center_ned_m": [0, 0, -100], "radius_m": 1000.0, "clockwise": False},
}


def route(**changes) -> RouteTrajectory:
    return RouteTrajectory.model_validate(ZHU | changes)


def test_the_legs_are_joined_by_tangent_arcs_and_end_on_the_circle():
    segs = route().segments
    assert [type(s) for s in segs] == [RouteLine, RouteArc, RouteLine, RouteArc, RouteLine, RouteArc]
    assert [s.turn for s in segs if isinstance(s, RouteArc)] == [1.0, 1.0, -1.0]  # right, right, CCW circle
    assert math.isinf(segs[-1].sweep_rad) and segs[-1].radius_m == 1000.0
    for a, b in zip(segs[:-1], segs[1:], strict=True):  # continuous in position and direction
        end_p, end_t = a.at(a.length_m)
        start_p, start_t = b.at(0.0)
        assert end_p == pytest.approx(start_p, abs=0.01)  # (the last waypoint is 2.4 mm off the circle)
        assert end_t[:2] / np.linalg.norm(end_t[:2]) == pytest.approx(
            start_t[:2] / np.linalg.norm(start_t[:2]), abs=1e-6
        )
    # The arc at B turns 146.3 deg (from 33.7 deg to 180 deg) on 500 m; it starts 1635 m before B.
    assert segs[1].sweep_rad == pytest.approx(math.radians(146.31), abs=1e-3)
    assert np.linalg.norm(np.array(segs[0].end_ne) - [9600, 6400]) == pytest.approx(
        500 * math.tan(math.radians(73.155)), rel=1e-3
    )


def test_the_timetable_runs_at_its_speed_along_the_path():
    r = route()
    times = np.arange(0.0, 1000.0, 0.5)
    pos = np.array([r.position_ned_m(t) for t in times])
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert steps.max() == pytest.approx(39.0 * 0.5, rel=1e-3) and steps.min() > 39.0 * 0.5 * 0.999  # no jump
    for t in (10.0, 300.0, 700.0, 900.0):
        assert np.linalg.norm(r.velocity_ned_mps(t)) == pytest.approx(39.0)
    on_circle = np.array([r.position_ned_m(t) for t in (700.0, 800.0, 900.0)])
    assert np.linalg.norm(on_circle[:, :2], axis=1) == pytest.approx([1000.0] * 3)
    acc = r.acceleration_ned_mps2(800.0)
    assert (
        np.linalg.norm(acc) == pytest.approx(39.0**2 / 1000.0) and acc @ r.position_ned_m(800.0) < 0
    )  # inward
    assert (r.position_ned_m(0.0) == [0, 0, -100]).all()
    sharp = route(turn_radius_m=0.0).segments  # sharp corners: one line per leg
    assert [type(s) for s in sharp] == [RouteLine, RouteLine, RouteLine, RouteArc]
    ends = RouteTrajectory.model_validate(ZHU | {"circle": None})
    assert (
        ends.velocity_ned_mps(5000.0) == pytest.approx([0, 0, 0]) and ends.position_ned_m(5000.0)[0] == 987.72
    )


@pytest.mark.parametrize(
    "change, message",
    [
        ({"waypoints_ned_m": [[0, 0, -100], [0.5, 0, -100], [987.72, 156.25, -100]]}, "no leg between them"),
        ({"waypoints_ned_m": [[0, 0, -100], [2000, 0, -100]]}, "the last waypoint must lie on the circle"),
        ({"waypoints_ned_m": [[5000, 0, -100], [987.72, 156.25, -120]]}, "off the circle's altitude"),
        ({"turn_radius_m": -1.0}, r"must be within \[0, "),
    ],
)
def test_a_route_that_cannot_be_flown_is_refused(change, message):
    with pytest.raises(ValidationError, match=message):
        route(**change)


def _east_mission(frame: str) -> Mission:
    return Mission.model_validate({
        "name": "east", "origin": {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 400.0}, "duration_s": 10.0,
        "vehicles": [{"id": "a", "type": "plane", "spawn_ned_m": [0, 0, 0]},
                     {"id": "b", "type": "plane", "spawn_ned_m": [0, -10, 0]}],
        "formations": {"f": {"slots_m": {"a": [0, 0, 0], "b": [-10, 0, 0]}}},  # b 10 m behind a
        "leader": {"type": "vehicle", "vehicle": "a", "formation_frame": frame,
                   "trajectory": {"type": "route", "speed_mps": 20.0,
                                  "waypoints_ned_m": [[0, 0, -50], [0, 5000, -50]]}},
        "planner": {"type": "consensus"},
        "events": [{"type": "formation", "t_s": 0, "formation": "f"}],
        "criteria": {"steady_state_settle_s": 1.0},
    })  # fmt: skip


def test_a_course_frame_measures_the_slots_in_the_course_the_leader_flew():
    # Both fly east (course 90 deg), b 10 m behind a: in formation in a's course frame.
    trace = Trace(["a", "b"])
    for k in range(101):
        t = 0.1 * k
        a = np.array([0.0, 20.0 * t, -50.0])
        trace.add(t, np.stack([a, a - [0, 10, 0]]), np.array([[0, 20.0, 0], [0, 20.0, 0]]))
    course = compute_metrics(trace, _east_mission("course"))
    heading = compute_metrics(trace, _east_mission("heading"))  # no heading commands: yaw 0, slots north
    assert course["slot_error_max_m"] == pytest.approx(0.0, abs=1e-9)
    assert heading["slot_error_max_m"] == pytest.approx(math.hypot(10, 10))
    assert course["pair_distance_settle_s"] == heading["pair_distance_settle_s"] == 0.0  # distances: no frame
