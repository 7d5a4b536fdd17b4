"""A leader's reference path as a function of mission time: the mission's `leader.trajectory`.

The papers' leaders fly closed-form paths rather than waypoints: a straight line and turns of
fixed or growing radius (DMPC relative sensing 2022, cases 1-4), a helix (Chen & Deng 2023,
x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t) and a figure eight. Each shape gives the position,
velocity and acceleration at t (mission seconds, t = 0 when the formation starts) in the shared
NED frame, analytically, so planners can feed them forward. Pure functions, no I/O. A
predefined path of straight legs and a circle (Zhu 2017) is `route` (gcs/mission/route.py).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from gcs.mission.fields import (
    Angle_rad,
    Distance_m,
    Duration_s,
    SignedRate_radps,
    SignedSpeed_mps,
    Strict,
    Vec3,
    VelocityNed,
)
from gcs.mission.route import RouteTrajectory


class LineTrajectory(Strict):
    """p(t) = start + v t: straight and level (or climbing) at constant velocity."""

    type: Literal["line"]
    start_ned_m: Vec3
    constant_velocity_ned_mps: VelocityNed

    def position_ned_m(self, t_s: float) -> np.ndarray:
        return np.array(self.start_ned_m) + np.array(self.constant_velocity_ned_mps) * t_s

    def velocity_ned_mps(self, t_s: float) -> np.ndarray:
        return np.array(self.constant_velocity_ned_mps, dtype=float)

    def acceleration_ned_mps2(self, t_s: float) -> np.ndarray:
        return np.zeros(3)


class CircleTrajectory(Strict):
    """A turn about a centre: radius R(t) = radius_m + radius_rate_mps t at angle
    phase_rad + angular_rate_radps t (from north, positive toward east: clockwise seen from
    above), climbing at climb_rate_mps. A fixed-radius turn, a spiral (radius_rate_mps > 0)
    and a helix (climb_rate_mps != 0) are all this shape."""

    type: Literal["circle"]
    center_ned_m: Vec3
    radius_m: Distance_m
    angular_rate_radps: SignedRate_radps = Field(
        description="positive: clockwise seen from above (north to east)"
    )
    radius_rate_mps: SignedSpeed_mps = Field(0.0, description="growth of the radius; > 0: a spiral outward")
    phase_rad: Angle_rad = Field(0.0, description="angle of the start point from north, toward east")
    climb_rate_mps: SignedSpeed_mps = Field(0.0, description="rate of climb (up is positive)")

    def _radius_m(self, t_s: float) -> float:
        return max(self.radius_m + self.radius_rate_mps * t_s, 0.0)

    def position_ned_m(self, t_s: float) -> np.ndarray:
        a = self.phase_rad + self.angular_rate_radps * t_s
        r = self._radius_m(t_s)
        c = self.center_ned_m
        return np.array([c[0] + r * math.cos(a), c[1] + r * math.sin(a), c[2] - self.climb_rate_mps * t_s])

    def velocity_ned_mps(self, t_s: float) -> np.ndarray:
        a = self.phase_rad + self.angular_rate_radps * t_s
        r, w = self._radius_m(t_s), self.angular_rate_radps
        dr = self.radius_rate_mps if r > 0 else 0.0
        return np.array(
            [
                dr * math.cos(a) - r * w * math.sin(a),
                dr * math.sin(a) + r * w * math.cos(a),
                -self.climb_rate_mps,
            ]
        )

    def acceleration_ned_mps2(self, t_s: float) -> np.ndarray:
        a = self.phase_rad + self.angular_rate_radps * t_s
        r, w = self._radius_m(t_s), self.angular_rate_radps
        dr = self.radius_rate_mps if r > 0 else 0.0
        # d2/dt2 of r(t) [cos a, sin a] with r'' = 0: -r w^2 [cos, sin] + 2 r' w [-sin, cos]
        return np.array(
            [
                -r * w * w * math.cos(a) - 2 * dr * w * math.sin(a),
                -r * w * w * math.sin(a) + 2 * dr * w * math.cos(a),
                0.0,
            ]
        )


class EightTrajectory(Strict):
    """A figure eight (lemniscate of Gerono) about a centre, level: along the axis at heading
    axis_yaw_rad, s(t) = half_length_m sin(w t) and across it half_length_m sin(w t) cos(w t) x
    width_ratio, w = 2 pi / period_s. Its turn radius changes all along the path."""

    type: Literal["eight"]
    center_ned_m: Vec3
    half_length_m: Distance_m
    period_s: Duration_s
    width_ratio: float = Field(
        1.0, gt=0, le=100, description="the lobes' width over their length (1: Gerono's curve)"
    )
    axis_yaw_rad: Angle_rad = Field(0.0, description="heading of the eight's long axis (0: north)")
    phase_rad: Annotated[Angle_rad, Field(ge=0)] = 0.0

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(self.axis_yaw_rad), math.sin(self.axis_yaw_rad)
        return np.array([c, s, 0.0]), np.array([-s, c, 0.0])

    def _derivatives(
        self, t_s: float
    ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
        w = 2 * math.pi / self.period_s
        a, L, k = self.phase_rad + w * t_s, self.half_length_m, self.width_ratio
        # along = L sin a; across = k L sin a cos a = k L sin(2a) / 2
        along = (L * math.sin(a), L * w * math.cos(a), -L * w * w * math.sin(a))
        across = (
            k * L * math.sin(2 * a) / 2,
            k * L * w * math.cos(2 * a),
            -2 * k * L * w * w * math.sin(2 * a),
        )
        return (along[0], across[0]), (along[1], across[1]), (along[2], across[2])

    def position_ned_m(self, t_s: float) -> np.ndarray:
        u, v = self._axes()
        (x, y), _, _ = self._derivatives(t_s)
        return np.array(self.center_ned_m, dtype=float) + x * u + y * v

    def velocity_ned_mps(self, t_s: float) -> np.ndarray:
        u, v = self._axes()
        _, (x, y), _ = self._derivatives(t_s)
        return x * u + y * v

    def acceleration_ned_mps2(self, t_s: float) -> np.ndarray:
        u, v = self._axes()
        _, _, (x, y) = self._derivatives(t_s)
        return x * u + y * v


Trajectory = Annotated[
    LineTrajectory | CircleTrajectory | EightTrajectory | RouteTrajectory, Field(discriminator="type")
]
