"""Setpoint sanity: an offboard target beyond any flyable range is refused, like a NaN one.

A SET_POSITION_TARGET_LOCAL_NED / GLOBAL_INT with x = 1e9 m or 3e38 m is finite, so the NaN check
lets it through, and the vehicle would fly toward it. These fixed limits (project choice, far
beyond any mission: the GCS's own mission limits are 100 km, 10 km, 200 m/s) refuse such
targets with a STATUSTEXT naming the field; the vehicle keeps its previous setpoint. A target
merely outside an enabled geofence is not refused here: as on PX4/ArduPilot, flying there
triggers the fence's breach action.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

MAX_SETPOINT_DISTANCE_M = 100_000.0  # horizontal, from home
MAX_SETPOINT_HEIGHT_M = 10_000.0  # above or below home
MAX_SETPOINT_SPEED_MPS = 200.0  # each velocity component (a fast plane's ~150 m/s)
MAX_SETPOINT_ACCEL_MPS2 = 100.0  # each acceleration component (~10 g)
MAX_SETPOINT_YAW_RATE_RADPS = 50.0


def setpoint_problem(
    position_ned_m: Sequence[float],
    velocity_ned_mps: Sequence[float],
    acceleration_ned_mps2: Sequence[float],
    yaw_rate_radps: float,
) -> str | None:
    """Why a (finite where used; NaN where ignored) setpoint is out of range, or None."""
    n, e, d = position_ned_m
    if not (math.isnan(n) or math.isnan(e)) and math.hypot(n, e) > MAX_SETPOINT_DISTANCE_M:
        return f"position x/y {n:.6g}, {e:.6g} m is beyond {MAX_SETPOINT_DISTANCE_M / 1000:g} km from home"
    for name, value in (("x", n), ("y", e)):
        if abs(value) > MAX_SETPOINT_DISTANCE_M:  # one axis given, the other ignored
            return (
                f"position {name} = {value:.6g} m is beyond {MAX_SETPOINT_DISTANCE_M / 1000:g} km from home"
            )
    if abs(d) > MAX_SETPOINT_HEIGHT_M:
        return f"position z = {d:.6g} m is beyond {MAX_SETPOINT_HEIGHT_M / 1000:g} km from home's altitude"
    for prefix, values, limit, unit in (
        ("v", velocity_ned_mps, MAX_SETPOINT_SPEED_MPS, "m/s"),
        ("af", acceleration_ned_mps2, MAX_SETPOINT_ACCEL_MPS2, "m/s^2"),
    ):
        for axis, value in zip("xyz", values, strict=True):
            if abs(value) > limit:
                return f"{prefix}{axis} = {value:.6g} {unit} is beyond the {limit:g} {unit} limit"
    if abs(yaw_rate_radps) > MAX_SETPOINT_YAW_RATE_RADPS:
        return (
            f"yaw_rate = {yaw_rate_radps:.6g} rad/s is beyond the {MAX_SETPOINT_YAW_RATE_RADPS:g} rad/s limit"
        )
    return None
