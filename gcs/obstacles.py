"""Obstacle geometry, pure: convex prisms and vertical cylinders in the shared NED frame.

Zhao 2012 App. A and §4.5: a large known obstacle is a convex polytope (a round one may be
approximated by a hexagon); a small or pop-up one is a circle in 2-D, a cylinder in 3-D. Here
both are vertical extrusions over an altitude range, which is what a mission file describes
(a building, a pole, a wand-tracked box): a `Prism` is a convex polygon footprint in
(north, east) between alt_min_m and alt_max_m; a `Cylinder` is a circle between the same.
Altitude is up, relative to the mission origin (alt = -down).

Inside means STRICTLY inside: a point on a face is outside, so a plan that rides a face
(what an MPC with an active obstacle constraint does) does not count as a violation.
`halfspaces()` gives the H-form (A, b): p inside iff all(A @ p < b) (faces, top, bottom).
A cylinder's H-form is its circumscribed regular polygon (a superset: conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

# Segment tests treat overlaps shorter than this fraction of the segment as touching, not crossing.
_TOUCH_TOL = 1e-9


def _as_points(vertices: ArrayLike) -> np.ndarray:
    pts = np.array(vertices, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
        raise ValueError(f"a polygon needs at least 3 [north, east] vertices, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("polygon vertices must be finite numbers")
    return pts


def _signed_area(pts: np.ndarray) -> float:
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def convex_polygon(vertices: ArrayLike) -> np.ndarray:
    """The vertices counter-clockwise in (north, east); ValueError if not a convex polygon."""
    pts = _as_points(vertices)
    area = _signed_area(pts)
    if abs(area) < 1e-9:
        raise ValueError("the polygon has no area (its vertices are collinear or repeated)")
    if area < 0:
        pts = pts[::-1].copy()
    edges = np.roll(pts, -1, axis=0) - pts
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    scale = float(np.max(np.abs(pts))) or 1.0
    if np.any(cross < -1e-12 * scale * scale):
        raise ValueError("the polygon is not convex (split a concave shape into convex prisms)")
    keep = cross > 1e-12 * scale * scale  # drop collinear middle vertices: their face is not a face
    pts = pts[np.roll(keep, 1)]
    return pts


def _polygon_halfplanes(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals and offsets of a counter-clockwise polygon: inside iff n.p < c."""
    d = np.roll(pts, -1, axis=0) - pts
    normals = np.column_stack([d[:, 1], -d[:, 0]])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    return normals, np.einsum("ij,ij->i", normals, pts)


def _check_alt(alt_min_m: float, alt_max_m: float) -> None:
    if not (math.isfinite(alt_min_m) and math.isfinite(alt_max_m)) or alt_max_m <= alt_min_m:
        raise ValueError(f"need alt_min_m < alt_max_m, got [{alt_min_m}, {alt_max_m}]")


