"""Metrics of a formation run and the JSON report (`gcs run --report`).

The runner (over MAVLink) and the batch simulator (in-process) both fill a `Trace` with the
true state of every vehicle on the mission clock; metrics are computed from the truth, never
from the noisy estimates the planner used. Definitions:

- separation: distance between two vehicles; the minimum is taken over the closest approach of
  the straight segments between samples, so a pass between two samples is not missed.
- shape error of a pair (i, j) at time t: the desired relative position is p*_i - p*_j (slots
  of the formation active at t, rotated with the leader's yaw; with `leader.formation_frame:
  course`, with the course over the ground the leading vehicle flew at t). Reported as
  distance error |d_ij - d*_ij| (3-D), horizontal distance error |dh_ij - dh*_ij| and vertical
  error |dz_ij - dz*_ij|, like the paper's Fig. 5 (inter-vehicle distances and heights).
- steady state: the windows where the reference has been constant for `steady_state_settle_s`
  (MissionTimeline.steady_windows); per shape, the maximum over its windows.
- formation error (DESIGN report field): RMS over pairs in the same group of
  |(p_i - p_j) - (p*_i - p*_j)|; `formation_error_rms_m` over all steady windows,
  `formation_error_final_m` at the last sample. A one-vehicle mission (a follower of a virtual
  leader) has no pairs: there it is the slot error.
- slot error: each follower's distance from its slot relative to its group's leader (the
  virtual leader's position, or where the leading vehicle actually is), from
  `steady_state_settle_s` after each change of shape or grouping (formation event, split,
  re-join) on (`slot_error_rms_m`, `slot_error_max_m`); a moving leader does not restart it.
- targets: every waypoint (or group target) held for at least `steady_state_settle_s` (or until
  the end) must be reached; one re-commanded sooner is not counted.
- obstacles: `obstacle_violations` counts straight segments between consecutive samples of a
  vehicle through an obstacle (while it exists) grown by VEHICLE_RADIUS_M: the airframe touched
  it; `obstacle_clearance_min_m` is the least horizontal distance from a vehicle centre to an
  obstacle at its height.
- fallbacks: `planner_fallbacks` counts, by kind, every time a planner could not fly its new
  plan (previous plan's tail, terminal law, hold); `planner_counters` sums what a planner counts
  per step (dmpc_relative: `cost_checks`, `cost_increases` of its per-UAV optimal cost).
- leader path, measured on the vehicle that holds the virtual leader's slot (Liao: UAV 2,
  p_fv = p_f2), whose target is the leader itself: `leader_path_deviation_max_m` is its largest
  distance to the polyline through the waypoints from the first steady window on (before that
  the fleet is still assembling); `waypoint_miss_max_m` is, over all waypoints, the closest it
  came to each waypoint while that waypoint was active (did the fleet get there).
- a formation is "reached" when its steady-state RMS formation error is below the mission's
  `criteria.shape_reached_rms_m`.
- settling: `pair_distance_settle_s` is the first mission time after which every same-group
  pair distance stays within its tolerance of the desired distance |p*_i - p*_j| to the end
  (`criteria.pair_distance_tolerance_m`, default max(2 % of the desired distance, 0.5 m));
  `formation_error_settle_s` likewise for every follower's slot error (tolerance
  `criteria.formation_error_tolerance_m`, default max(2 % of its slot's distance from its
  leader's, 0.5 m)). NaN when the run ends unsettled. Samples of a lost vehicle do not count.
- speed: `max_speed_mps` is each vehicle's largest true ground speed, `max_speed_fleet_mps`
  the largest of them.
- collisions: pairs that come closer than COLLISION_DISTANCE_M (two rotor discs touching).
- leader tracking: with a `leader.trajectory`, `leader_tracking_error_m` (max, rms, final) is the
  distance of the vehicle that should be on it (the vehicle leader, or the one on a virtual
  leader's slot) from the trajectory at each sample (the timetable), and
  `leader_path_deviation_max_m` its largest distance from the trajectory's path (where it goes,
  whenever it gets there: what a path-following planner such as `consensus` is judged by).
- lost vehicles: from the moment a vehicle's link is lost its samples are NaN (what it does is
  not known); it counts in no metric from then on, `vehicles_lost` names it and the criterion
  `no_vehicle_lost` fails.

Every metric is a function of the trajectory; what the machine measured (planner solve times)
is in `timing_metrics`, so two runs of a deterministic mission give equal metrics.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from gcs.mission.schema import Mission
from gcs.mission.timeline import MissionTimeline
from gcs.planners.base import FALLBACK_KINDS

# Two Hummingbird-size quads touch when their centres are 2 x (0.17 m arm + 0.10 m prop radius) apart.
COLLISION_DISTANCE_M = 0.54
VEHICLE_RADIUS_M = COLLISION_DISTANCE_M / 2  # an airframe touches an obstacle this close to it


@dataclass
class Trace:
    vehicle_ids: list[str]
    t_s: list[float] = field(default_factory=list)
    truth_ned_m: list[np.ndarray] = field(default_factory=list)  # each (n, 3)
    truth_velocity_ned_mps: list[np.ndarray] = field(default_factory=list)
    solve_ms: list[float] = field(default_factory=list)
    # Planner fallbacks over the run, by kind (gcs.planners.base.FALLBACK_KINDS).
    fallbacks: dict[str, int] = field(default_factory=dict)
    # What a planner counts per step in its PlannerStepInfo.extra["_counters"] (e.g. dmpc_relative's
    # cost checks and cost increases), summed over the run.
    planner_counters: dict[str, int] = field(default_factory=dict)
    # What a planner saw of its vehicles' controllers per step, PlannerStepInfo.extra["_controller"]
    # = (t_s, {vehicle: (saturated-axes bits, NN weight norm or NaN)}) (reach_mpc): the metrics'
    # saturation windows and NN weight norms.
    controller_log: list[tuple[float, dict[str, tuple[int, float]]]] = field(default_factory=list)

    def count_fallbacks(self, step_fallbacks: dict[str, str]) -> None:
        for kind in step_fallbacks.values():
            self.fallbacks[kind] = self.fallbacks.get(kind, 0) + 1

    def add_planner_step(self, info) -> None:
        """What one planner step (a PlannerStepInfo) adds: its solve time, when it solved
        anything (a stream tick between solves did not), and its fallbacks."""
        if info.solve_ms > 0:
            self.solve_ms.append(info.solve_ms)
        self.count_fallbacks(info.fallbacks)
        counters = info.extra.get("_counters") if isinstance(info.extra, dict) else None
        for name, count in (counters or {}).items():
            self.planner_counters[name] = self.planner_counters.get(name, 0) + int(count)
        ctl = info.extra.get("_controller") if isinstance(info.extra, dict) else None
        if ctl is not None:
            self.controller_log.append((float(ctl[0]), dict(ctl[1])))

    def add(self, t_s: float, positions_ned_m: np.ndarray, velocities_ned_mps: np.ndarray) -> None:
        self.t_s.append(float(t_s))
        self.truth_ned_m.append(np.array(positions_ned_m, dtype=float))
        self.truth_velocity_ned_mps.append(np.array(velocities_ned_mps, dtype=float))


def _segment_min_distance(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Closest approach of relative positions moving linearly from r0 to r1 (rows = pairs)."""
    d = r1 - r0
    dd = np.einsum("ij,ij->i", d, d)
    s = np.where(dd > 0, np.clip(-np.einsum("ij,ij->i", r0, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0), 0.0)
    closest = r0 + s[:, None] * d
    return np.linalg.norm(closest, axis=1)


def _point_to_polyline_m(point: np.ndarray, vertices: np.ndarray) -> float:
    if len(vertices) == 1:
        return float(np.linalg.norm(point - vertices[0]))
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * ab - point, axis=1)))


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def formation_targets(
    timeline: MissionTimeline, ids: list[str], t_s: float, pos: np.ndarray, vel: np.ndarray
):
    """At one sample (positions and velocities (n, 3) of `ids`): the reference; where each vehicle
    should be (its group's anchor plus its slot: a virtual leader's, or where the group's leading
    vehicle actually is); whether it leads its group; its group's index; and its slot's distance
    from its group leader's slot. A course-frame formation's slots turn with the course its
    leading vehicle flies (unknown once it is lost: then the a-priori one)."""
    n = len(ids)
    index_of = {vid: i for i, vid in enumerate(ids)}
    lead = timeline.leader_vehicle
    yaw = None
    if timeline.course_frame and lead is not None and np.all(np.isfinite(vel[index_of[lead], :2])):
        yaw = math.atan2(vel[index_of[lead], 1], vel[index_of[lead], 0])
    ref = timeline.reference(t_s, yaw)
    desired = np.full((n, 3), np.nan)
    leading = np.zeros(n, dtype=bool)
    group_of = np.full(n, -1, dtype=int)
    slot_offset = np.zeros(n)
    for gi, g in enumerate(ref.groups):
        if g.leader_id is None:  # virtual leader: the slot offset from the leader itself
            leader_slot = ref.leader_slot_ned_m
            anchor = ref.leader_position_ned_m - leader_slot
        else:  # a vehicle leader: the slot offset from where that leader actually is
            leader_slot = ref.slots_ned_m[g.leader_id]
            anchor = pos[index_of[g.leader_id]] - leader_slot
            leading[index_of[g.leader_id]] = True
        for vid in g.member_ids:
            if vid in index_of:
                group_of[index_of[vid]] = gi
                desired[index_of[vid]] = anchor + ref.slots_ned_m[vid]
                slot_offset[index_of[vid]] = np.linalg.norm(ref.slots_ned_m[vid] - leader_slot)
    return ref, desired, leading, group_of, slot_offset


