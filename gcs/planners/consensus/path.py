"""The predefined flight path as the guidance reads it: where a point is on a line, arc or circle.

Method note: docs/methods/zhu2017_consensus.md sections 2 and 7 (implementation notes). The
path is the mission's route (gcs/mission/route.py: lines, the turn arcs Zhu treats "as part of a
circle", the final circle). A plane flies its own offset path: the formation's path shifted by
its slot's lateral offset y (right positive) and down offset; on an arc or the circle its radius
is R_i = R - lambda y (lambda = +1 for a right turn, -1 for a left one: the outer plane flies the
larger circle). `locate` gives what the guidance laws (13)-(17) need at a point: the path's
course and climb angle, the cross-track error Delta d (positive right of the path, the paper's
sign) and its rate, the offset path's altitude, the signed curvature lambda / R of the
formation's path, and whether the point is past the piece's end. Pure geometry, no state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.mission.route import RouteArc, RouteLine, RouteSegment
from vehicles.frames import wrap_angle_rad


@dataclass(frozen=True, slots=True)
class PathPoint:
    """The path seen from one point (module docstring)."""

    course_rad: float
    climb_angle_rad: float
    curvature_per_m: float  # lambda / R of the formation's path (0 on a line)
    cross_track_m: float  # Delta d of the offset path, > 0 right of it
    cross_track_rate_mps: float
    altitude_m: float  # of the offset path here
    done: bool  # past the piece's end


def locate(seg: RouteSegment, p, v, lateral_m: float = 0.0, down_m: float = 0.0) -> PathPoint:
    """The piece `seg` seen from position p (NED) moving at v, for the offset path (lateral_m, down_m)."""
    if isinstance(seg, RouteLine):
        return _on_line(seg, p, v, lateral_m, down_m)
    return _on_arc(seg, p, v, lateral_m, down_m)


def _on_line(seg: RouteLine, p, v, lateral_m: float, down_m: float) -> PathPoint:
    (n0, e0), (n1, e1) = seg.start_ne, seg.end_ne
    length = seg.horizontal_m
    un, ue = (n1 - n0) / length, (e1 - e0) / length
    rn, re = p[0] - n0, p[1] - e0
    along = rn * un + re * ue
    cross = -rn * ue + re * un  # right of the line
    rise = seg.alt_end_m - seg.alt_start_m
    return PathPoint(
        course_rad=math.atan2(ue, un),
        climb_angle_rad=math.atan2(rise, length),
        curvature_per_m=0.0,
        cross_track_m=cross - lateral_m,
        cross_track_rate_mps=-v[0] * ue + v[1] * un,
        altitude_m=seg.alt_start_m + rise * min(max(along / length, 0.0), 1.0) - down_m,
        done=along >= length,
    )


def _on_arc(seg: RouteArc, p, v, lateral_m: float, down_m: float) -> PathPoint:
    cn, ce = seg.center_ne
    rn, re = p[0] - cn, p[1] - ce
    r = max(math.hypot(rn, re), 1e-6)
    angle = math.atan2(re, rn)
    lam = seg.turn
    swept = lam * wrap_angle_rad(angle - seg.start_angle_rad)
    if math.isinf(seg.sweep_rad):
        alt, climb, done = seg.alt_start_m, 0.0, False
    else:
        rise = seg.alt_end_m - seg.alt_start_m
        alt = seg.alt_start_m + rise * min(max(swept / seg.sweep_rad, 0.0), 1.0)
        climb = math.atan2(rise, seg.radius_m * seg.sweep_rad)
        done = swept >= seg.sweep_rad
    radius_i = seg.radius_m - lam * lateral_m
    return PathPoint(
        course_rad=wrap_angle_rad(angle + lam * 0.5 * math.pi),
        climb_angle_rad=climb,
        curvature_per_m=lam / seg.radius_m,
        cross_track_m=-lam * (r - radius_i),
        cross_track_rate_mps=-lam * (v[0] * rn + v[1] * re) / r,
        altitude_m=alt - down_m,
        done=done,
    )