def _segment_clip(a: np.ndarray, b: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> tuple[float, float]:
    """Cyrus-Beck: the parameter interval [t0, t1] of p0 + t (p1 - p0), t in [0, 1], inside {A p <= b}."""
    d = p1 - p0
    num = b - a @ p0
    den = a @ d
    t0, t1 = 0.0, 1.0
    for n_k, d_k in zip(num, den, strict=True):
        if d_k == 0.0:
            if n_k <= 0.0:
                return 1.0, 0.0
        elif d_k > 0.0:
            t1 = min(t1, n_k / d_k)
        else:
            t0 = max(t0, n_k / d_k)
    return t0, t1


def polytope_segment_enters(a: ArrayLike, b: ArrayLike, p0: ArrayLike, p1: ArrayLike) -> bool:
    """Does the segment p0 -> p1 pass through the open polytope {x : a x < b} (any dimension, e.g.
    a footprint's halfspaces_2d() with (north, east) points)? Touching a face does not count."""
    t0, t1 = _segment_clip(*(np.asarray(m, dtype=float) for m in (a, b, p0, p1)))
    return t1 > t0


@dataclass(frozen=True)
class Prism:
    """A convex polygon footprint (north, east) extruded from alt_min_m to alt_max_m."""

    vertices_ne_m: np.ndarray
    alt_min_m: float
    alt_max_m: float
    _normals: np.ndarray = field(init=False, repr=False, compare=False)
    _offsets: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = convex_polygon(self.vertices_ne_m)
        _check_alt(self.alt_min_m, self.alt_max_m)
        pts.flags.writeable = False
        object.__setattr__(self, "vertices_ne_m", pts)
        normals, offsets = _polygon_halfplanes(pts)
        object.__setattr__(self, "_normals", normals)
        object.__setattr__(self, "_offsets", offsets)

    def footprint_ne_m(self) -> np.ndarray:
        return self.vertices_ne_m.copy()

    def halfspaces_2d(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (k,2), b): the footprint's faces in (north, east); inside iff all(A @ p < b)."""
        return self._normals.copy(), self._offsets.copy()

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (k+2,3), b) in NED: the side faces, then the top (alt <= alt_max) and the bottom."""
        k = len(self._normals)
        a = np.zeros((k + 2, 3))
        a[:k, :2] = self._normals
        a[k, 2] = -1.0  # -d < alt_max
        a[k + 1, 2] = 1.0  # d < -alt_min
        b = np.concatenate([self._offsets, [self.alt_max_m, -self.alt_min_m]])
        return a, b

    def inflated(self, margin_m: float) -> Prism:
        """Every face pushed out by margin_m (a superset of the Minkowski sum with a ball)."""
        if margin_m < 0 or not math.isfinite(margin_m):
            raise ValueError(f"margin_m must be >= 0, got {margin_m}")
        if margin_m == 0:
            return self
        n, c = self._normals, self._offsets + margin_m
        # Vertex i is where face i-1 and face i meet.
        n_prev, c_prev = np.roll(n, 1, axis=0), np.roll(c, 1)
        verts = np.empty_like(self.vertices_ne_m)
        for i in range(len(n)):
            verts[i] = np.linalg.solve(np.array([n_prev[i], n[i]]), np.array([c_prev[i], c[i]]))
        return Prism(verts, self.alt_min_m - margin_m, self.alt_max_m + margin_m)

    def contains(self, p_ned: ArrayLike) -> bool:
        a, b = self.halfspaces()
        return bool(np.all(a @ np.asarray(p_ned, dtype=float) < b))

    def segment_intersects(self, p0_ned: ArrayLike, p1_ned: ArrayLike) -> bool:
        """Does the straight segment pass through the interior (touching a face does not count)?"""
        a, b = self.halfspaces()
        t0, t1 = _segment_clip(a, b, np.asarray(p0_ned, dtype=float), np.asarray(p1_ned, dtype=float))
        if t1 - t0 > _TOUCH_TOL:
            return True
        return self.contains(p0_ned)  # a zero-length segment inside

    def horizontal_distance_m(self, p_ned: ArrayLike) -> float:
        """Distance from the point's (north, east) to the footprint; 0 inside it."""
        p = np.asarray(p_ned, dtype=float)[:2]
        if np.all(self._normals @ p < self._offsets):
            return 0.0
        a, b = self.vertices_ne_m, np.roll(self.vertices_ne_m, -1, axis=0)
        ab = b - a
        s = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        return float(np.min(np.linalg.norm(a + s[:, None] * ab - p, axis=1)))


