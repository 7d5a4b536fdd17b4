"""Geofence and rally-point geometry in the vehicle's local NED frame (metres about home).

Pure geometry, plain floats: `breach` runs at ~10 Hz per vehicle. A fence is built from the
type-1 (fence) mission items:

- FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION (5001/5002): runs of param1 consecutive vertices;
  param2 of inclusion vertices is the inclusion group.
- FENCE_CIRCLE_INCLUSION / _EXCLUSION (5003/5004): param1 = radius (m); param2 of inclusion
  circles is the inclusion group.
- FENCE_RETURN_POINT (5000): kept as `return_point_ned`.

Plus the parameter limits: a maximum altitude above home and a maximum horizontal distance
from home (0 = off), fed by PX4's GF_MAX_VER_DIST / GF_MAX_HOR_DIST or ArduPilot's
FENCE_ALT_MAX / FENCE_RADIUS.

Several inclusion zones (`inclusion`):
- "all" (default): the vehicle must be inside every inclusion zone. This is what both
  autopilots do: PX4's Geofence::isInsidePolygonOrCircle ANDs every polygon and circle, and
  ArduPilot's AC_PolyFence_loader::breached breaches when outside any inclusion area. Neither
  reads the inclusion group of param2.
- "any": inside at least one inclusion zone: ArduPilot with FENCE_OPTIONS bit 1
  (INCLUSION_UNION).
- "groups": MAVLink's definition of param2: inside every zone of at least one group.
Exclusion zones always apply: inside any of them is a breach.

RTL destinations (`closest_return_point`): both autopilots go to the horizontally closest of
home and the rally points (PX4 RTL_TYPE 0: RTL::findRtlDestination; ArduPilot
AP_Rally::calc_best_rally_or_home_location with RALLY_INCL_HOME 1). ArduPilot also ignores
rally points beyond RALLY_LIMIT_KM (Copter default 0.3 km; `limit_m`), and with
RALLY_INCL_HOME 0 takes the nearest rally point even when home is nearer (`include_home`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from sitl.autopilot.mission_items import (
    CIRCLE_COMMANDS,
    FENCE_CIRCLE_INCLUSION,
    FENCE_COMMANDS,
    FENCE_POLYGON_VERTEX_INCLUSION,
    FENCE_RETURN_POINT,
    NAV_RALLY_POINT,
    POSITION_FRAMES,
    MissionItem,
    command_name,
)
from vehicles.frames import GeoPoint, geodetic_to_ned

INCLUSION_MODES = ("all", "any", "groups")
Vec3 = tuple[float, float, float]


class FenceError(ValueError):
    """A fence list that cannot be built; the message names the item."""


class RallyError(ValueError):
    """A rally list that cannot be used; the message names the item."""


@dataclass(frozen=True, slots=True)
class FenceZone:
    """One polygon or circle, in NED metres (north, east) about home."""

    inclusion: bool
    shape: str  # "polygon" or "circle"
    index: int  # 1-based among the zones of the same kind and shape, in upload order
    first_seq: int  # the fence item it starts at
    group: int = 0
    vertices: tuple[tuple[float, float], ...] = ()
    center: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    @property
    def name(self) -> str:
        return f"{'inclusion' if self.inclusion else 'exclusion'} {self.shape} {self.index}"

    def contains(self, n: float, e: float) -> bool:
        if self.shape == "circle":
            dn, de = n - self.center[0], e - self.center[1]
            return dn * dn + de * de < self.radius_m * self.radius_m
        return _inside_polygon(self.vertices, n, e)

    def crossings(self, a: Sequence[float], b: Sequence[float]) -> list[float]:
        """Fractions t in (0, 1) where the segment a->b (horizontal) crosses the boundary."""
        if self.shape == "circle":
            return _circle_crossings(self.center, self.radius_m, a, b)
        out = []
        verts = self.vertices
        p = verts[-1]
        for q in verts:
            t = _segment_intersection(a, b, p, q)
            if t is not None:
                out.append(t)
            p = q
        return out


def _inside_polygon(verts: tuple[tuple[float, float], ...], n: float, e: float) -> bool:
    """Even-odd rule (crossings of a ray towards +east)."""
    inside = False
    pn, pe = verts[-1]
    for qn, qe in verts:
        if (qn > n) != (pn > n):
            cross_e = pe + (n - pn) * (qe - pe) / (qn - pn)
            if e < cross_e:
                inside = not inside
        pn, pe = qn, qe
    return inside


def _segment_intersection(a, b, p, q) -> float | None:
    """t along a->b where it meets p->q (both closed), or None (parallel or apart)."""
    rn, re = b[0] - a[0], b[1] - a[1]
    sn, se = q[0] - p[0], q[1] - p[1]
    denom = rn * se - re * sn
    if denom == 0.0:
        return None
    an, ae = p[0] - a[0], p[1] - a[1]
    t = (an * se - ae * sn) / denom
    u = (an * re - ae * rn) / denom
    if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
        return t
    return None


def _circle_crossings(center, radius: float, a, b) -> list[float]:
    dn, de = b[0] - a[0], b[1] - a[1]
    fn, fe = a[0] - center[0], a[1] - center[1]
    qa = dn * dn + de * de
    if qa == 0.0:
        return []
    qb = 2.0 * (fn * dn + fe * de)
    qc = fn * fn + fe * fe - radius * radius
    disc = qb * qb - 4.0 * qa * qc
    if disc <= 0.0:
        return []
    root = math.sqrt(disc)
    return [t for t in ((-qb - root) / (2 * qa), (-qb + root) / (2 * qa)) if 0.0 < t < 1.0]


class Geofence:
    def __init__(
        self,
        zones: Iterable[FenceZone] = (),
        max_alt_m: float = 0.0,
        max_dist_m: float = 0.0,
        inclusion: str = "all",
        return_point_ned: Vec3 | None = None,
    ) -> None:
        if inclusion not in INCLUSION_MODES:
            raise ValueError(f"inclusion must be one of {', '.join(INCLUSION_MODES)}, not {inclusion!r}")
        self.zones = tuple(zones)
        self.max_alt_m = float(max_alt_m) if max_alt_m and max_alt_m > 0 else 0.0
        self.max_dist_m = float(max_dist_m) if max_dist_m and max_dist_m > 0 else 0.0
        self.inclusion = inclusion
        self.return_point_ned = return_point_ned
        self.ignored: tuple[str, ...] = ()  # zones left out by from_items (skip_invalid_circles)
        self.inclusions = tuple(z for z in self.zones if z.inclusion)
        self.exclusions = tuple(z for z in self.zones if not z.inclusion)
        groups: dict[int, list[FenceZone]] = {}
        for z in self.inclusions:
            groups.setdefault(z.group, []).append(z)
        self._groups = {g: tuple(zs) for g, zs in sorted(groups.items())}

    @classmethod
    def from_items(
        cls,
        items: Sequence[MissionItem],
        home: GeoPoint,
        *,
        max_alt_m: float = 0.0,
        max_dist_m: float = 0.0,
        inclusion: str = "all",
        skip_invalid_circles: bool = False,
    ) -> Geofence:
        """Build from type-1 items; raises FenceError naming the first bad item. With
        `skip_invalid_circles` (PX4) a circle of radius <= 0 is left out and named in `ignored`."""
        zones: list[FenceZone] = []
        ignored: list[str] = []
        counters: dict[tuple[bool, str], int] = {}
        return_point: Vec3 | None = None
        i, n = 0, len(items)
        while i < n:
            item = items[i]
            where = f"item {item.seq}"
            cmd = item.command
            if cmd not in FENCE_COMMANDS:
                raise FenceError(f"{where}: command {cmd} ({command_name(cmd)}) is not a fence command")
            _check_position(item, FenceError)
            if cmd == FENCE_RETURN_POINT:
                if return_point is not None:
                    raise FenceError(f"{where}: a fence can have only one FENCE_RETURN_POINT")
                return_point = _ned(item.geo(home), home)
                i += 1
                continue
            inclusion_zone = cmd in (FENCE_POLYGON_VERTEX_INCLUSION, FENCE_CIRCLE_INCLUSION)
            group = int(item.param2) if inclusion_zone and math.isfinite(item.param2) else 0
            if cmd in CIRCLE_COMMANDS:
                radius = item.param1
                if skip_invalid_circles and not (math.isfinite(radius) and radius > 0):
                    ignored.append(f"{where}: {command_name(cmd)} of radius {radius} m ignored")
                    i += 1
                    continue
                if not (math.isfinite(radius) and radius > 0):
                    raise FenceError(
                        f"{where}: {command_name(cmd)} radius param1 {radius} m must be positive"
                    )
                key = (inclusion_zone, "circle")
                counters[key] = counters.get(key, 0) + 1
                c = _ned(GeoPoint(item.lat_deg, item.lon_deg, home.alt_m), home)
                zones.append(
                    FenceZone(
                        inclusion_zone,
                        "circle",
                        counters[key],
                        item.seq,
                        group,
                        center=(c[0], c[1]),
                        radius_m=radius,
                    )
                )
                i += 1
                continue
            # a polygon: param1 consecutive vertices of the same command
            count = item.param1
            if not (math.isfinite(count) and count == int(count) and count >= 3):
                raise FenceError(
                    f"{where}: {command_name(cmd)} vertex count param1 {count}: a polygon needs at least "
                    "3 vertices"
                )
            count = int(count)
            if i + count > n:
                raise FenceError(
                    f"{where}: {command_name(cmd)} polygon of {count} vertices starting here has only "
                    f"{n - i} items left in the fence"
                )
            verts = []
            for k in range(count):
                v = items[i + k]
                if v.command != cmd or v.param1 != item.param1:
                    raise FenceError(
                        f"item {v.seq}: vertex {k + 1} of the {count}-vertex {command_name(cmd)} polygon "
                        f"starting at item {item.seq} is {command_name(v.command)} with param1 {v.param1}"
                    )
                _check_position(v, FenceError)
                p = _ned(GeoPoint(v.lat_deg, v.lon_deg, home.alt_m), home)
                verts.append((p[0], p[1]))
            key = (inclusion_zone, "polygon")
            counters[key] = counters.get(key, 0) + 1
            zones.append(
                FenceZone(inclusion_zone, "polygon", counters[key], item.seq, group, vertices=tuple(verts))
            )
            i += count
        fence = cls(zones, max_alt_m, max_dist_m, inclusion, return_point)
        fence.ignored = tuple(ignored)
        return fence

    def with_limits(self, max_alt_m: float = 0.0, max_dist_m: float = 0.0) -> Geofence:
        """The same zones with new parameter limits (after a PARAM_SET)."""
        return Geofence(self.zones, max_alt_m, max_dist_m, self.inclusion, self.return_point_ned)

    def with_inclusion(self, inclusion: str) -> Geofence:
        return Geofence(self.zones, self.max_alt_m, self.max_dist_m, inclusion, self.return_point_ned)

    @property
    def empty(self) -> bool:
        """True when nothing can breach: no zones and no limits."""
        return not self.zones and not self.max_alt_m and not self.max_dist_m

    # ------------------------------------------------------------------ checks
    def breach(self, position_ned_m: Sequence[float]) -> str | None:
        """None when the position is allowed, else why not."""
        n, e = float(position_ned_m[0]), float(position_ned_m[1])
        if self.max_alt_m:
            alt = -float(position_ned_m[2])
            if alt > self.max_alt_m:
                return f"altitude {alt:.1f} m above the {self.max_alt_m:.1f} m limit"
        if self.max_dist_m:
            dist = math.hypot(n, e)
            if dist > self.max_dist_m:
                return f"{dist:.1f} m from home, beyond the {self.max_dist_m:.1f} m limit"
        for z in self.exclusions:
            if z.contains(n, e):
                return f"inside {z.name}"
        if not self.inclusions:
            return None
        if self.inclusion == "all":
            for z in self.inclusions:
                if not z.contains(n, e):
                    return f"outside {z.name}"
            return None
        if self.inclusion == "any":
            if any(z.contains(n, e) for z in self.inclusions):
                return None
            if len(self.inclusions) == 1:
                return f"outside {self.inclusions[0].name}"
            return f"outside every inclusion zone ({', '.join(z.name for z in self.inclusions)})"
        # groups: inside all zones of at least one group
        reasons = []
        for g, zs in self._groups.items():
            out = next((z for z in zs if not z.contains(n, e)), None)
            if out is None:
                return None
            reasons.append(f"group {g}: outside {out.name}")
        if len(reasons) == 1:
            return reasons[0].split(": ", 1)[1]
        return f"outside every inclusion group ({'; '.join(reasons)})"

    def segment_breach(self, a_ned: Sequence[float], b_ned: Sequence[float]) -> str | None:
        """None when the straight segment a->b stays allowed all along, else where and why."""
        a = (float(a_ned[0]), float(a_ned[1]), float(a_ned[2]))
        b = (float(b_ned[0]), float(b_ned[1]), float(b_ned[2]))
        r = self.breach(a)
        if r is not None:
            return f"start point {r}"
        r = self.breach(b)
        if r is not None:
            return f"end point {r}"
        if self.empty:
            return None
        cuts = {0.0, 1.0}
        for z in self.zones:
            cuts.update(z.crossings(a, b))
        if self.max_dist_m:
            cuts.update(_circle_crossings((0.0, 0.0), self.max_dist_m, a, b))
        ts = sorted(cuts)
        length = math.dist(a, b)
        for t0, t1 in zip(ts, ts[1:]):
            if t1 - t0 <= 1e-12:
                continue
            t = 0.5 * (t0 + t1)
            r = self.breach(tuple(a[k] + t * (b[k] - a[k]) for k in range(3)))
            if r is not None:
                return f"{r} {t0 * length:.1f} m along the segment"
        return None


# ---------------------------------------------------------------------- rally points
def rally_points_ned(items: Sequence[MissionItem], home: GeoPoint) -> list[Vec3]:
    """NED positions (m about home) of type-2 NAV_RALLY_POINT items, altitude by their frame."""
    out = []
    for item in items:
        if item.command != NAV_RALLY_POINT:
            raise RallyError(
                f"item {item.seq}: command {item.command} ({command_name(item.command)}) "
                "is not NAV_RALLY_POINT"
            )
        _check_position(item, RallyError)
        if not math.isfinite(item.z):
            raise RallyError(f"item {item.seq}: rally point altitude z is {item.z}")
        out.append(_ned(item.geo(home), home))
    return out


def closest_return_point(
    position_ned: Sequence[float],
    rally_points: Sequence[Sequence[float]],
    home_ned: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    include_home: bool = True,
    limit_m: float = 0.0,
) -> Vec3:
    """Where RTL goes: the horizontally nearest of home and the rally points.

    `limit_m` > 0 ignores rally points farther than that (ArduPilot RALLY_LIMIT_KM * 1000);
    `include_home` False prefers the nearest rally point to a nearer home (RALLY_INCL_HOME 0).
    Ties go to home. No rally point (in range): home.
    """
    pn, pe = float(position_ned[0]), float(position_ned[1])
    home = (float(home_ned[0]), float(home_ned[1]), float(home_ned[2]))
    best, best_d = None, math.inf
    for p in rally_points:
        d = math.hypot(float(p[0]) - pn, float(p[1]) - pe)
        if d < best_d:
            best, best_d = p, d
    if best is None or (limit_m > 0 and best_d > limit_m):
        return home
    if include_home and math.hypot(home[0] - pn, home[1] - pe) <= best_d:
        return home
    return (float(best[0]), float(best[1]), float(best[2]))


# ---------------------------------------------------------------------- helpers
def _check_position(item: MissionItem, error: type[ValueError]) -> None:
    where = f"item {item.seq}"
    if item.frame not in POSITION_FRAMES:
        raise error(f"{where}: frame {item.frame} is not a global frame (use GLOBAL or GLOBAL_RELATIVE_ALT)")
    if abs(item.x) > 900_000_000:
        raise error(f"{where}: latitude {item.lat_deg:.7f} deg is out of range (x)")
    if abs(item.y) > 1_800_000_000:
        raise error(f"{where}: longitude {item.lon_deg:.7f} deg is out of range (y)")


def _ned(point: GeoPoint, home: GeoPoint) -> Vec3:
    v = geodetic_to_ned(point, home)
    return (float(v[0]), float(v[1]), float(v[2]))
