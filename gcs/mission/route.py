"""A predefined flight path: straight legs through waypoints, turn arcs, then a circle (`trajectory: route`).

Zhu 2017 (docs/methods/zhu2017_consensus.md section 5) flies its formation along waypoints
A -> B -> C, then round a circle about A, and treats a turn "as part of a circle" (section
3.2.2). The route is both a leader trajectory (flown at constant `speed_mps` along the path from
the first waypoint at t = 0, like every gcs.mission.trajectories shape: what the dashboard draws
and the report's leader tracking compares with) and a geometry that path-following planners read
directly (`segments`): they follow the path, not its timetable.

Geometry: each corner becomes an arc of `turn_radius_m` tangent to both legs (shrunk so that it
takes at most half of either leg; 0: sharp corners), the altitude changing linearly along each
piece (the legs' own slopes; on an arc from the height where it leaves one leg to where it joins
the next). The circle is joined where the last leg ends, so the last waypoint must lie on it
(within 1 m horizontally of its radius, at its altitude). Without a circle the route ends at the
last waypoint (held). Pure computation, no I/O.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import Field, model_validator
from pydantic_core import PydanticCustomError

from gcs.mission.fields import MAX_ITEMS, Distance_m, NonNegDistance_m, Speed_mps, Strict, Vec3

ON_CIRCLE_TOLERANCE_M = 1.0
MIN_LEG_M = 1.0


def _wrap(angle_rad: float) -> float:
    return math.remainder(angle_rad, 2.0 * math.pi)


@dataclass(frozen=True, slots=True)
class RouteLine:
    """A straight piece from start_ne to end_ne (north, east), climbing alt_start_m -> alt_end_m."""

    start_ne: tuple[float, float]
    end_ne: tuple[float, float]
    alt_start_m: float
    alt_end_m: float

    @property
    def horizontal_m(self) -> float:
        return math.dist(self.start_ne, self.end_ne)

    @property
    def length_m(self) -> float:
        return math.hypot(self.horizontal_m, self.alt_end_m - self.alt_start_m)

    def at(self, s_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(position NED, unit tangent NED) at path length s_m from its start."""
        f = min(max(s_m / self.length_m, 0.0), 1.0)
        (n0, e0), (n1, e1) = self.start_ne, self.end_ne
        h0, h1 = self.alt_start_m, self.alt_end_m
        p = np.array([n0 + (n1 - n0) * f, e0 + (e1 - e0) * f, -(h0 + (h1 - h0) * f)])
        return p, np.array([n1 - n0, e1 - e0, h0 - h1]) / self.length_m


@dataclass(frozen=True, slots=True)
class RouteArc:
    """A turn about center_ne of radius_m, `turn` +1 clockwise (right) / -1 counter-clockwise
    seen from above, from the point at start_angle_rad (from north toward east) through sweep_rad
    (inf: the final circle, flown for ever at alt_start_m)."""

    center_ne: tuple[float, float]
    radius_m: float
    turn: float
    start_angle_rad: float
    sweep_rad: float
    alt_start_m: float
    alt_end_m: float

    @property
    def length_m(self) -> float:
        if math.isinf(self.sweep_rad):
            return math.inf
        return math.hypot(self.radius_m * self.sweep_rad, self.alt_end_m - self.alt_start_m)

    def at(self, s_m: float) -> tuple[np.ndarray, np.ndarray]:
        if math.isinf(self.sweep_rad):
            swept, f, climb = s_m / self.radius_m, 0.0, 0.0
        else:
            f = min(max(s_m / self.length_m, 0.0), 1.0)
            swept = f * self.sweep_rad
            climb = (self.alt_end_m - self.alt_start_m) / self.length_m
        a = self.start_angle_rad + self.turn * swept
        r, (cn, ce) = self.radius_m, self.center_ne
        alt = self.alt_start_m + (self.alt_end_m - self.alt_start_m) * f
        horizontal = math.sqrt(max(1.0 - climb * climb, 0.0))
        t = np.array([-math.sin(a) * self.turn * horizontal, math.cos(a) * self.turn * horizontal, -climb])
        return np.array([cn + r * math.cos(a), ce + r * math.sin(a), -alt]), t


RouteSegment = RouteLine | RouteArc


class RouteCircle(Strict):
    """The circle a route ends on: about center_ned_m (its down is the circle's altitude)."""

    center_ned_m: Vec3
    radius_m: Distance_m
    clockwise: bool = Field(description="seen from above (north to east); false: counter-clockwise")

    @property
    def turn_sign(self) -> float:
        """+1 clockwise (the course increases), -1 counter-clockwise."""
        return 1.0 if self.clockwise else -1.0