@dataclass(frozen=True)
class Cylinder:
    """A vertical circular cylinder (a pole, a tree, Zhao's small pop-up obstacle)."""

    center_ne_m: np.ndarray
    radius_m: float
    alt_min_m: float
    alt_max_m: float

    def __post_init__(self) -> None:
        c = np.array(self.center_ne_m, dtype=float)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center_ne_m must be [north, east], got {self.center_ne_m!r}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"radius_m must be > 0, got {self.radius_m}")
        _check_alt(self.alt_min_m, self.alt_max_m)
        c.flags.writeable = False
        object.__setattr__(self, "center_ne_m", c)

    def footprint_ne_m(self, points: int = 32) -> np.ndarray:
        ang = np.linspace(0.0, 2.0 * math.pi, points, endpoint=False)
        return self.center_ne_m + self.radius_m * np.column_stack([np.cos(ang), np.sin(ang)])

    def as_prism(self, sides: int = 8) -> Prism:
        """The circumscribed regular polygon prism (contains the cylinder)."""
        if sides < 3:
            raise ValueError("a polygon needs at least 3 sides")
        ang = (np.arange(sides) + 0.5) * 2.0 * math.pi / sides
        r = self.radius_m / math.cos(math.pi / sides)
        return Prism(
            self.center_ne_m + r * np.column_stack([np.cos(ang), np.sin(ang)]), self.alt_min_m, self.alt_max_m
        )

    def halfspaces_2d(self, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
        return self.as_prism(sides).halfspaces_2d()

    def halfspaces(self, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
        return self.as_prism(sides).halfspaces()

    def inflated(self, margin_m: float) -> Cylinder:
        if margin_m < 0 or not math.isfinite(margin_m):
            raise ValueError(f"margin_m must be >= 0, got {margin_m}")
        return Cylinder(
            self.center_ne_m, self.radius_m + margin_m, self.alt_min_m - margin_m, self.alt_max_m + margin_m
        )

    def contains(self, p_ned: ArrayLike) -> bool:
        p = np.asarray(p_ned, dtype=float)
        alt = -p[2]
        return bool(
            np.hypot(*(p[:2] - self.center_ne_m)) < self.radius_m and self.alt_min_m < alt < self.alt_max_m
        )

    def segment_intersects(self, p0_ned: ArrayLike, p1_ned: ArrayLike) -> bool:
        p0, p1 = np.asarray(p0_ned, dtype=float), np.asarray(p1_ned, dtype=float)
        d = p1 - p0
        # Altitude interval of t (alt = -(p0_d + t d_d)).
        t0, t1 = 0.0, 1.0
        if d[2] == 0.0:
            if not (self.alt_min_m < -p0[2] < self.alt_max_m):
                return False
        else:
            ta, tb = (-self.alt_min_m - p0[2]) / d[2], (-self.alt_max_m - p0[2]) / d[2]
            t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        # Horizontal: |q + t e| < r with q = p0 - c, e = horizontal d.
        q, e = p0[:2] - self.center_ne_m, d[:2]
        ee, qe, qq = float(e @ e), float(q @ e), float(q @ q) - self.radius_m**2
        if ee == 0.0:
            return qq < 0.0 and t1 - t0 >= 0.0
        disc = qe * qe - ee * qq
        if disc <= 0.0:
            return False
        root = math.sqrt(disc)
        t0, t1 = max(t0, (-qe - root) / ee), min(t1, (-qe + root) / ee)
        return t1 - t0 > _TOUCH_TOL

    def horizontal_distance_m(self, p_ned: ArrayLike) -> float:
        p = np.asarray(p_ned, dtype=float)
        return max(0.0, float(np.hypot(*(p[:2] - self.center_ne_m))) - self.radius_m)


Shape = Prism | Cylinder


# ---------------------------------------------------------------------------------------------
# Moved from gcs/planners/central_mpc (issue 12): detour_direction (the way round a face a plan
# is pressed against), relative_steps_enter_box (inf-norm separation along straight steps),
# in_inflation_only, step_crosses (2-D footprints at any altitude).


def detour_direction(
    a: np.ndarray,
    b: np.ndarray,
    faces: np.ndarray,
    footprint_ne_m: np.ndarray,
    path: np.ndarray,
    goal: np.ndarray,
    row_margin_m: float,
    error_reach_m: np.ndarray,
    pressed_within_m: float,
) -> np.ndarray | None:
    """The unit horizontal direction along the face of a convex obstacle that a path is pressed
    against while its goal lies behind that face, towards the face's end vertex with the shorter
    way round |p - v| + |v - goal|; None when no step is so pressed.

    A convexification that follows its reference keeps a plan pressed against a side face with
    its goal behind it for ever (the goal's pull is normal to the face); a push along the face
    breaks that deadlock. a, b: the obstacle's H-form (unit rows, side faces first, in footprint
    order, then top and bottom, as Prism.halfspaces gives them; 2-D: halfspaces_2d); faces
    (T, d): the face each step t of `path` (T+1 points) is kept out by, NaN rows for steps without
    one (gcs.planners.obstacle_constraints.segment_halfspaces); footprint_ne_m: the footprint's
    vertices, in the same frame as path. Step t's face is "pressed" when the path's end point of
    step t lies within pressed_within_m of it beyond how much the rows are tightened there:
    row_margin_m plus |a|_1-weighted error_reach_m[t] (T, d). The earliest pressed step with the
    goal behind its plane is used; top and bottom faces are left alone.
    """
    k = len(footprint_ne_m)
    finite = np.all(np.isfinite(faces), axis=1)
    face = np.argmax(np.where(finite[:, None], np.nan_to_num(faces) @ a.T, -np.inf), axis=1)
    tight = row_margin_m + np.einsum("td,td->t", np.abs(a[face]), error_reach_m)
    pressed = np.einsum("td,td->t", a[face], path[1:]) - b[face] <= pressed_within_m + tight
    behind = a[face] @ goal - b[face] < 0.0
    hits = np.nonzero(finite & (face < k) & pressed & behind)[0]
    if len(hits) == 0:
        return None
    j, end = int(face[hits[0]]), path[hits[0] + 1]
    lengths = [
        np.hypot(*(v - end[:2])) + np.hypot(*(goal[:2] - v))
        for v in (footprint_ne_m[j], footprint_ne_m[(j + 1) % k])
    ]
    best = footprint_ne_m[j] if lengths[0] <= lengths[1] else footprint_ne_m[(j + 1) % k]
    tangent = np.array([-a[j, 1], a[j, 0]])  # along the face
    if tangent @ (best - end[:2]) < 0.0:
        tangent = -tangent
    out = np.zeros(len(end))
    out[:2] = tangent
    return out


def relative_steps_enter_box(rel_paths: np.ndarray, half_width_m: float, from_step: int = 0) -> np.ndarray:
    """Per relative path (rel_paths (T+1, P, d): p_i - p_j of P pairs at T+1 points): does a
    straight step (from from_step on) enter the open box |r|_inf < half_width_m? (Slab clipping:
    two vehicles moving linearly along a step keep Zhao's inf-norm separation (4.11) on the whole
    step iff their relative segment misses the box.)"""
    rel = rel_paths
    r0, dr = rel[:-1], rel[1:] - rel[:-1]
    dist = half_width_m
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = (-dist - r0) / dr
        s2 = (dist - r0) / dr
    lo_a = np.where(dr != 0, np.minimum(s1, s2), np.where(np.abs(r0) < dist, -np.inf, np.inf))
    hi_a = np.where(dr != 0, np.maximum(s1, s2), np.where(np.abs(r0) < dist, np.inf, -np.inf))
    lo = np.maximum(lo_a.max(axis=2), 0.0)
    hi = np.minimum(hi_a.min(axis=2), 1.0)
    return np.any((hi - lo > 1e-9)[from_step:], axis=0)


def in_inflation_only(inflated: Shape, raw: Shape, point: np.ndarray) -> bool:
    """Is the point inside the inflated obstacle but outside the obstacle itself? A 2-D point
    (north, east) is tested against the footprints (at any altitude)."""
    if len(point) == 3:
        return bool(inflated.contains(point) and not raw.contains(point))
    q = np.r_[point, 0.0]
    return inflated.horizontal_distance_m(q) == 0.0 and raw.horizontal_distance_m(q) > 0.0


def step_crosses(shape: Shape, p0: np.ndarray, p1: np.ndarray) -> bool:
    """Does the straight step p0 -> p1 pass through the shape? 2-D points (north, east) are
    tested against its footprint at any altitude."""
    if len(p0) == 3:
        return shape.segment_intersects(p0, p1)
    a3, b3 = np.r_[p0, 0.0], np.r_[p1, 0.0]
    a3[2] = b3[2] = -0.5 * (shape.alt_min_m + shape.alt_max_m)
    return shape.segment_intersects(a3, b3)


# Routing round an obstacle (from hold_mpc): as_prism, detour, route_around, resample_polyline


def as_prism(shape: Shape) -> Prism:
    """A Prism as is; a Cylinder as its circumscribed 8-gon prism (what its halfspaces() are)."""
    if isinstance(shape, Prism):
        return shape
    if isinstance(shape, Cylinder):
        return shape.as_prism()
    raise TypeError(f"an obstacle must be a gcs.obstacles Prism or Cylinder, got {type(shape).__name__}")


def detour(path: np.ndarray, a: np.ndarray, b: np.ndarray, clearance_m: float) -> np.ndarray:
    """The path with its points inside the obstacle {a x < b} grown by clearance_m put on ONE face
    of the grown obstacle.

    A per-segment choice of face (gcs.planners.obstacle_constraints.segment_halfspaces) flips
    from one side to the other mid-way along a path straight through the obstacle, and no plan
    can satisfy both (a jump across the obstacle in one step). The face kept is the one the inside
    points are least deep behind (for a crossing through the middle of a square: a side face, the
    same for all of them), so the detour passes on one side. Points already outside are left alone.
    """
    margins = path @ a.T - (b + clearance_m)  # > 0 outside that face of the grown obstacle
    inside = np.all(margins < 0.0, axis=1)
    if not inside.any():
        return path
    face = int(np.argmax(np.min(margins[inside], axis=0)))
    out = path.copy()
    out[inside] -= margins[inside, face][:, None] * a[face]  # onto that face of the grown obstacle
    return out


def route_around(start, end, prism: Prism, clearance_m: float) -> np.ndarray:
    """Shortest horizontal polyline start -> end that keeps out of `prism` grown by clearance_m
    (a visibility graph over the corners of the prism grown a little more, Dijkstra): the way
    round a convex obstacle, on the side that is shorter. (k, 3) points, the down coordinate
    interpolated along it; the straight line when start or end is inside."""
    inner = prism.inflated(clearance_m)
    outer = prism.inflated(2.0 * clearance_m)
    mid_d = -0.5 * (prism.alt_min_m + prism.alt_max_m)
    nodes = [np.asarray(start, float)[:2], np.asarray(end, float)[:2], *outer.vertices_ne_m]
    n = len(nodes)

    def visible(i: int, j: int) -> bool:
        a = np.array([nodes[i][0], nodes[i][1], mid_d])
        b = np.array([nodes[j][0], nodes[j][1], mid_d])
        return not inner.segment_intersects(a, b)

    dist = [math.inf] * n
    prev = [-1] * n
    dist[0] = 0.0
    done = [False] * n
    for _ in range(n):
        i = min((k for k in range(n) if not done[k]), key=lambda k: dist[k])
        if dist[i] == math.inf or i == 1:
            break
        done[i] = True
        for j in range(n):
            if not done[j] and j != i and visible(i, j):
                d = dist[i] + float(np.linalg.norm(nodes[j] - nodes[i]))
                if d < dist[j]:
                    dist[j], prev[j] = d, i
    if dist[1] == math.inf:  # start or end inside: no route, keep the straight line
        return np.array([start, end], dtype=float)
    chain = [1]
    while chain[-1] != 0:
        chain.append(prev[chain[-1]])
    pts2 = np.array([nodes[k] for k in reversed(chain)])
    seg = np.linalg.norm(np.diff(pts2, axis=0), axis=1)
    f = np.concatenate([[0.0], np.cumsum(seg)]) / max(float(seg.sum()), 1e-12)
    down = start[2] + f * (end[2] - start[2])
    return np.column_stack([pts2, down])


def resample_polyline(polyline: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions (0..1) of the polyline's length."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = max(float(cum[-1]), 1e-12)
    return np.column_stack([np.interp(fractions * total, cum, polyline[:, k]) for k in range(3)])


# mmpc (Zhao 2012 ch. 4): oriented_polygon, a cylinder's circumscribed polygon turned to face a
# vehicle with a vertex


def oriented_polygon(
    cyl: Cylinder, toward_ne: np.ndarray, sides: int = 8
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A2, b2, A3, b3) of the regular polygon circumscribed about a cylinder (inflated, as the
    planner sees it), turned so that a VERTEX points at `toward_ne` (the vehicle): inside iff
    all(A2 @ p_ne < b2), resp. all(A3 @ p_ned < b3) with the top and bottom as in
    Prism.halfspaces. A fixed polygon (Cylinder.halfspaces) has faces square to the N and E axes,
    and a vehicle meeting one head-on has no side to slide to; with a vertex ahead the two
    nearest faces are slanted (22.5 deg for 8 sides) and a plan slides round."""
    c = np.asarray(cyl.center_ne_m, dtype=float)
    rel = np.asarray(toward_ne, dtype=float) - c
    theta0 = math.atan2(rel[1], rel[0]) if float(np.hypot(*rel)) > 1e-9 else 0.0
    ang = theta0 + (np.arange(sides) + 0.5) * 2.0 * math.pi / sides
    a2 = np.column_stack([np.cos(ang), np.sin(ang)])
    b2 = a2 @ c + cyl.radius_m  # each face tangent to the circle: inside iff a.p < b
    a3 = np.zeros((sides + 2, 3))
    a3[:sides, :2] = a2
    a3[sides, 2] = -1.0  # -d < alt_max (as Prism.halfspaces)
    a3[sides + 1, 2] = 1.0  # d < -alt_min
    b3 = np.concatenate([b2, [cyl.alt_max_m, -cyl.alt_min_m]])
    return a2, b2, a3, b3
