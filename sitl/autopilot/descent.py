"""How high a multicopter returns and how fast it lands, by its height (PX4 and ArduCopter).

RTL altitude, PX4 (navigator rtl_direct.cpp, computeReturnAltitude): over the return point
(within NAV_ACC_RAD) it needs only 2 x its distance; inside RTL_MIN_DIST the RTL_CONE_ANG cone
(half-angle from the vertical, 0 = no cone) caps RTL_RETURN_ALT at distance / tan(angle), but not
below 2 x NAV_ACC_RAD; it never descends to return (the current height if higher). Over the
point it descends to RTL_DESCEND_ALT (not above the return height), waits RTL_LAND_DELAY, lands.
ArduCopter (mode_rtl.cpp, compute_return_target): RTL_ALT capped by the RTL_CONE_SLOPE cone,
max(slope x distance, 2 m) (0 = no cone), never below the current height; after RTL_LOIT_TIME
it lands, or descends to RTL_ALT_FINAL and holds there when that is > 0.

Land speed, PX4 (FlightTaskAuto::_prepareLandSetpoints): MPC_LAND_SPEED below MPC_LAND_ALT2,
the maximum descent speed MPC_Z_VEL_MAX_DN above MPC_LAND_ALT1, linear in between
(math::gradual). ArduCopter (mode.cpp, land_run_vertical_control): above LAND_ALT_LOW it
descends at LAND_SPEED_HIGH (0: WPNAV_SPEED_DN) slowing on a square-root curve towards
LAND_ALT_LOW, below it at LAND_SPEED. Heights are above home (no terrain in the simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ARDU_RTL_ALT_MIN_M = 2.0  # ArduCopter RTL_ALT_MIN: the cone never asks for less (mode_rtl.cpp)
ARDU_LAND_ACCEL_MPS2 = 1.0  # the square-root slow-down's acceleration (ArduCopter PILOT_ACCEL_Z)


@dataclass(frozen=True, slots=True)
class DescentSettings:
    """The dialect's RTL-height and landing-speed parameters, SI units."""

    dialect: str = "px4"
    rtl_min_dist_m: float = 10.0  # PX4 RTL_MIN_DIST
    rtl_cone_deg: float = 45.0  # PX4 RTL_CONE_ANG (0: no cone)
    rtl_cone_slope: float = 0.0  # ArduCopter RTL_CONE_SLOPE (0: no cone)
    rtl_descend_alt_m: float = math.nan  # PX4 RTL_DESCEND_ALT / ArduCopter RTL_ALT_FINAL (0: land)
    land_slow_alt_m: float = 0.0  # PX4 MPC_LAND_ALT2 / ArduCopter LAND_ALT_LOW (0: always slow)
    land_fast_alt_m: float = 0.0  # PX4 MPC_LAND_ALT1 (ArduCopter: = land_slow_alt_m)
    land_fast_speed_mps: float = 0.0  # PX4 MPC_Z_VEL_MAX_DN / ArduCopter LAND_SPEED_HIGH or WPNAV_SPEED_DN


def rtl_return_height_m(
    d: DescentSettings, rtl_alt_m: float, acceptance_m: float, distance_m: float, height_m: float
) -> float:
    """Height above the return point at which the vehicle flies back."""
    if d.dialect == "px4":
        ret = rtl_alt_m
        if distance_m <= acceptance_m:
            ret = 2.0 * distance_m
        else:
            if distance_m <= d.rtl_min_dist_m and d.rtl_cone_deg > 0.0:
                half_angle = math.radians(min(max(d.rtl_cone_deg, 1.0), 89.0))
                ret = min(distance_m / math.tan(half_angle), ret)
            ret = max(ret, 2.0 * acceptance_m)
    else:
        ret = rtl_alt_m
        if d.rtl_cone_slope > 0.0:
            ret = min(ret, max(distance_m * d.rtl_cone_slope, ARDU_RTL_ALT_MIN_M))
    return max(ret, height_m)


def rtl_descend_height_m(d: DescentSettings, return_height_m: float) -> float:
    """Height over the return point at which it loiters before landing (NaN: where it is)."""
    if not math.isfinite(d.rtl_descend_alt_m):
        return return_height_m
    if d.dialect == "px4":
        return min(d.rtl_descend_alt_m, return_height_m)
    return d.rtl_descend_alt_m if d.rtl_descend_alt_m > 0.0 else return_height_m


def land_speed_mps(d: DescentSettings, slow_mps: float, height_m: float) -> float:
    """Descent speed of LAND at `height_m` above home; `slow_mps` is the final land speed."""
    fast = max(d.land_fast_speed_mps, slow_mps)
    if height_m <= d.land_slow_alt_m or fast <= slow_mps:
        return slow_mps
    if d.dialect == "px4":
        if height_m >= d.land_fast_alt_m:
            return fast
        span = d.land_fast_alt_m - d.land_slow_alt_m
        return slow_mps + (fast - slow_mps) * (height_m - d.land_slow_alt_m) / span
    return min(fast, slow_mps + math.sqrt(2.0 * ARDU_LAND_ACCEL_MPS2 * (height_m - d.land_slow_alt_m)))
