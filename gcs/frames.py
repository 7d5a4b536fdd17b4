"""The mission's shared NED frame and each vehicle's own frame: the one place that converts.

Planners, the fleet's state and the report work in the shared frame (origin: the mission's
origin). Each vehicle flies in its own local NED frame, whose origin is its home (its spawn
point, `home_ned_m` in the shared frame). The two frames are parallel (NED axes at homes a few
hundred metres apart differ by ~1e-5 rad, gcs/fleet.py), so positions differ by the home and
velocities, accelerations and yaw are the same in both. Used on the MAVLink path (gcs/fleet.py,
gcs/link/vehicle_link.py: send_setpoint) and in-process (gcs/sim/), so both shift alike.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gcs.planners.base import SetpointCommand


def command_in_home_frame(cmd: SetpointCommand, home_ned_m: np.ndarray) -> SetpointCommand:
    """A planner command in the shared frame -> the same command in the vehicle's own frame."""
    if cmd.position_ned_m is None:
        return cmd
    return replace(cmd, position_ned_m=np.asarray(cmd.position_ned_m, dtype=float) - home_ned_m)


def position_in_shared_frame(position_ned_m, home_ned_m: np.ndarray) -> np.ndarray:
    """A position the vehicle reports in its own frame -> the shared frame."""
    return np.asarray(position_ned_m, dtype=float) + home_ned_m
