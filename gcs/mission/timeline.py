"""The mission's reference as a function of mission time: pure computation, no I/O.

Mission clock: t = 0 when the formation phase starts. At an exact breakpoint the new value
applies (a waypoint with t_s = 20 is active at t = 20). Before t = 0 the t = 0 reference
holds; after the last breakpoint the last one holds (a yaw ramp keeps turning).

Two kinds of leader:
- virtual: a point the fleet follows. With `motion: steps` each waypoint is held from its time
  on (Liao 2014's Table II); with `motion: linear` the leader moves at constant speed from each
  waypoint to the next, arriving at the next one's time (a hand-moved wand, Zhao 2012 ch. 5),
  and holds the last one.
- vehicle: a real vehicle commanded by the GCS. Its waypoints are targets (held, like steps),
  its heading and speed commands are piecewise constant.
Groups: the whole fleet is one group until a split event; from then the event's groups, each
with its own leader, target and slots; a rejoin makes one group again in a named formation.
Obstacles: all the mission's obstacles; `reference(t).obstacles` holds those that exist at t.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from gcs.mission.schema import FormationEvent, Mission, RejoinEvent, SplitEvent
from gcs.obstacles import Cylinder, Prism
from gcs.planners.base import ActiveObstacle, FormationReference, Group
from vehicles.frames import wrap_angle_rad, yaw_rotation


def _active(times_s: list[float], t_s: float) -> int:
    """Index of the entry active at t_s; among equal times the last one wins."""
    return max(bisect.bisect_right(times_s, t_s) - 1, 0)


@dataclass(frozen=True, slots=True)
class _Stretch:
    """A piece of the mission between two breakpoints, with what the reference is there."""

    start_s: float
    end_s: float
    key: tuple | None  # None while the reference changes (a yaw ramp, a moving leader)


@dataclass(frozen=True, slots=True)
class MissionObstacle:
    """An obstacle of the mission file as geometry (gcs.obstacles), with its pop-up time."""

    id: str
    shape: Prism | Cylinder  # not inflated
    sensed: bool
    margin_m: float
    appears_s: float

    def active(self) -> ActiveObstacle:
        return ActiveObstacle(self.id, self.shape, self.sensed, self.margin_m)


@dataclass(frozen=True, slots=True)
class _Grouping:
    """Who flies with whom from `t_s` on: groups as (leader, members, fixed target or None, slots)."""

    t_s: float
    formation: str | None  # the formation after a rejoin; None for a split
    groups: tuple[tuple[str | None, tuple[str, ...], np.ndarray | None, dict[str, np.ndarray]], ...]


class MissionTimeline:
    """Leader path, yaw/heading schedule, formation switches, splits and obstacles of a Mission."""

    def __init__(self, mission: Mission):
        self.mission = mission
        self.duration_s = mission.duration_s
        self.vehicle_ids = mission.vehicle_ids
        leader = mission.leader
        self.leader_vehicle: str | None = leader.vehicle if leader.type == "vehicle" else None
        self._slot_of = leader.slot_of if leader.type == "virtual" else leader.vehicle
        self._linear = leader.type == "virtual" and leader.motion == "linear"
        self.trajectory = leader.trajectory  # gcs.mission.trajectories, or None
        # The formation frame turns with the leading vehicle's course (the report uses the
        # course it flew; a priori, here, the trajectory's).
        self.course_frame = leader.type == "vehicle" and leader.formation_frame == "course"
        if self.trajectory is not None:  # the path is a function of time; no waypoint switches
            self._wp_times_s = [0.0]
            self._wp_ned_m = [self.trajectory.position_ned_m(0.0)]
        elif leader.waypoints:
            self._wp_times_s = [w.t_s for w in leader.waypoints]
            self._wp_ned_m = [np.array(w.ned_m, dtype=float) for w in leader.waypoints]
        else:  # a vehicle leader flown on heading/speed only: it "targets" its own takeoff point
            assert self.leader_vehicle is not None, "a leader without waypoints is a vehicle (schema)"
            spawn = mission.vehicles[self.vehicle_ids.index(self.leader_vehicle)].spawn_ned_m
            self._wp_times_s = [0.0]
            self._wp_ned_m = [np.array([spawn[0], spawn[1], -mission.takeoff_alt_m])]
        if leader.type == "virtual":
            self._yaw_times_s = [y.t_s for y in leader.yaw]
            self._yaw = [(y.yaw_rad, y.rate_radps) for y in leader.yaw]
            self._speed_mps = math.nan
        else:
            heading = leader.heading or []
            self._yaw_times_s = [h.t_s for h in heading] or [0.0]
            self._yaw = [(h.yaw_rad, 0.0) for h in heading] or [(0.0, 0.0)]
            self._speed_mps = math.nan if leader.speed_mps is None else float(leader.speed_mps)
        switches = [e for e in mission.events if isinstance(e, FormationEvent)]
        self._form_times_s = [e.t_s for e in switches]
        self._form_names = [e.formation for e in switches]
        # Slots in the formation frame, in vehicle order so every dict iterates the same way.
        self._slots_m = {
            name: {vid: np.array(f.slots_m[vid], dtype=float) for vid in self.vehicle_ids}
            for name, f in mission.formations.items()
        }
        self._groupings = self._build_groupings(mission)
        self._grouping_times_s = [g.t_s for g in self._groupings]
        self.obstacles: tuple[MissionObstacle, ...] = tuple(
            MissionObstacle(o.id, o.shape(), o.sensed, o.margin_m, o.appears_s) for o in mission.obstacles
        )

    def _build_groupings(self, mission: Mission) -> list[_Grouping]:
        whole: tuple[str | None, tuple[str, ...], np.ndarray | None, dict[str, np.ndarray]] = (
            self.leader_vehicle, tuple(self.vehicle_ids), None, {}
        )  # fmt: skip
        out = [_Grouping(0.0, None, (whole,))]
        for e in mission.events:
            if isinstance(e, SplitEvent):
                groups = tuple(
                    (
                        g.leader,
                        tuple(vid for vid in self.vehicle_ids if vid in g.slots_m),
                        np.array(g.target_ned_m, dtype=float),
                        {vid: np.array(s, dtype=float) for vid, s in g.slots_m.items()},
                    )
                    for g in e.groups
                )
                out.append(_Grouping(e.t_s, None, groups))
            elif isinstance(e, RejoinEvent):
                out.append(_Grouping(e.t_s, e.formation, (whole,)))
        return out

    # ------------------------------------------------------------------ the leader
    def leader_position_ned_m(self, t_s: float) -> np.ndarray:
        if self.trajectory is not None:
            return self.trajectory.position_ned_m(t_s)
        k = _active(self._wp_times_s, t_s)
        if self._linear and k + 1 < len(self._wp_times_s) and t_s >= self._wp_times_s[0]:
            t0, t1 = self._wp_times_s[k], self._wp_times_s[k + 1]
            s = (t_s - t0) / (t1 - t0)
            return self._wp_ned_m[k] + s * (self._wp_ned_m[k + 1] - self._wp_ned_m[k])
        return self._wp_ned_m[k].copy()

    def leader_velocity_ned_mps(self, t_s: float) -> np.ndarray:
        if self.trajectory is not None:
            return self.trajectory.velocity_ned_mps(t_s)
        k = _active(self._wp_times_s, t_s)
        if self._linear and k + 1 < len(self._wp_times_s) and t_s >= self._wp_times_s[0]:
            t0, t1 = self._wp_times_s[k], self._wp_times_s[k + 1]
            return (self._wp_ned_m[k + 1] - self._wp_ned_m[k]) / (t1 - t0)
        return np.zeros(3)

    def leader_path_ned_m(self, samples: int = 400) -> np.ndarray:
        """The leader's path to draw, (K, 3): its waypoints, or its trajectory sampled over the mission."""
        if self.trajectory is None:
            return np.array(self._wp_ned_m, dtype=float)
        times = np.linspace(0.0, self.duration_s, samples)
        return np.array([self.trajectory.position_ned_m(float(t)) for t in times])

    def leader_acceleration_ned_mps2(self, t_s: float) -> np.ndarray:
        if self.trajectory is not None:
            return self.trajectory.acceleration_ned_mps2(t_s)
        return np.zeros(3)

    def leader_yaw_rad(self, t_s: float) -> float:
        if self.course_frame and self.trajectory is not None:
            v = self.trajectory.velocity_ned_mps(t_s)
            if math.hypot(v[0], v[1]) > 0.0:
                return math.atan2(v[1], v[0])
        k = _active(self._yaw_times_s, t_s)
        yaw_rad, rate_radps = self._yaw[k]
        start_s = self._yaw_times_s[k]
        return wrap_angle_rad(yaw_rad + rate_radps * (max(t_s, start_s) - start_s))

    def formation_name(self, t_s: float) -> str:
        """The formation flown at t: the last formation event or rejoin; a split keeps the name of
        the formation it split from (the groups' own slots apply then)."""
        k = _active(self._form_times_s, t_s)
        name, last_form_s = self._form_names[k], self._form_times_s[k]
        for g in self._groupings:
            if g.formation is not None and last_form_s < g.t_s <= t_s:
                name = g.formation
        return name

    def _grouping(self, t_s: float) -> _Grouping:
        return self._groupings[_active(self._grouping_times_s, t_s)]

    # ------------------------------------------------------------------ the reference
    def reference(self, t_s: float, yaw_rad: float | None = None) -> FormationReference:
        """Slots rotated into NED by the leader's yaw: the formation frame turns with the
        leader (psi_f = psi_v, gamma_f = 0; Liao 2014, docs/methods/liao2014_potential_field.md §3.5).
        `yaw_rad`: the frame's yaw instead (the report: the course a course-frame leader flew)."""
        yaw_rad = self.leader_yaw_rad(t_s) if yaw_rad is None else wrap_angle_rad(yaw_rad)
        name = self.formation_name(t_s)
        rotation = yaw_rotation(yaw_rad)
        leader_position = self.leader_position_ned_m(t_s)
        grouping = self._grouping(t_s)
        groups: tuple[Group, ...]
        if len(grouping.groups) == 1:
            slots = {vid: rotation @ slot for vid, slot in self._slots_m[name].items()}
            groups = (Group(self.leader_vehicle, tuple(self.vehicle_ids), leader_position),)
        else:
            slots, groups_list = {}, []
            for leader_id, members, target, group_slots in grouping.groups:
                assert target is not None, "every group of a split has its target"
                slots.update({vid: rotation @ group_slots[vid] for vid in members})
                groups_list.append(Group(leader_id, members, target.copy()))
            groups = tuple(groups_list)
        leader_slot = slots[self._slot_of].copy() if self._slot_of is not None else np.zeros(3)
        return FormationReference(
            leader_position_ned_m=leader_position,
            leader_yaw_rad=yaw_rad,
            slots_ned_m=slots,
            leader_slot_ned_m=leader_slot,
            formation_name=name,
            leader_velocity_ned_mps=self.leader_velocity_ned_mps(t_s),
            leader_acceleration_ned_mps2=self.leader_acceleration_ned_mps2(t_s),
            leader_speed_mps=self._speed_mps,
            groups=groups,
            obstacles=tuple(o.active() for o in self.obstacles if o.appears_s <= t_s),
        )

    def targets_ned_m(self, t_s: float) -> dict[str, np.ndarray]:
        """Where each vehicle should be for a VIRTUAL leader: p_v + p_fi - p_fv (the zero of
        Liao's V^t, (14)). A vehicle-led group's members are placed relative to its leader's
        target here (where they end up once the leader has arrived)."""
        ref = self.reference(t_s)
        out = {}
        for g in ref.groups:
            base = ref.slots_ned_m[g.leader_id] if g.leader_id is not None else ref.leader_slot_ned_m
            for vid in g.member_ids:
                out[vid] = g.target_ned_m + ref.slots_ned_m[vid] - base
        return out

    def leader_targets(self) -> list[tuple[str, np.ndarray, float, float]]:
        """(vehicle, target, from, until) for every vehicle that should reach a point: the vehicle
        on a step-moving virtual leader's slot at each waypoint, or each vehicle leader (the
        mission's, or a group's after a split) at its target."""
        out: list[tuple[str, np.ndarray, float, float]] = []
        wp_ends = [*self._wp_times_s[1:], math.inf]
        if not self.mission.leader.waypoints:  # heading/speed or a trajectory: no point to reach
            return out
        if self.leader_vehicle is None:
            if self._slot_of is not None and not self._linear:
                for wp, t0, t1 in zip(self._wp_ned_m, self._wp_times_s, wp_ends, strict=True):
                    out.append((self._slot_of, wp, t0, t1))
            return out
        ends = [*self._grouping_times_s[1:], math.inf]
        for grouping, end in zip(self._groupings, ends, strict=True):
            if len(grouping.groups) == 1:
                for wp, t0, t1 in zip(self._wp_ned_m, self._wp_times_s, wp_ends, strict=True):
                    start, stop = max(t0, grouping.t_s), min(t1, end)
                    if start < stop:
                        out.append((self.leader_vehicle, wp, start, stop))
            else:
                for leader_id, _members, target, _slots in grouping.groups:
                    assert leader_id is not None and target is not None, "a split group has a leader vehicle"
                    out.append((leader_id, target, grouping.t_s, end))
        return out

    def shape_change_times(self) -> list[float]:
        """0 and every formation event, split and re-join: where the desired geometry jumps."""
        return sorted({0.0, *self._form_times_s, *self._grouping_times_s})

    def change_times(self) -> list[float]:
        """Every instant in [0, duration_s] where the reference may change: waypoint switches,
        yaw segment starts, formation events, splits, rejoins and pop-ups, sorted and unique.
        t = 0 is included (the reference is first set there); a yaw ramp or a moving leader
        changes in between too, see steady_windows."""
        times = {
            *self._wp_times_s,
            *self._yaw_times_s,
            *self._form_times_s,
            *self._grouping_times_s,
            *(o.appears_s for o in self.obstacles),
            0.0,
        }
        return sorted(t for t in times if 0.0 <= t <= self.duration_s)

    def steady_windows(self, settle_s: float) -> list[tuple[float, float, str]]:
        """Intervals [t0, t1) where the reference (leader position, yaw, formation, groups) has
        been constant for at least settle_s, each with its formation name."""
        if settle_s < 0:
            raise ValueError("settle_s must be >= 0")
        windows = []
        for stretch in self._constant_stretches():
            start_s = stretch.start_s + settle_s
            if stretch.key is not None and start_s < stretch.end_s:
                windows.append((start_s, stretch.end_s, stretch.key[-1]))
        return windows

    def _constant_stretches(self) -> list[_Stretch]:
        """Pieces between breakpoints, neighbours with an identical reference merged."""
        bounds = [t for t in self.change_times() if t < self.duration_s] + [self.duration_s]
        merged: list[_Stretch] = []
        for start_s, end_s in zip(bounds[:-1], bounds[1:], strict=True):
            key = self._reference_key(start_s)
            if merged and key is not None and merged[-1].key == key:
                merged[-1] = _Stretch(merged[-1].start_s, end_s, key)
            else:
                merged.append(_Stretch(start_s, end_s, key))
        return merged

    def _reference_key(self, t_s: float) -> tuple | None:
        yaw_rad, rate_radps = self._yaw[_active(self._yaw_times_s, t_s)]
        if rate_radps != 0.0 or np.any(self.leader_velocity_ned_mps(t_s) != 0.0):
            return None
        position = tuple(self.leader_position_ned_m(t_s).tolist())
        grouping = _active(self._grouping_times_s, t_s)
        return (position, wrap_angle_rad(yaw_rad), grouping, self.formation_name(t_s))