def slot_errors_at(timeline: MissionTimeline, ids: list[str], t_s: float, pos: np.ndarray, vel: np.ndarray):
    """(n,) each vehicle's distance from its slot at one sample (the report's slot error); NaN
    for a group's leading vehicle (it has none) and a lost one (NaN position)."""
    _, desired, leading, _, _ = formation_targets(timeline, ids, t_s, pos, vel)
    err = np.linalg.norm(pos - desired, axis=1)
    err[leading] = np.nan
    return err


def compute_metrics(trace: Trace, mission: Mission) -> dict:
    timeline = MissionTimeline(mission)
    ids = trace.vehicle_ids
    n = len(ids)
    t = np.array(trace.t_s)
    if len(t) < 2:
        raise ValueError("the run recorded fewer than two samples; nothing to evaluate")
    pos = np.stack(trace.truth_ned_m)  # (T, n, 3)
    vel = np.stack(trace.truth_velocity_ned_mps)
    alive = np.isfinite(pos).all(axis=2)  # (T, n): False once a vehicle's link is lost
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    pi = np.array([p[0] for p in pairs], dtype=int)
    pj = np.array([p[1] for p in pairs], dtype=int)

    metrics: dict = {"vehicles_lost": [vid for i, vid in enumerate(ids) if not alive[-1, i]]}
    if pairs:
        rel = pos[:, pi, :] - pos[:, pj, :]  # (T, P, 3)
        both = alive[:, pi] & alive[:, pj]  # (T, P)
        seg_min = np.array([_segment_min_distance(rel[k], rel[k + 1]) for k in range(len(t) - 1)])
        seg_min = np.where(both[:-1] & both[1:], seg_min, math.inf)
        metrics["min_separation_m"] = float(seg_min.min())
        closest = seg_min.min(axis=0)
        metrics["min_separation_by_pair_m"] = {
            f"{ids[a]}-{ids[b]}": float(c) for (a, b), c in zip(pairs, closest)
        }
        below = seg_min < COLLISION_DISTANCE_M
        metrics["collisions"] = int(np.sum(below[0]) + np.sum(below[1:] & ~below[:-1]))
    else:
        metrics["min_separation_m"] = math.inf
        metrics["collisions"] = 0
    speeds = np.where(alive, np.linalg.norm(vel, axis=2), np.nan)
    metrics["max_speed_mps"] = {
        vid: float(np.nanmax(speeds[:, i])) if alive[:, i].any() else math.nan for i, vid in enumerate(ids)
    }
    metrics["max_speed_fleet_mps"] = float(np.nanmax(speeds)) if alive.any() else math.nan
    metrics.update(_obstacle_metrics(t, pos, ids, timeline))

    # Desired relative geometry at every sample; pairs count only while in the same group.
    slot_stack = np.empty_like(pos)
    same_group = np.ones((len(t), len(pairs)), dtype=bool)
    desired = np.empty_like(pos)  # where each vehicle should be (the slot error)
    slot_offset = np.zeros((len(t), n))  # how far each slot is from its group leader's
    leading = np.zeros((len(t), n), dtype=bool)  # vehicle leaders of their group at that sample
    for k, tk in enumerate(t):
        ref, desired[k], leading[k], group_of, slot_offset[k] = formation_targets(
            timeline, ids, float(tk), pos[k], vel[k]
        )
        slot_stack[k] = np.stack([ref.slots_ned_m[v] for v in ids])
        if pairs:
            same_group[k] = (group_of[pi] == group_of[pj]) & both[k]

    shape_err_rms = np.zeros(len(t))
    dist_err = horiz_err = vert_err = np.zeros((len(t), 0))
    if pairs:
        rel_des = slot_stack[:, pi, :] - slot_stack[:, pj, :]
        sq = np.where(same_group, np.sum((rel - rel_des) ** 2, axis=2), 0.0)
        shape_err_rms = np.sqrt(np.sum(sq, axis=1) / np.maximum(same_group.sum(axis=1), 1))
        dist_err = np.where(
            same_group, np.abs(np.linalg.norm(rel, axis=2) - np.linalg.norm(rel_des, axis=2)), 0.0
        )
        horiz_err = np.where(
            same_group,
            np.abs(np.linalg.norm(rel[:, :, :2], axis=2) - np.linalg.norm(rel_des[:, :, :2], axis=2)),
            0.0,
        )
        vert_err = np.where(same_group, np.abs(rel[:, :, 2] - rel_des[:, :, 2]), 0.0)
    # Slot error: each vehicle against its slot relative to its group's leader (the leader of a
    # vehicle-led group has none: its own error is its distance to the target, reported below).
    slot_err = np.linalg.norm(pos - desired, axis=2)
    # Settled: at least steady_state_settle_s after the last change of shape or grouping (a
    # moving leader does not reset it: following it is the job).
    shape_changes = timeline.shape_change_times()
    last_change = np.array(shape_changes)[np.searchsorted(shape_changes, t, side="right") - 1]
    settled = t >= last_change + mission.criteria.steady_state_settle_s
    # Only followers count: a group leader (the mission's, or a sub-leader after a split) has no
    # slot error by construction and would dilute the RMS.
    counted = settled[:, None] & ~leading & np.isfinite(slot_err)  # a lost vehicle (or its leader): unknown
    if counted.any():
        metrics["slot_error_rms_m"] = float(np.sqrt(np.mean(slot_err[counted] ** 2)))
        metrics["slot_error_max_m"] = float(np.max(slot_err[counted]))
    else:
        metrics["slot_error_rms_m"] = metrics["slot_error_max_m"] = math.nan

    # Settling times (the module docstring): the first sample from which every counted error stays
    # inside its tolerance.
    c = mission.criteria
    if pairs:
        desired_d = np.linalg.norm(rel_des, axis=2)
        tol = c.pair_distance_tolerance_m
        tol_d = np.maximum(0.02 * desired_d, 0.5) if tol is None else np.full_like(desired_d, tol)
        inside = np.all(~same_group | (dist_err <= tol_d), axis=1)
        metrics["pair_distance_settle_s"] = _settle_time_s(t, inside)
    else:
        metrics["pair_distance_settle_s"] = math.nan
    followers = ~leading & np.isfinite(slot_err)
    if followers.any():
        tol = c.formation_error_tolerance_m
        tol_f = np.maximum(0.02 * slot_offset, 0.5) if tol is None else np.full_like(slot_offset, tol)
        inside = np.all(~followers | (slot_err <= tol_f), axis=1)
        metrics["formation_error_settle_s"] = _settle_time_s(t, inside)
    else:
        metrics["formation_error_settle_s"] = math.nan

    windows = timeline.steady_windows(mission.criteria.steady_state_settle_s)
    in_steady = np.zeros(len(t), dtype=bool)
    per_shape: dict[str, dict] = {}
    for t0, t1, name in windows:
        sel = (t >= t0) & (t < t1)
        if not sel.any():
            continue
        in_steady |= sel
        entry = per_shape.setdefault(
            name,
            {
                "windows_s": [],
                "distance_error_max_m": 0.0,
                "horizontal_distance_error_max_m": 0.0,
                "vertical_distance_error_max_m": 0.0,
                "formation_error_rms_m": 0.0,
                "_sq": [],
                "samples": 0,
            },
        )
        entry["windows_s"].append([t0, t1])
        if pairs:
            entry["distance_error_max_m"] = max(entry["distance_error_max_m"], float(dist_err[sel].max()))
            entry["horizontal_distance_error_max_m"] = max(
                entry["horizontal_distance_error_max_m"], float(horiz_err[sel].max())
            )
            entry["vertical_distance_error_max_m"] = max(
                entry["vertical_distance_error_max_m"], float(vert_err[sel].max())
            )
        entry["_sq"].extend((shape_err_rms[sel] ** 2).tolist())
        entry["samples"] += int(sel.sum())
    for entry in per_shape.values():
        entry["formation_error_rms_m"] = float(math.sqrt(np.mean(entry.pop("_sq"))))
    metrics["steady_state_by_formation"] = per_shape
    tolerance = mission.criteria.shape_reached_rms_m
    metrics["shapes_reached"] = sorted(
        k for k, e in per_shape.items() if e["formation_error_rms_m"] <= tolerance
    )

    def steady_max(arr):
        return float(arr[in_steady].max()) if in_steady.any() and arr.size else math.nan

    metrics["steady_distance_error_max_m"] = steady_max(dist_err)
    metrics["steady_horizontal_distance_error_max_m"] = steady_max(horiz_err)
    metrics["steady_vertical_distance_error_max_m"] = steady_max(vert_err)
    metrics["formation_error_rms_m"] = (
        float(math.sqrt(np.mean(shape_err_rms[in_steady] ** 2))) if in_steady.any() else math.nan
    )
    metrics["formation_error_final_m"] = float(shape_err_rms[-1])
    if not pairs and not leading[-1].all():
        # A lone follower of a virtual leader (Zhao ch. 5): its formation error is its slot error.
        metrics["formation_error_rms_m"] = metrics["slot_error_rms_m"]
        metrics["formation_error_final_m"] = float(np.max(slot_err[-1][~leading[-1]]))

    # Leader path: the vehicle on a step-moving virtual leader's slot, against the polyline of
    # its waypoints (from the first steady window on); targets: how close each vehicle that should
    # reach a point (that vehicle at each waypoint, or each vehicle leader at its target) came to
    # it while it was active.
    first_steady = windows[0][0] if windows else t[-1]
    after = t >= first_steady
    leader = mission.leader
    slot_vehicle = (
        ids.index(leader.slot_of) if leader.type == "virtual" and leader.slot_of is not None else None
    )
    tracker = slot_vehicle if leader.type == "virtual" else ids.index(leader.vehicle)
    if timeline.trajectory is not None and tracker is not None and alive[:, tracker].any():
        reference = np.array([timeline.trajectory.position_ned_m(float(tk)) for tk in t])
        gap = np.linalg.norm(pos[:, tracker] - reference, axis=1)[alive[:, tracker]]
        metrics["leader_tracking_error_m"] = {
            "max": float(gap.max()), "rms": float(np.sqrt(np.mean(gap**2))), "final": float(gap[-1]),
        }  # fmt: skip
        metrics["leader_path_deviation_max_m"] = _trajectory_path_deviation_m(
            pos[alive[:, tracker], tracker], timeline
        )
    else:
        metrics["leader_tracking_error_m"] = {"max": math.nan, "rms": math.nan, "final": math.nan}
    if "leader_path_deviation_max_m" in metrics:
        pass  # a trajectory's path, above
    elif slot_vehicle is not None and leader.waypoints and (after & alive[:, slot_vehicle]).any():
        on_leader_slot = pos[:, slot_vehicle, :]
        waypoints = np.array([w.ned_m for w in leader.waypoints], dtype=float)
        metrics["leader_path_deviation_max_m"] = max(
            _point_to_polyline_m(p, waypoints) for p in on_leader_slot[after & alive[:, slot_vehicle]]
        )
    else:
        metrics["leader_path_deviation_max_m"] = math.nan
    misses = []
    settle_s = mission.criteria.steady_state_settle_s
    for vid, target, t0, t1 in timeline.leader_targets():
        if t1 - t0 < settle_s and t1 < t[-1]:
            continue  # re-commanded before it could be reached (Zhao's case 5): not a miss
        sel = (t >= t0) & (t < t1)
        if sel.any():
            # A vehicle lost before it got there missed it (NaN: the criterion fails).
            gaps = np.linalg.norm(pos[sel, ids.index(vid)] - target, axis=1)
            misses.append(float(np.nanmin(gaps)) if np.isfinite(gaps).any() else math.nan)
    metrics["waypoint_miss_max_m"] = (
        (math.nan if any(math.isnan(m) for m in misses) else max(misses)) if misses else math.nan
    )
    metrics["planner_fallbacks"] = {**dict.fromkeys(FALLBACK_KINDS, 0), **trace.fallbacks}
    metrics["planner_fallbacks"]["total"] = sum(trace.fallbacks.values())
    if trace.controller_log:
        metrics["saturation_windows_s"] = saturation_windows(
            [(t, {v: bits for v, (bits, _) in per.items()}) for t, per in trace.controller_log]
        )
        metrics["nn_weight_norm"] = nn_weight_norms(trace.controller_log)
    metrics["planner_counters"] = dict(trace.planner_counters)
    metrics["criteria"] = evaluate_criteria(metrics, mission, timeline)
    return metrics


