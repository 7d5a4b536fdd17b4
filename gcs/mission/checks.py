"""Checks of a mission that need several sections at once (vehicle ids used in formations, event
names, spacing, obstacles against every point of the mission), on plain data: the loader runs
them even when other fields are broken and reports every problem with its own field path.
Lenient: a piece that is malformed is skipped here (pydantic reports it), so a broken section
does not cascade into false problems elsewhere.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from gcs.mission.failsafe import failsafe_problems
from gcs.mission.fields import (
    VEHICLE_ID_PATTERN,
    Loc,
)
from gcs.mission.fields import as_map as _map
from gcs.mission.fields import num as _num
from gcs.mission.fields import seq as _seq
from gcs.mission.fields import unknown_vehicle as _unknown
from gcs.obstacles import Cylinder, Prism
from gcs.planners import PLANNERS, planner_config

MAX_VEHICLES = 250  # sysids 1..250; 255 is the GCS
MIN_SPACING_M = 1.0  # closer spawns/slots are certainly a typo (and a collision)
MAX_OBSTACLE_CHECKS = 200_000  # target-in-obstacle checks (a few s); the shipped missions need < 1k


def _vec3(value: Any) -> np.ndarray | None:
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(_num(x) is not None for x in value):
        return np.array(value, dtype=float)
    return None


def _vehicle_ids(vehicles: Any) -> list[str] | None:
    """Ids of a well-formed vehicle list, else None (then id references are not checked)."""
    if not isinstance(vehicles, (list, tuple)) or not vehicles:
        return None
    ids = [_map(v).get("id") for v in vehicles]
    return [i for i in ids if isinstance(i, str)] if all(isinstance(i, str) for i in ids) else None


def _too_close(points: dict[Any, np.ndarray]) -> list[tuple[Any, Any, float]]:
    """(later key, earlier key, gap) for every pair closer than MIN_SPACING_M (vectorised:
    250 vehicles make 31k pairs)."""
    if not 2 <= len(points) <= MAX_VEHICLES:
        return []  # more than MAX_VEHICLES: refused elsewhere (and n^2 gaps would not fit in memory)
    keys = list(points)
    xyz = np.array([points[k] for k in keys])
    gaps = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=-1)
    later, earlier = np.nonzero(np.tril(gaps < MIN_SPACING_M, k=-1))
    return [(keys[i], keys[j], float(gaps[i, j])) for i, j in zip(later, earlier, strict=True)]


def _check_vehicles(vehicles: Any):
    seen: dict[str, int] = {}
    spawns: dict[int, np.ndarray] = {}
    for k, v in enumerate(_seq(vehicles)):
        vid, spawn = _map(v).get("id"), _vec3(_map(v).get("spawn_ned_m"))
        if isinstance(vid, str):
            if vid in seen:
                yield ("vehicles", k, "id"), f"duplicate vehicle id {vid!r} (also vehicles.{seen[vid]})"
            seen.setdefault(vid, k)
        if spawn is not None:
            spawns[k] = spawn
        if _map(v).get("type") == "quad" and _map(v).get("plane_model") is not None:
            yield (
                ("vehicles", k, "plane_model"),
                "plane_model is for planes (type: plane); a quad flies its airframe: and controller:",
            )
    names = [_map(v).get("id") for v in _seq(vehicles)]
    for k, j, gap_m in _too_close(spawns):
        yield (
            ("vehicles", k, "spawn_ned_m"),
            f"{gap_m:.2f} m from the spawn of {names[j]} (vehicles.{j}); spawns must be at least "
            f"{MIN_SPACING_M:g} m apart",
        )


def _check_formations(formations: Any, ids: list[str] | None):
    for name, formation in _map(formations).items():
        slots = _map(formation).get("slots_m")
        if not isinstance(slots, Mapping):
            continue  # missing or malformed: pydantic reports it
        loc = ("formations", name, "slots_m")
        if ids is not None:
            for vid in slots:
                if vid not in ids:
                    yield (*loc, vid), _unknown(vid, ids)
            for vid in ids:
                # an invalid id is reported once, at the vehicle, not again in every formation
                if vid not in slots and re.fullmatch(VEHICLE_ID_PATTERN, vid):
                    yield (*loc, vid), "missing slot: every vehicle needs a slot in every formation"
        placed = {vid: p for vid, p in ((vid, _vec3(slot)) for vid, slot in slots.items()) if p is not None}
        for vid, other_id, gap_m in _too_close(placed):
            yield (
                (*loc, vid),
                f"{gap_m:.2f} m from the slot of {other_id}; slots must be at least "
                f"{MIN_SPACING_M:g} m apart",
            )


def _check_times(items: Any, loc: Loc):
    """Schedule times: the first at 0, then strictly increasing."""
    previous = None
    for k, item in enumerate(_seq(items)):
        t_s = _num(_map(item).get("t_s"))
        if t_s is None:
            continue
        if k == 0 and t_s != 0.0:
            yield (*loc, 0, "t_s"), f"the first entry must be at t_s = 0, got {t_s:g}"
        if previous is not None and t_s <= previous:
            yield (*loc, k, "t_s"), f"times must strictly increase: {t_s:g} after {previous:g}"
        previous = t_s


def _check_leader(leader: Any, ids: list[str] | None):
    leader = _map(leader)
    key = "vehicle" if leader.get("type") == "vehicle" else "slot_of"
    who = leader.get(key)
    if ids is not None and isinstance(who, str) and who not in ids:
        yield ("leader", key), _unknown(who, ids)
    yield from _check_times(leader.get("waypoints"), ("leader", "waypoints"))
    yield from _check_times(leader.get("yaw"), ("leader", "yaw"))
    yield from _check_times(leader.get("heading"), ("leader", "heading"))


def _check_planner_fleet(planner: Any, leader: Any, vehicles: Any, events: Any):
    """The planner, the leader kind, the vehicle types and the events must go together (each
    planner's config declares what it flies and how it is led)."""
    kind = _map(planner).get("type")
    if not isinstance(kind, str) or kind not in PLANNERS:
        return
    config = planner_config(kind)
    leader = _map(leader)
    wanted = config.leader_type
    if leader.get("type") in ("vehicle", "virtual") and leader.get("type") != wanted:
        yield ("leader", "type"), f"planner {kind} needs a {wanted} leader (leader.type: {wanted})"
    elif leader.get("type") == wanted:
        yield from config.leader_problems(leader)
    flies = " and ".join(f"{t}s" for t in config.vehicle_types)
    for k, v in enumerate(_seq(vehicles)):
        t = _map(v).get("type")
        if t in ("quad", "plane") and t not in config.vehicle_types:
            yield ("vehicles", k, "type"), f"planner {kind} flies {flies}, not {t}s"
    if not config.can_split:
        splitters = ", ".join(name for name in PLANNERS if planner_config(name).can_split)
        for k, e in enumerate(_seq(events)):
            if _map(e).get("type") in ("split", "rejoin"):
                yield (
                    ("events", k, "type"),
                    f"planner {kind} cannot split a formation ({splitters} can)",
                )


def _check_planner(planner: Any, ids: list[str] | None, leader: Any = None):
    planner = _map(planner)
    kind = planner.get("type")
    if isinstance(kind, str) and kind in PLANNERS:
        yield from planner_config(kind).mission_problems(planner, ids)
        yield from planner_config(kind).fleet_problems(planner, _map(leader), ids)


def _check_split(event: Mapping, k: int, ids: list[str] | None):
    owner: dict[str, int] = {}
    for g, group in enumerate(_seq(event.get("groups"))):
        group = _map(group)
        loc = ("events", k, "groups", g)
        slots = _map(group.get("slots_m"))
        leader = group.get("leader")
        if isinstance(leader, str) and slots and leader not in slots:
            yield (*loc, "leader"), f"the group leader {leader!r} must be one of the group's slots_m"
        for vid in slots:
            if ids is not None and vid not in ids:
                yield (*loc, "slots_m", vid), _unknown(vid, ids)
            elif vid in owner:
                yield (*loc, "slots_m", vid), f"{vid} is already in group {owner[vid]}"
            owner.setdefault(vid, g)
        placed = {vid: p for vid, p in ((vid, _vec3(slot)) for vid, slot in slots.items()) if p is not None}
        for vid, other_id, gap_m in _too_close(placed):
            yield (
                (*loc, "slots_m", vid),
                f"{gap_m:.2f} m from the slot of {other_id}; slots must be at least "
                f"{MIN_SPACING_M:g} m apart",
            )
    if ids is not None and owner:
        left = [vid for vid in ids if vid not in owner]
        if left:
            yield ("events", k, "groups"), f"every vehicle must be in a group: {', '.join(left)} is in none"


def _check_events(
    events: Any, formation_names: list[str] | None, duration_s: float | None, ids: list[str] | None = None
):
    previous, initial, split = None, False, False
    for k, event in enumerate(_seq(events)):
        event = _map(event)
        t_s = _num(event.get("t_s"))
        if t_s is not None:
            if duration_s is not None and t_s > duration_s:
                yield ("events", k, "t_s"), f"after the end of the mission (duration_s = {duration_s:g})"
            if previous is not None and t_s < previous:
                yield ("events", k, "t_s"), f"events must be in time order: {t_s:g} after {previous:g}"
            previous = t_s
        if event.get("type") == "split":
            yield from _check_split(event, k, ids)
            split = True
        if event.get("type") == "rejoin":
            if not split:
                yield ("events", k, "type"), "a rejoin needs an earlier split"
            split = False
        if event.get("type") not in ("formation", "rejoin"):
            continue
        initial = initial or t_s == 0.0
        name = event.get("formation")
        if formation_names is not None and isinstance(name, str) and name not in formation_names:
            yield (
                ("events", k, "formation"),
                f"unknown formation {name!r}; formations: {', '.join(formation_names)}",
            )
    if isinstance(events, (list, tuple)) and not initial:
        yield ("events",), "no formation event at t_s = 0: the initial shape must be set at t_s = 0"


def _obstacle_shapes(obstacles: Any) -> list[tuple[int, str, Any]]:
    """(index, id, inflated shape) of every well-formed obstacle (malformed ones: pydantic reports them)."""
    shapes = []
    for k, o in enumerate(_seq(obstacles)):
        o = _map(o)
        alt = o.get("alt_range_m")
        margin = _num(o.get("margin_m", 0.3))
        if not (isinstance(alt, (list, tuple)) and len(alt) == 2) or margin is None or margin < 0:
            continue
        shape: Prism | Cylinder
        try:
            if o.get("type") == "prism":
                shape = Prism(np.array(o.get("vertices_ne_m"), dtype=float), float(alt[0]), float(alt[1]))
            elif o.get("type") == "cylinder":
                radius_m = float(o.get("radius_m"))  # type: ignore[arg-type]  # None: TypeError, skipped
                shape = Cylinder(np.array(o.get("center_ne_m"), dtype=float), radius_m, *map(float, alt))
            else:
                continue
            # Inside the try: a huge margin (refused by its range) can make the grown polygon degenerate.
            shapes.append((k, str(o.get("id")), shape.inflated(margin)))
        except (TypeError, ValueError, np.linalg.LinAlgError):
            continue
    return shapes


def _mission_points(data: Mapping) -> list[tuple[Loc, str, np.ndarray, np.ndarray | None]]:
    """(field path, what, point, end of segment or None) of every start and target of the mission."""
    points: list = []
    takeoff = _num(data.get("takeoff_alt_m", 5.0)) or 5.0
    for k, v in enumerate(_seq(data.get("vehicles"))):
        spawn = _vec3(_map(v).get("spawn_ned_m"))
        if spawn is not None:
            top = spawn + np.array([0.0, 0.0, -takeoff])
            points.append(
                (
                    ("vehicles", k, "spawn_ned_m"),
                    f"the start (and takeoff column) of {_map(v).get('id')}",
                    spawn,
                    top,
                )
            )
    leader = _map(data.get("leader"))
    formations = _map(data.get("formations"))
    slots_by_formation = {
        name: {
            vid: p
            for vid, p in ((vid, _vec3(x)) for vid, x in _map(_map(f).get("slots_m")).items())
            if p is not None
        }
        for name, f in formations.items()
    }
    origin_id = leader.get("vehicle") if leader.get("type") == "vehicle" else leader.get("slot_of")
    for k, w in enumerate(_seq(leader.get("waypoints"))):
        target = _vec3(_map(w).get("ned_m"))
        if target is None:
            continue
        if len(points) > MAX_OBSTACLE_CHECKS:
            break  # the caller refuses this many (building them all could take minutes)
        points.append((("leader", "waypoints", k, "ned_m"), "a leader waypoint", target, None))
        for name, slots in slots_by_formation.items():
            base = slots.get(origin_id, np.zeros(3)) if isinstance(origin_id, str) else np.zeros(3)
            for vid, slot in slots.items():
                if vid != origin_id:
                    # Unrotated slots: the formations of the target-led planners do not turn.
                    points.append(
                        (
                            ("leader", "waypoints", k, "ned_m"),
                            f"{vid}'s target in formation {name}",
                            target + slot - base,
                            None,
                        )
                    )
    for k, e in enumerate(_seq(data.get("events"))):
        for g, group in enumerate(_seq(_map(e).get("groups"))):
            group = _map(group)
            target = _vec3(group.get("target_ned_m"))
            slots = {
                vid: p
                for vid, p in ((vid, _vec3(x)) for vid, x in _map(group.get("slots_m")).items())
                if p is not None
            }
            if target is None:
                continue
            leader_id = group.get("leader")
            base = slots.get(leader_id, np.zeros(3)) if isinstance(leader_id, str) else np.zeros(3)
            for vid, slot in slots.items():
                points.append(
                    (
                        ("events", k, "groups", g, "target_ned_m"),
                        f"{vid}'s target in this group",
                        target + slot - base,
                        None,
                    )
                )
    return points


def _check_obstacles(data: Mapping):
    seen: dict[str, int] = {}
    for k, o in enumerate(_seq(data.get("obstacles"))):
        oid = _map(o).get("id")
        if isinstance(oid, str):
            if oid in seen:
                yield ("obstacles", k, "id"), f"duplicate obstacle id {oid!r} (also obstacles.{seen[oid]})"
            seen.setdefault(oid, k)
    shapes = _obstacle_shapes(data.get("obstacles"))
    if not shapes:
        return
    points = _mission_points(data)
    if len(points) * len(shapes) > MAX_OBSTACLE_CHECKS:
        yield (
            ("obstacles",),
            f"too many targets to check against the obstacles (over {len(points)} waypoint/slot targets "
            f"x {len(shapes)} obstacles; at most {MAX_OBSTACLE_CHECKS}): fewer waypoints or formations",
        )
        return
    for loc, what, p0, p1 in points:
        for k, oid, shape in shapes:
            hit = shape.segment_intersects(p0, p1) if p1 is not None else shape.contains(p0)
            if hit:
                yield loc, f"{what} lies inside obstacle {oid!r} (obstacles.{k}, grown by its margin_m)"


def cross_field_problems(data: Mapping) -> list[tuple[Loc, str]]:
    """Problems that involve several fields, each as (field path, message)."""
    data = _map(data)
    ids = _vehicle_ids(data.get("vehicles"))
    formations = data.get("formations")
    names = [n for n in formations if isinstance(n, str)] if isinstance(formations, Mapping) else None
    duration_s = _num(data.get("duration_s"))
    duration_s = duration_s if duration_s is not None and duration_s > 0 else None
    return [
        *_check_vehicles(data.get("vehicles")),
        *_check_formations(formations, ids),
        *_check_leader(data.get("leader"), ids),
        *_check_planner(data.get("planner"), ids, data.get("leader")),
        *_check_planner_fleet(
            data.get("planner"), data.get("leader"), data.get("vehicles"), data.get("events")
        ),
        *_check_events(data.get("events"), names, duration_s, ids),
        *_check_obstacles(data),
        *failsafe_problems(data),
        *_check_min_vehicles(data.get("min_vehicles"), ids),
    ]


def _check_min_vehicles(value, ids) -> list[tuple[Loc, str]]:
    n = _num(value)
    if n is None or ids is None or n <= len(ids):
        return []
    return [(("min_vehicles",), f"min_vehicles ({n:g}) is more than the mission's {len(ids)} vehicles")]
