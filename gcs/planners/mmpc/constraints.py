"""The constraint rows of one mmpc solve: obstacles, separation, range and the step constraint.

Zhao's per-face binaries are fixed before each solve from a reference path (the sequential
convexification of gcs.planners.obstacle_constraints: one face per segment, imposed at both
ends); sensed (pop-up) obstacles are seen within the sensor range and bring in (4.20); the
inf-norm separation (4.11) keeps apart from the closest other vehicles (soft rows), the range
(4.12) stays with the cost neighbours. Every row is tightened by the disturbance reach set
(Role.face_margin, Role.margin_axis). Method note: docs/methods/zhao2012_mpc_ch1-4.md sections
3.5, 3.6 and 3.8, and its "Implementation notes: how mmpc got here".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gcs.obstacles import Cylinder, Prism, oriented_polygon, polytope_segment_enters
from gcs.planners.base import ActiveObstacle, Group
from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.qp_layout import VehicleQp
from gcs.planners.mmpc.snapshot import Snapshot, VehicleSolve
from gcs.planners.mmpc.state import VehicleState
from gcs.planners.obstacle_constraints import pair_separation_rows, segment_halfspaces

# Separation axis: the slot axis wins a near tie (within this) with the path's widest axis.
SLOT_AXIS_TIE_M = 0.1
# Numerical slack of the t = 0 membership test (the QP itself meets its rows to ~1e-5).
INITIAL_STATE_TOL = 1e-3

Faces = tuple[np.ndarray, np.ndarray]  # (A, b) of a polytope: inside iff all(A @ p < b)


@dataclass(frozen=True)
class InflatedObstacle:
    """An obstacle grown by its margin, as the planner constrains it (2-D footprint and 3-D)."""

    shape: Prism | Cylinder
    a2: np.ndarray
    b2: np.ndarray
    a3: np.ndarray
    b3: np.ndarray


@dataclass
class ObstacleGeometry:
    """The inflated obstacles, cached per id (recomputed when the shape object or the margin
    changes, so the cache holds one entry per obstacle id)."""

    _cache: dict[str, tuple[object, float, InflatedObstacle]] = field(default_factory=dict)

    def of(self, ob: ActiveObstacle) -> InflatedObstacle:
        hit = self._cache.get(ob.id)
        if hit is None or hit[0] is not ob.shape or hit[1] != float(ob.margin_m):
            margin = float(ob.margin_m)
            if not (math.isfinite(margin) and margin >= 0):
                raise ValueError(f"obstacle {ob.id}: margin_m must be >= 0")
            inflated = ob.shape.inflated(margin)
            a3, b3 = inflated.halfspaces()
            a2, b2 = inflated.halfspaces_2d()
            data = InflatedObstacle(
                inflated,
                np.asarray(a2, float),
                np.asarray(b2, float),
                np.asarray(a3, float),
                np.asarray(b3, float),
            )
            hit = (ob.shape, margin, data)
            self._cache[ob.id] = hit
        return hit[2]


@dataclass
class ObstacleRows:
    """What one vehicle knows of the obstacles at this solve."""

    known_faces: list[Faces]  # every obstacle it knows (the t = 0 check, the hold's escape)
    active: list[Faces]  # the closest max_obstacles that a plan can reach: the QP's face slots
    h_star: float  # (4.20) radius: distance to the closest sensed obstacle it imposes it for; inf: none


def sense_obstacles(
    config: MmpcConfig,
    solve: VehicleSolve,
    obstacles: tuple[ActiveObstacle, ...],
    geometry: ObstacleGeometry,
    sensed: set[str],
    known_to_group: Callable[[str], bool],
) -> ObstacleRows:
    """The obstacles the vehicle knows (known ones, and sensed ones it or, sharing sightings, a
    group mate has seen), the closest that its plans can reach, and the (4.20) radius H*.

    A sensed obstacle is seen within sensor_range_m (horizontal distance, and within that range
    of its altitude band); `sensed` (the vehicle's own sightings) is updated, and forgets the
    obstacles no longer in the mission. (4.20) is imposed while the vehicle's reference path
    (its plan from before it saw the obstacle) runs through it; with sample_point_obstacles
    whenever it is in range (the thesis). A cylinder is its circumscribed 8-gon with a vertex
    toward the vehicle (gcs.obstacles.oriented_polygon)."""
    d, n, p0 = config.dims, config.horizon_steps, solve.p0_ned
    reach = 2.0 * solve.max_speed_mps * n * config.sample_time_s
    alt_now = -solve.down_m if d == 2 else -p0[2]
    live_ids = set()
    known_faces: list[Faces] = []
    chosen: list[tuple[float, str, Faces]] = []
    h_star = math.inf
    for ob in obstacles:
        live_ids.add(ob.id)
        g = geometry.of(ob)
        a2, b2, a3, b3 = g.a2, g.b2, g.a3, g.b3
        if isinstance(g.shape, Cylinder):
            a2, b2, a3, b3 = oriented_polygon(g.shape, p0[:2])
        in_alt = g.shape.alt_min_m <= alt_now <= g.shape.alt_max_m
        if d == 2 and not in_alt:
            continue
        faces = (a2, b2) if d == 2 else (a3, b3)
        dist = float(ob.shape.horizontal_distance_m(p0))
        if ob.sensed:
            in_range = (
                dist <= config.sensor_range_m
                and (d == 3 or in_alt)
                and (
                    ob.shape.alt_min_m - config.sensor_range_m
                    <= -p0[2]
                    <= ob.shape.alt_max_m + config.sensor_range_m
                )
            )
            if in_range:
                sensed.add(ob.id)
                if config.step_constraint and (
                    config.sample_point_obstacles or _path_enters(faces, solve.path)
                ):
                    h_star = min(h_star, float(g.shape.horizontal_distance_m(p0)))
            if ob.id not in sensed and not known_to_group(ob.id):
                continue
        known_faces.append(faces)
        if dist <= reach + config.sensor_range_m:
            chosen.append((dist, ob.id, faces))
    sensed &= live_ids
    chosen.sort(key=lambda c: c[0])
    return ObstacleRows(known_faces, [c[2] for c in chosen[: config.max_obstacles]], h_star)


def known_shapes(
    obstacles: tuple[ActiveObstacle, ...],
    geometry: ObstacleGeometry,
    sensed: set[str],
    known_to_group: Callable[[str], bool],
) -> list[Prism | Cylinder]:
    """The inflated shapes of every obstacle the vehicle knows (the fallbacks' crossing test)."""
    return [
        geometry.of(ob).shape for ob in obstacles if not ob.sensed or ob.id in sensed or known_to_group(ob.id)
    ]


def _path_enters(faces: Faces, path: np.ndarray) -> bool:
    a_h, b_h = faces
    return any(polytope_segment_enters(a_h, b_h, path[k], path[k + 1]) for k in range(len(path) - 1))


def fill_obstacle_rows(
    qp: VehicleQp, config: MmpcConfig, solve: VehicleSolve, rows: ObstacleRows, path: np.ndarray
) -> None:
    """The obstacle face slots from a reference path (the previous plan's, or for the rescue the
    straight line to the reference's end)."""
    qp.clear_faces(range(config.max_obstacles))
    reach = 2.0 * solve.max_speed_mps * config.horizon_steps * config.sample_time_s
    for slot, faces in enumerate(rows.active):
        if config.sample_point_obstacles:
            _sample_point_faces(qp, solve, slot, faces, path, reach, math.isfinite(rows.h_star))
        else:
            _segment_faces(qp, solve, slot, faces, path, reach)


def _sample_point_faces(
    qp: VehicleQp,
    solve: VehicleSolve,
    slot: int,
    faces: Faces,
    path: np.ndarray,
    reach: float,
    step_constraint_on: bool,
) -> None:
    """The thesis's rows: one face per predicted point (no guarantee between the points)."""
    a_h, b_h = faces
    margins = path @ a_h.T - b_h
    for pair, (t, pt) in enumerate(qp.pairs):
        if pt != t + 1:
            continue
        j = int(np.argmax(margins[pt]))
        if step_constraint_on and polytope_segment_enters(a_h, b_h, path[0], path[pt]):
            # the reference point lies past the obstacle: a binary-MIQP constrained by (4.20)
            # would keep the point on the near side, so take the face we are outside of
            j = int(np.argmax(margins[0]))
        if margins[pt, j] <= reach:
            qp.set_face(slot, pair, a_h[j], b_h[j] + solve.face_margin(a_h[j], pt))


def _segment_faces(
    qp: VehicleQp, solve: VehicleSolve, slot: int, faces: Faces, path: np.ndarray, reach: float
) -> None:
    """One face per segment, imposed at both of its ends, off where no plan can reach it.

    A reference that runs through the obstacle (a pop-up just sensed, or a plan that cut a
    corner) would give conflicting faces: then one face for every segment, among those the
    current position is outside of (always feasible by braking), the one whose half-space
    keeps most of the way to the reference's end point: a slanted face, so the plan slides
    around instead of stalling head-on."""
    a_h, b_h = faces
    n = len(path) - 1
    if _path_enters(faces, path):
        m0 = path[0] @ a_h.T - b_h
        goal_ref = solve.x_ref[n, : solve.dims]
        goal = goal_ref if np.all(np.isfinite(goal_ref)) else path[-1]
        score = np.where(m0 >= 0.0, goal @ a_h.T - b_h, -np.inf)
        j = int(np.argmax(score)) if np.isfinite(score).any() else int(np.argmax(m0))
        gmat, hvec = np.repeat(a_h[j : j + 1], n, axis=0), np.full(n, b_h[j])
    else:
        gmat, hvec = segment_halfspaces(a_h, b_h, path, active_within_m=reach)
    for pair, (t, pt) in enumerate(qp.pairs):
        if np.isfinite(hvec[t]):
            qp.set_face(slot, pair, gmat[t], hvec[t] + solve.face_margin(gmat[t], pt))


def fill_separation_rows(
    qp: VehicleQp,
    config: MmpcConfig,
    solve: VehicleSolve,
    snapshot: Snapshot,
    states: dict[str, VehicleState],
) -> None:
    """(4.11) from the `max_avoid` closest other vehicles within d_com (of any group), both
    reaches when robust. A group leader leaves its own wingmen to keep clear of it (Zhao's
    coupling constraints sit on graph edges, and the leader has none in its group; two plans
    that both dodge each other squeeze a leader against an obstacle face), except a wingman
    whose last update fell back: it is braking or flying a stale plan, not dodging."""
    i, g, d = solve.vehicle_id, solve.group, config.dims
    others = []
    for j in snapshot.states:
        trusted = not states[j].fell_back
        if j != i and not (trusted and g.leader_id == i and j in g.member_ids):
            dist = snapshot.separation(i, j, d)
            if dist <= config.d_com_m:
                others.append((dist, j))
    others.sort()
    for k_sep, (_dist, j) in enumerate(others[: config.max_avoid]):
        pj = solve.predict(j)[:, :d]
        gmat, hvec = pair_separation_rows(solve.path - pj, config.d_safe_m)
        if j in g.member_ids:  # formation mates: keep apart on the axis their slots separate them
            prefer_slot_axis(gmat, solve.path - pj, (solve.slot - snapshot.slot(j))[:d], config.d_safe_m)
        slot = config.max_obstacles + k_sep
        for pair, (t, pt) in enumerate(qp.pairs):
            lower = hvec[t] + float(gmat[t] @ pj[pt]) + 2.0 * solve.face_margin(gmat[t], pt)
            qp.set_face(slot, pair, gmat[t], lower)


def prefer_slot_axis(gmat: np.ndarray, rel_path: np.ndarray, offset: np.ndarray, d_safe_m: float) -> None:
    """Adapter on pair_separation_rows: its axis is the one the reference path separates most,
    which locks a formation that has drifted to a diagonal (e.g. (-1, -1) instead of the slot
    offset (0, -1)) onto the wrong axis for good (the sequential convexification cannot switch
    within a solve). Project choice: when the slots separate the pair by >= d_safe on one axis and
    the reference step is already >= d_safe apart on that axis and side and that axis is within
    SLOT_AXIS_TIE_M of the widest one, use it (a near tie only: otherwise the lock is rigid)."""
    k = int(np.argmax(np.abs(offset)))
    if abs(offset[k]) < d_safe_m:
        return
    sign = 1.0 if offset[k] > 0 else -1.0
    side = sign * rel_path[:, k]
    pref = np.minimum(side[:-1], side[1:])
    best = np.minimum(np.abs(rel_path[:-1]), np.abs(rel_path[1:])).max(axis=1)
    ok = (pref >= d_safe_m) & (pref >= best - SLOT_AXIS_TIE_M)
    for t in np.nonzero(ok)[0]:
        gmat[t] = 0.0
        gmat[t, k] = sign


def fill_range_rows(qp: VehicleQp, config: MmpcConfig, solve: VehicleSolve) -> None:
    """(4.12) |p_i - p_j|_inf <= d_com (less both reaches) with each cost neighbour j (none for a
    wingman that took the group leader as its neighbour because it is out of range)."""
    for c, j in enumerate(solve.neighbours.ids if solve.neighbours.range_rows else []):
        pj = solve.predict(j)[:, : config.dims]
        for pt in range(1, config.horizon_steps + 1):
            rng = config.d_com_m - 2.0 * solve.role.margin_axis[pt]
            qp.set_range(c, pt, pj[pt] - rng, pj[pt] + rng)


def fill_step_rows(qp: VehicleQp, solve: VehicleSolve, h_star: float) -> None:
    """(4.20) |p_1 - p_0| <= H* less the robust one-step margin (clamped at 0), when imposed."""
    if math.isfinite(h_star):
        h = max(0.0, h_star - math.sqrt(2.0) * float(np.max(solve.role.margin_axis[1, :2])))
        qp.set_step_radius(solve.x0[:2], h)


def initial_state_outside(config: MmpcConfig, solve: VehicleSolve, known_faces: list[Faces]) -> bool:
    """(4.16) at t = 0: is the measured state outside X (the untightened set)? A speed over the
    limit (by more than initial_speed_tolerance_mps), or a position inside a known obstacle's
    margin: the thesis's problem is then infeasible (how the non-robust variant loses
    feasibility in Case 3, and what the tightening prevents). Checked, not solved: the QP has no
    x_0."""
    d, x0 = config.dims, solve.x0
    speed_tol = INITIAL_STATE_TOL + config.initial_speed_tolerance_mps
    inside_faces = [(a_h, b_h) for a_h, b_h in known_faces if np.all(a_h @ x0[:d] < b_h)]
    return float(np.max(np.abs(x0[d:]))) > solve.max_speed_mps + speed_tol or bool(inside_faces)


def group_sightings(
    config: MmpcConfig, group: Group, states: dict[str, VehicleState]
) -> Callable[[str], bool]:
    """Has a member of the group sensed this obstacle (and are sightings shared)? A group may
    name ids this planner does not fly: they have sensed nothing."""

    def known(ob_id: str) -> bool:
        return config.share_sightings and any(
            ob_id in states[m].sensed for m in group.member_ids if m in states
        )

    return known
