"""MAV_CMD_DO_ORBIT: PX4's Orbit mode (flight_mode_manager FlightTaskOrbit.cpp).

param1 radius (m; its sign is the direction, > 0 clockwise seen from above; NaN keeps the last),
param2 tangential speed (m/s; NaN keeps the last), param3 yaw behaviour (0 nose to the centre,
1 hold the initial heading, 2 uncontrolled, 3 nose along the tangent, 4 RC: ours holds), param5/6
centre lat/lon and param7 altitude AMSL (NaN: where the vehicle is). The radius must lie in
[1 m, MC_ORBIT_RAD_MAX]; the speed is capped so that the centripetal acceleration stays within
the horizontal acceleration limit (PX4 _sanitizeParams: v^2 / r <= a), and by the speed limit.
PX4's first orbit defaults: radius 1 m, speed 1 m/s (FlightTaskOrbit.hpp).

The vehicle first flies to the nearest point of the circle (PX4 approaches it on a line), then a
reference point runs round the circle at the speed; the setpoint carries its position, its
tangential velocity and its centripetal acceleration as feed-forward, with a slow trim of the
radius aimed at (the position loop alone settles a little inside the circle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.control.setpoint import Setpoint

RADIUS_MIN_M = 1.0  # FlightTaskOrbit _radius_min
DEFAULT_RADIUS_M = 1.0
DEFAULT_SPEED_MPS = 1.0
RADIUS_TRIM_GAIN_PER_S = 0.5  # our choice: settles in a few seconds, well below the loop's bandwidth
ON_CIRCLE_TOLERANCE_M = 1.0  # our choice: closer than this to the circle, the orbit proper starts
MAX_LEAD_RAD = 0.5  # our choice: how far round the reference point may run ahead of the vehicle

YAW_TO_CENTER, YAW_HOLD_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC = 0, 1, 2, 3, 4


@dataclass(slots=True)
class Orbit:
    center_ne_m: tuple[float, float]
    down_m: float
    radius_m: float
    speed_mps: float  # signed: > 0 clockwise
    yaw_behaviour: int
    initial_yaw_rad: float
    phase_rad: float = math.nan  # the reference point's angle around the centre (from north)
    approaching: bool = True
    radius_trim_m: float = 0.0  # the integrator's outward aim (see setpoint)

    def setpoint(self, position_ned_m, dt_s: float) -> Setpoint | None:
        """The setpoint for this step; None while approaching (the caller flies to `entry`)."""
        cn, ce = self.center_ne_m
        dn, de = position_ned_m[0] - cn, position_ned_m[1] - ce
        if self.approaching:
            if abs(math.hypot(dn, de) - self.radius_m) > ON_CIRCLE_TOLERANCE_M or (
                abs(position_ned_m[2] - self.down_m) > ON_CIRCLE_TOLERANCE_M
            ):
                return None
            self.approaching = False
            self.phase_rad = math.atan2(de, dn)
        r = self.radius_m
        omega = self.speed_mps / r  # rad/s, > 0 clockwise (north towards east)
        # The reference point runs round at the speed; the vehicle trails it by a small steady
        # angle. A vehicle held back (wind, limits) is not left far behind: the lead is capped.
        here = math.atan2(de, dn)
        self.phase_rad += omega * dt_s
        lead = math.remainder(self.phase_rad - here, math.tau)
        if abs(lead) > MAX_LEAD_RAD:
            self.phase_rad = here + math.copysign(MAX_LEAD_RAD, lead)
        # The position loop alone would settle inside the circle (the centripetal acceleration it
        # must hold costs it a steady error): a slow integrator moves the aim out until it does not.
        error = r - math.hypot(dn, de)
        self.radius_trim_m = max(
            -0.5 * r, min(0.5 * r, self.radius_trim_m + RADIUS_TRIM_GAIN_PER_S * error * dt_s)
        )
        aim = r + self.radius_trim_m
        c, s = math.cos(self.phase_rad), math.sin(self.phase_rad)
        vel = (-s * omega * r, c * omega * r, 0.0)
        acc = (-c * omega * omega * r, -s * omega * omega * r, 0.0)
        return Setpoint(
            position_ned_m=(cn + c * aim, ce + s * aim, self.down_m),
            velocity_ned_mps=vel,
            acceleration_ned_mps2=acc,
            yaw_rad=self.yaw_rad(position_ned_m, vel),
        )

    def entry_ned_m(self, position_ned_m) -> tuple[float, float, float]:
        """The point of the circle nearest to the vehicle (straight out from the centre when at it)."""
        cn, ce = self.center_ne_m
        dn, de = position_ned_m[0] - cn, position_ned_m[1] - ce
        d = math.hypot(dn, de)
        if d < 0.1:
            dn, de, d = math.cos(self.initial_yaw_rad), math.sin(self.initial_yaw_rad), 1.0
        return (cn + dn / d * self.radius_m, ce + de / d * self.radius_m, self.down_m)

    def yaw_rad(self, position_ned_m, vel) -> float:
        b = self.yaw_behaviour
        if b == YAW_TO_CENTER:
            return math.atan2(
                self.center_ne_m[1] - position_ned_m[1], self.center_ne_m[0] - position_ned_m[0]
            )
        if b == YAW_TANGENT:
            return math.atan2(vel[1], vel[0])
        if b == YAW_UNCONTROLLED:
            return math.nan
        return self.initial_yaw_rad


def orbit_problem(radius_m: float, speed_mps: float, radius_max_m: float) -> str | None:
    """Why DO_ORBIT's radius / speed cannot be flown (None: they can)."""
    if not RADIUS_MIN_M <= abs(radius_m) <= radius_max_m:
        return f"radius {abs(radius_m):g} m is outside [{RADIUS_MIN_M:g}, {radius_max_m:g}] m"
    if not (math.isfinite(speed_mps) and speed_mps >= 0.0):
        return f"speed {speed_mps} m/s is not a speed"
    return None


def sanitized_speed_mps(
    radius_m: float, speed_mps: float, accel_max_mps2: float, speed_max_mps: float
) -> float:
    """PX4 _sanitizeParams: the speed whose centripetal acceleration v^2 / r stays within the limit."""
    return min(abs(speed_mps), math.sqrt(accel_max_mps2 * radius_m), speed_max_mps)