def _trajectory_path_deviation_m(positions_ned_m: np.ndarray, timeline: MissionTimeline) -> float:
    """The largest distance from the leader's trajectory taken as a path (where it goes, not when):
    a path-following leader ahead of or behind the timetable is still on it. The path is sampled
    over 1.5 x the mission (a leader ahead of its timetable) and the positions thinned to 2000."""
    trajectory = timeline.trajectory
    assert trajectory is not None, "only a leader on a trajectory has a path to deviate from"
    times = np.linspace(0.0, 1.5 * timeline.duration_s, 4000)
    path = np.array([trajectory.position_ned_m(float(tk)) for tk in times])
    step = max(1, len(positions_ned_m) // 2000)
    return max(_point_to_polyline_m(p, path) for p in positions_ned_m[::step])


def _settle_time_s(t: np.ndarray, inside: np.ndarray) -> float:
    """The first time from which `inside` holds at every later sample (NaN: not at the end)."""
    if not inside[-1]:
        return math.nan
    outside = np.flatnonzero(~inside)
    return float(t[0] if outside.size == 0 else t[outside[-1] + 1])


def timing_metrics(trace: Trace) -> dict:
    """What the machine measured: the planner's solve times (they differ from run to run)."""
    return {
        "planner_solve_ms": {
            "median": _percentile(trace.solve_ms, 50),
            "p95": _percentile(trace.solve_ms, 95),
            "max": float(max(trace.solve_ms)) if trace.solve_ms else math.nan,
        }
    }


def evaluate_criteria(metrics: dict, mission: Mission, timeline: MissionTimeline) -> dict:
    """Each criterion of the mission: limit, measured value, and whether it held."""
    c = mission.criteria
    out: dict[str, dict] = {}

    def check(name: str, limit, value: float, held: bool) -> None:
        out[name] = {"limit": limit, "value": value, "held": bool(held)}

    if c.min_separation_m is not None:
        v = metrics["min_separation_m"]
        check("min_separation_m", c.min_separation_m, v, v >= c.min_separation_m)
    for key in (
        "steady_distance_error_max_m",
        "steady_horizontal_distance_error_max_m",
        "steady_vertical_distance_error_max_m",
    ):
        limit = getattr(c, key)
        if limit is not None:
            v = metrics[key]
            check(key, limit, v, math.isfinite(v) and v <= limit)
    if c.leader_path_error_max_m is not None:
        v = metrics["leader_path_deviation_max_m"]
        check(
            "leader_path_error_max_m",
            c.leader_path_error_max_m,
            v,
            math.isfinite(v) and v <= c.leader_path_error_max_m,
        )
    if timeline.leader_targets():
        v = metrics["waypoint_miss_max_m"]
        check(
            "waypoints_reached", c.waypoint_tolerance_m, v, math.isfinite(v) and v <= c.waypoint_tolerance_m
        )
    for key, measured in (
        ("slot_error_rms_max_m", "slot_error_rms_m"),
        ("slot_error_max_m", "slot_error_max_m"),
    ):
        limit = getattr(c, key)
        if limit is not None:
            v = metrics[measured]
            check(key, limit, v, math.isfinite(v) and v <= limit)
    for key, measured in (
        ("pair_distance_settle_max_s", "pair_distance_settle_s"),
        ("formation_error_settle_max_s", "formation_error_settle_s"),
    ):
        limit = getattr(c, key)
        if limit is not None:
            v = metrics[measured]
            check(key, limit, v, math.isfinite(v) and v <= limit)
    if c.max_speed_max_mps is not None:
        v = metrics["max_speed_fleet_mps"]
        check("max_speed_max_mps", c.max_speed_max_mps, v, math.isfinite(v) and v <= c.max_speed_max_mps)
    if c.planner_fallbacks_max is not None:
        v = metrics["planner_fallbacks"]["total"]
        check("planner_fallbacks_max", c.planner_fallbacks_max, v, v <= c.planner_fallbacks_max)
    if mission.obstacles:
        v = metrics["obstacle_violations"]
        check("no_obstacle_violations", 0, v, v == 0)
    expected_shapes = sorted({name for _, _, name in timeline.steady_windows(c.steady_state_settle_s)})
    check(
        "all_formations_reached",
        expected_shapes,
        metrics["shapes_reached"],
        metrics["shapes_reached"] == expected_shapes,
    )
    check("no_collisions", 0, metrics["collisions"], metrics["collisions"] == 0)
    lost = metrics["vehicles_lost"]
    check("no_vehicle_lost", [], lost, not lost)
    return out


def _obstacle_metrics(t: np.ndarray, pos: np.ndarray, ids: list[str], timeline: MissionTimeline) -> dict:
    """Violations: straight segments between consecutive samples of a vehicle that pass through an
    obstacle (while it exists) grown by the vehicle's radius, i.e. the airframe touches it; the
    clearance: the least horizontal distance from a vehicle centre to an obstacle within its
    altitude range, minus nothing (compare with VEHICLE_RADIUS_M)."""
    violations, touched = 0, set()
    clearance = math.inf
    for obstacle in timeline.obstacles:
        grown = obstacle.shape.inflated(VEHICLE_RADIUS_M)
        exists = t >= obstacle.appears_s
        for n, vid in enumerate(ids):
            track = pos[:, n, :]
            known = np.isfinite(track).all(axis=1)
            for k in range(len(t) - 1):
                if not (exists[k + 1] and known[k] and known[k + 1]):
                    continue
                if grown.segment_intersects(track[k], track[k + 1]):
                    violations += 1
                    touched.add(f"{vid}:{obstacle.id}")
            alt = -track[exists & known, 2]
            near = (alt > obstacle.shape.alt_min_m) & (alt < obstacle.shape.alt_max_m)
            for p in track[exists & known][near]:
                clearance = min(clearance, obstacle.shape.horizontal_distance_m(p))
    return {
        "obstacle_violations": violations,
        "obstacle_violations_by_vehicle": sorted(touched),
        "obstacle_clearance_min_m": clearance,
    }


def criteria_held(metrics: dict) -> bool:
    return all(entry["held"] for entry in metrics["criteria"].values())


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")


def write_report(path: str, report: dict) -> None:
    # JSON has no Infinity/NaN: write them as null so every JSON reader can load the report.
    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    with open(path, "w", encoding="utf-8") as f:
        json.dump(clean(report), f, indent=2, default=_json_default)
        f.write("\n")


# Bits of a controller's saturated axes (vehicles/control/pid.py SAT_*): thrust, pitch moment.
_SAT_BITS = {"thrust": 1, "pitch_moment": 4}


def saturation_windows(log: list[tuple[float, dict[str, int]]]) -> dict[str, dict[str, list[list[float]]]]:
    """Per vehicle and axis, the [start, end] times (s) of the planner steps at which the vehicle
    reported that axis saturated (end = the last such step; one step alone gives [t, t])."""
    out: dict[str, dict[str, list[list[float]]]] = {}
    for vid in sorted({v for _, bits in log for v in bits}):
        per_axis: dict[str, list[list[float]]] = {}
        for axis, bit in _SAT_BITS.items():
            windows: list[list[float]] = []
            was = False
            for t, bits in log:
                on = bool(bits.get(vid, 0) & bit)
                if on and not was:
                    windows.append([round(t, 3), round(t, 3)])
                elif on:
                    windows[-1][1] = round(t, 3)
                was = on
            per_axis[axis] = windows
        out[vid] = per_axis
    return out


def nn_weight_norms(log: list[tuple[float, dict[str, tuple[int, float]]]]) -> dict[str, dict]:
    """Per vehicle whose controller reports an NN weight norm: its maximum over the run, when,
    and the last value (Zhao 2012 Fig. 6.11: the weights stay bounded)."""
    out: dict[str, dict] = {}
    for vid in sorted({v for _, per in log for v in per}):
        series = [(t, per[vid][1]) for t, per in log if vid in per and math.isfinite(per[vid][1])]
        if series:
            t_max, w_max = max(series, key=lambda p: p[1])
            out[vid] = {"max": w_max, "max_t_s": round(t_max, 3), "final": series[-1][1]}
    return out
