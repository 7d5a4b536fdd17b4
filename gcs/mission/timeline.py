"""The mission's reference as a function of mission time: pure computation, no I/O.

Mission clock: t = 0 when the formation phase starts. At an exact breakpoint the new value
applies (a waypoint with t_s = 20 is active at t = 20). Before t = 0 the t = 0 reference
holds; after the last breakpoint the last one holds (a yaw ramp keeps turning).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from gcs.mission.schema import FormationEvent, Mission
from gcs.planners.base import FormationReference
from vehicles.frames import wrap_angle_rad, yaw_rotation


def _active(times_s: list[float], t_s: float) -> int:
    """Index of the entry active at t_s; among equal times the last one wins."""
    return max(bisect.bisect_right(times_s, t_s) - 1, 0)


@dataclass(frozen=True, slots=True)
class _Stretch:
    """A piece of the mission between two breakpoints, with what the reference is there."""

    start_s: float
    end_s: float
    key: tuple | None  # None while the yaw ramps: the reference is changing


class MissionTimeline:
    """Virtual-leader path, yaw schedule and formation switches of a validated Mission."""

    def __init__(self, mission: Mission):
        self.mission = mission
        self.duration_s = mission.duration_s
        self.vehicle_ids = mission.vehicle_ids
        leader = mission.leader
        self._slot_of = leader.slot_of
        self._wp_times_s = [w.t_s for w in leader.waypoints]
        self._wp_ned_m = [np.array(w.ned_m, dtype=float) for w in leader.waypoints]
        self._yaw_times_s = [y.t_s for y in leader.yaw]
        self._yaw = [(y.yaw_rad, y.rate_radps) for y in leader.yaw]
        switches = [e for e in mission.events if isinstance(e, FormationEvent)]
        self._form_times_s = [e.t_s for e in switches]
        self._form_names = [e.formation for e in switches]
        # Slots in the formation frame, in vehicle order so every dict iterates the same way.
        self._slots_m = {
            name: {vid: np.array(f.slots_m[vid], dtype=float) for vid in self.vehicle_ids}
            for name, f in mission.formations.items()
        }

    def leader_position_ned_m(self, t_s: float) -> np.ndarray:
        return self._wp_ned_m[_active(self._wp_times_s, t_s)].copy()

    def leader_yaw_rad(self, t_s: float) -> float:
        k = _active(self._yaw_times_s, t_s)
        yaw_rad, rate_radps = self._yaw[k]
        start_s = self._yaw_times_s[k]
        return wrap_angle_rad(yaw_rad + rate_radps * (max(t_s, start_s) - start_s))

    def formation_name(self, t_s: float) -> str:
        return self._form_names[_active(self._form_times_s, t_s)]

    def reference(self, t_s: float) -> FormationReference:
        """Slots rotated into NED by the leader's yaw: the formation frame turns with the
        leader (psi_f = psi_v, gamma_f = 0; Liao 2014, docs/methods/liao2014_potential_field.md §3.5)."""
        yaw_rad = self.leader_yaw_rad(t_s)
        name = self.formation_name(t_s)
        rotation = yaw_rotation(yaw_rad)
        slots = {vid: rotation @ slot for vid, slot in self._slots_m[name].items()}
        return FormationReference(
            leader_position_ned_m=self.leader_position_ned_m(t_s),
            leader_yaw_rad=yaw_rad,
            slots_ned_m=slots,
            leader_slot_ned_m=slots[self._slot_of].copy(),
            formation_name=name,
        )

    def targets_ned_m(self, t_s: float) -> dict[str, np.ndarray]:
        """Where each vehicle should be: p_v + p_fi - p_fv (the zero of Liao's V^t, (14))."""
        ref = self.reference(t_s)
        offset = ref.leader_position_ned_m - ref.leader_slot_ned_m
        return {vid: offset + slot for vid, slot in ref.slots_ned_m.items()}

    def change_times(self) -> list[float]:
        """Every instant in [0, duration_s] where the reference may change: waypoint switches,
        yaw segment starts and formation events, sorted and unique. t = 0 is included (the
        reference is first set there); a yaw ramp changes in between too, see steady_windows."""
        times = {*self._wp_times_s, *self._yaw_times_s, *self._form_times_s, 0.0}
        return sorted(t for t in times if 0.0 <= t <= self.duration_s)

    def steady_windows(self, settle_s: float) -> list[tuple[float, float, str]]:
        """Intervals [t0, t1) where the reference (leader position, yaw, formation) has been
        constant for at least settle_s, each with its formation name."""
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
        if rate_radps != 0.0:
            return None
        position = tuple(self.leader_position_ned_m(t_s).tolist())
        return (position, wrap_angle_rad(yaw_rad), self.formation_name(t_s))
