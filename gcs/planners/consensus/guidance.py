"""Zhu 2017's path guidance: the tracking orders that enter the consensus as reference states.

Method note: docs/methods/zhu2017_consensus.md section 2, eqs. (13), (15), (17) (their forms
are reconstructions: the paper's equations are lost, its prose survives):
- vertical (13): theta_ref = gamma_path - (k_P dz + k_I int dz dt + k_D dz'), dz the height above
  the plane's offset path (positive above, the paper's sign); gamma_path, the path's own climb
  angle, is the vertical counterpart of the line's course psi_0 (ours);
- flat (15): psi_ref = psi_path - (k_P dd + k_I int dd dt + k_D dd'), dd the cross-track error
  (positive right of the path); psi_path the line's course psi_0 or, on an arc, the tangent at
  the plane (the paper integrates psi_c +- int V_i / R_i dt from the circle's entry: the same
  course on the circle, without drift), led on an arc by the course loop's lag (heading_lead_s x
  the arc's turn rate, ours); the correction is limited to +-max_intercept_rad;
- speed (17): V_i_ref = V_ref on a line and V_ref R_i / R on the circle and on a turn's arc
  (R_i = R - lambda y: the outer plane faster), i.e. V_ref (1 - kappa y) with kappa = lambda / R.
The integrators run only near the path and while their PID output is not at its limit
(anti-windup). Per-plane state: the two integrators and the piece of the path it flies
(`PathFollower`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from gcs.mission.route import RouteSegment
from gcs.planners.consensus.path import PathPoint, locate


@dataclass(slots=True)
class Pid:
    """u = kp e + ki int e dt + kd e', saturated at +-limit. The integral runs only within
    `zone` of the path and while the output is not saturated (anti-windup: an approach from tens
    of metres away would otherwise wind it up and overshoot)."""

    kp: float
    ki: float
    kd: float
    limit: float
    zone: float
    integral: float = 0.0

    def update(self, error: float, error_rate: float, dt_s: float) -> float:
        u = self.kp * error + self.ki * self.integral + self.kd * error_rate
        if abs(error) < self.zone and abs(u) < self.limit:
            self.integral += error * dt_s
        return min(max(u, -self.limit), self.limit)


@dataclass(frozen=True, slots=True)
class References:
    """One plane's reference states (Zhu's tracking orders) and the path point they came from."""

    pitch_rad: float
    heading_rad: float
    airspeed_mps: float
    point: PathPoint


class PathFollower:
    """One plane on the path: the piece it flies and its two guidance PIDs.

    The path is read at the plane's formation reference point rho_iF (consensus.py): the offset
    path's cross-track error there is the plane's, and its altitude is taken level with the
    formation's reference point, so on a slope the formation stays level (a rigid shape) instead
    of each plane following the slope at its own place along the path (ours)."""

    def __init__(self, segments: Sequence[RouteSegment], config) -> None:
        self.segments = segments
        self.index = 0
        c = config
        self.vertical = Pid(
            c.vertical_kp_rad_per_m, c.vertical_ki_rad_per_m_s, c.vertical_kd_rad_per_mps,
            c.max_pitch_rad, c.integral_zone_m,
        )  # fmt: skip
        self.lateral = Pid(
            c.lateral_kp_rad_per_m, c.lateral_ki_rad_per_m_s, c.lateral_kd_rad_per_mps,
            c.max_intercept_rad, c.integral_zone_m,
        )  # fmt: skip
        self.reference_speed_mps = c.reference_speed_mps
        self.heading_lead_s = c.heading_lead_s

    def here(self, position_ned_m, velocity_ned_mps) -> PathPoint:
        """The piece it flies, seen from a point (without moving on)."""
        return locate(self.segments[self.index], position_ned_m, velocity_ned_mps)

    def point(self, position_ned_m, velocity_ned_mps) -> PathPoint:
        """The path seen from a point, moving on to the next piece past the end."""
        while True:
            pt = locate(self.segments[self.index], position_ned_m, velocity_ned_mps)
            if not pt.done or self.index + 1 >= len(self.segments):
                return pt
            self.index += 1

    def references(
        self, here: PathPoint, rho_ned_m, rho_rate_ned_mps, lateral_m: float, dt_s: float
    ) -> References:
        """The reference states (13), (15), (17): errors read at the formation reference point
        rho_iF (and its rate), the path's course where the plane is (`here`: on an arc, every
        plane then lags its own tangent alike, and the shape holds); `lateral_m` (the slot's y)
        sets V_ref_i on an arc."""
        pt = self.point(rho_ned_m, rho_rate_ned_mps)
        dz = -float(rho_ned_m[2]) - pt.altitude_m
        along = math.hypot(rho_rate_ned_mps[0], rho_rate_ned_mps[1])
        dz_rate = -float(rho_rate_ned_mps[2]) - along * math.tan(pt.climb_angle_rad)
        pitch = pt.climb_angle_rad - self.vertical.update(dz, dz_rate, dt_s)
        # On an arc the course loop lags a turning course by its time constant: lead it by that.
        turn_rate = self.reference_speed_mps * pt.curvature_per_m
        heading = (
            here.course_rad
            + self.heading_lead_s * turn_rate
            - self.lateral.update(pt.cross_track_m, pt.cross_track_rate_mps, dt_s)
        )
        speed_ref = self.reference_speed_mps * (1.0 - pt.curvature_per_m * lateral_m)
        return References(pitch, math.remainder(heading, 2.0 * math.pi), speed_ref, pt)