class RouteTrajectory(Strict):
    """Legs through `waypoints_ned_m` joined by arcs, then (optionally) round `circle`, at `speed_mps`."""

    type: Literal["route"]
    speed_mps: Speed_mps = Field(description="speed along the path (the route's timetable)")
    waypoints_ned_m: list[Vec3] = Field(min_length=2, max_length=MAX_ITEMS)
    turn_radius_m: NonNegDistance_m = Field(
        0.0, description="radius of the arcs that join the legs (0: sharp corners)"
    )
    circle: RouteCircle | None = None

    @model_validator(mode="after")
    def _geometry(self) -> RouteTrajectory:
        for k, (a, b) in enumerate(zip(self.waypoints_ned_m[:-1], self.waypoints_ned_m[1:], strict=True)):
            if math.hypot(b[0] - a[0], b[1] - a[1]) < MIN_LEG_M:
                raise PydanticCustomError(
                    "route_leg",
                    "waypoints {k} and {k1} are less than {m:g} m apart horizontally: no leg between them",
                    {"k": k, "k1": k + 1, "m": MIN_LEG_M},
                )
        c = self.circle
        if c is not None:
            end = self.waypoints_ned_m[-1]
            off = math.hypot(end[0] - c.center_ned_m[0], end[1] - c.center_ned_m[1]) - c.radius_m
            if abs(off) > ON_CIRCLE_TOLERANCE_M or abs(end[2] - c.center_ned_m[2]) > ON_CIRCLE_TOLERANCE_M:
                raise PydanticCustomError(
                    "route_circle",
                    "the last waypoint must lie on the circle (it is joined there): it is {off:.1f} m "
                    "off the radius and {dz:.1f} m off the circle's altitude",
                    {"off": off, "dz": end[2] - c.center_ned_m[2]},
                )
        return self

    # ------------------------------------------------------------------ geometry
    @functools.cached_property
    def segments(self) -> tuple[RouteSegment, ...]:
        """The path: lines joined by turn arcs, then the circle (module docstring)."""
        w = [np.array(p, dtype=float) for p in self.waypoints_ned_m]
        out: list[RouteSegment] = []
        start, start_alt = w[0][:2], float(-w[0][2])
        for k in range(1, len(w) - 1):
            a, c, b = w[k - 1], w[k], w[k + 1]
            in_len, out_len = float(np.linalg.norm(c[:2] - a[:2])), float(np.linalg.norm(b[:2] - c[:2]))
            u1, u2 = (c[:2] - a[:2]) / in_len, (b[:2] - c[:2]) / out_len
            delta = _wrap(math.atan2(u2[1], u2[0]) - math.atan2(u1[1], u1[0]))
            if abs(delta) < 1e-9 or self.turn_radius_m <= 0.0:
                continue  # a straight-through waypoint, or sharp corners: the legs meet at it
            # The tangent length R tan(|delta| / 2) takes at most half of either leg.
            radius = min(self.turn_radius_m, 0.5 * min(in_len, out_len) / math.tan(0.5 * abs(delta)))
            tangent = radius * math.tan(0.5 * abs(delta))
            s, e = c[:2] - u1 * tangent, c[:2] + u2 * tangent
            turn = 1.0 if delta > 0 else -1.0
            center = s + turn * radius * np.array([-u1[1], u1[0]])
            alt_s = float(-a[2] + (a[2] - c[2]) * (in_len - tangent) / in_len)
            alt_e = float(-c[2] + (c[2] - b[2]) * tangent / out_len)
            out.append(RouteLine((start[0], start[1]), (s[0], s[1]), start_alt, alt_s))
            angle = math.atan2(s[1] - center[1], s[0] - center[0])
            out.append(RouteArc((center[0], center[1]), radius, turn, angle, abs(delta), alt_s, alt_e))
            start, start_alt = e, alt_e
        if self.turn_radius_m <= 0.0:
            for k in range(1, len(w) - 1):  # sharp corners: one line per leg
                out.append(RouteLine((w[k - 1][0], w[k - 1][1]), (w[k][0], w[k][1]), -w[k - 1][2], -w[k][2]))
            start, start_alt = w[-2][:2], float(-w[-2][2])
        out.append(RouteLine((start[0], start[1]), (w[-1][0], w[-1][1]), start_alt, float(-w[-1][2])))
        if self.circle is not None:
            cn, ce, cd = self.circle.center_ned_m
            angle = math.atan2(w[-1][1] - ce, w[-1][0] - cn)
            radius, turn = self.circle.radius_m, self.circle.turn_sign
            out.append(RouteArc((cn, ce), radius, turn, angle, math.inf, -cd, -cd))
        return tuple(out)

    @functools.cached_property
    def _ends_m(self) -> list[float]:
        return [float(x) for x in np.cumsum([seg.length_m for seg in self.segments])]

    def _at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        s = max(t_s, 0.0) * self.speed_mps
        begin = 0.0
        for seg, end in zip(self.segments, self._ends_m, strict=True):
            if s < end:
                return seg.at(s - begin)
            begin = end
        p, _ = self.segments[-1].at(self.segments[-1].length_m)
        return p, np.zeros(3)  # the end of a route without a circle: held

    # ------------------------------------------------------------------ the timetable
    def position_ned_m(self, t_s: float) -> np.ndarray:
        return self._at(t_s)[0]

    def velocity_ned_mps(self, t_s: float) -> np.ndarray:
        return self._at(t_s)[1] * self.speed_mps

    def acceleration_ned_mps2(self, t_s: float) -> np.ndarray:
        """Centripetal on the arcs and the circle (the altitude's rate is constant on a piece)."""
        s = max(t_s, 0.0) * self.speed_mps
        begin = 0.0
        for seg, end in zip(self.segments, self._ends_m, strict=True):
            if s < end:
                if isinstance(seg, RouteLine):
                    return np.zeros(3)
                p, tangent = seg.at(s - begin)
                inward = np.array([seg.center_ne[0] - p[0], seg.center_ne[1] - p[1], 0.0]) / seg.radius_m
                v_h = self.speed_mps * float(np.hypot(tangent[0], tangent[1]))
                return inward * v_h * v_h / seg.radius_m
            begin = end
        return np.zeros(3)
