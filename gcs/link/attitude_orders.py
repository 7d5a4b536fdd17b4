"""A plane's attitude orders (pitch, heading, airspeed) on the wire, in the vehicle's dialect.

What each real autopilot takes (sitl/autopilot/attitude_orders.py reads them on the vehicle):
- ArduPilot (ArduPlane GUIDED): SET_ATTITUDE_TARGET forcing the pitch only (type_mask 197),
  MAV_CMD_GUIDED_CHANGE_HEADING (heading type 1, degrees in [0, 360)) and
  MAV_CMD_GUIDED_CHANGE_SPEED (airspeed), the two commands as COMMAND_LONG;
- PX4 (OFFBOARD): SET_ATTITUDE_TARGET with q = (roll 0, pitch, heading), type_mask 71 (no rates,
  no thrust), and MAV_CMD_DO_CHANGE_SPEED (speed type 0: airspeed) for the airspeed.
Streamed with every planner step: the commands go out unconfirmed (confirmation 0, no retry;
their COMMAND_ACKs are not waited for), as a companion computer streams ArduPlane's GUIDED
commands; the next step repeats them anyway. PX4's q carries both angles: a missing pitch order
is sent level (0), a missing heading as north.
"""

from __future__ import annotations

import math

from gcs.planners.base import SetpointCommand
from mavproto.codec import MAV
from mavproto.setpoints import (
    ATT_IGNORE_RATES,
    HEADING_TYPE_HEADING,
    MASK_ATTITUDE_PX4,
    MASK_PITCH_ONLY_ARDUPLANE,
    MAV_CMD_GUIDED_CHANGE_HEADING,
    MAV_CMD_GUIDED_CHANGE_SPEED,
    SPEED_TYPE_AIRSPEED,
)
from vehicles.frames import quat_from_euler

MASK_QUAD_ATTITUDE = ATT_IGNORE_RATES  # 7: attitude + thrust, no body rates


def attitude_order_messages(
    mav, cmd: SetpointCommand, dialect: str, sysid: int, time_boot_ms: int = 0
) -> list:
    """The MAVLink messages (pymavlink objects, for `mav`'s dialect) that carry `cmd`'s orders.
    A quad's attitude target (reach_mpc): one SET_ATTITUDE_TARGET with q and the normalised
    thrust, type_mask 7 (no body rates), in both dialects (an ArduCopter takes the thrust as a
    thrust with GUID_OPTIONS bit 3, sitl/autopilot/quad_attitude.py)."""
    if cmd.is_attitude_target:
        q = quat_from_euler(
            float(cmd.roll_rad or 0.0), float(cmd.pitch_rad or 0.0), float(cmd.yaw_rad or 0.0)
        )
        thrust = float(cmd.thrust_fraction) if cmd.thrust_fraction is not None else 0.0
        mask = MASK_QUAD_ATTITUDE if cmd.thrust_fraction is not None else MASK_ATTITUDE_PX4
        return [mav.set_attitude_target_encode(time_boot_ms, sysid, 1, mask, q, 0, 0, 0, thrust)]
    pitch = float(cmd.pitch_rad) if cmd.pitch_rad is not None else math.nan
    heading = float(cmd.yaw_rad) if cmd.yaw_rad is not None else math.nan
    out = []
    if dialect == "ardupilot":
        if math.isfinite(pitch):
            q = quat_from_euler(0.0, pitch, 0.0)
            mask = MASK_PITCH_ONLY_ARDUPLANE
            out.append(mav.set_attitude_target_encode(time_boot_ms, sysid, 1, mask, q, 0, 0, 0, 0))
        if math.isfinite(heading):
            deg = math.degrees(heading) % 360.0
            deg = 0.0 if deg >= 360.0 else deg  # -1e-17 % 360 is 360.0
            out.append(_command(mav, sysid, MAV_CMD_GUIDED_CHANGE_HEADING, HEADING_TYPE_HEADING, deg))
        if cmd.airspeed_mps is not None:
            speed = float(cmd.airspeed_mps)
            out.append(_command(mav, sysid, MAV_CMD_GUIDED_CHANGE_SPEED, SPEED_TYPE_AIRSPEED, speed))
        return out
    if math.isfinite(pitch) or math.isfinite(heading):
        q = quat_from_euler(
            0.0, pitch if math.isfinite(pitch) else 0.0, heading if math.isfinite(heading) else 0.0
        )
        out.append(mav.set_attitude_target_encode(time_boot_ms, sysid, 1, MASK_ATTITUDE_PX4, q, 0, 0, 0, 0))
    if cmd.airspeed_mps is not None:
        speed = float(cmd.airspeed_mps)
        out.append(_command(mav, sysid, MAV.MAV_CMD_DO_CHANGE_SPEED, SPEED_TYPE_AIRSPEED, speed))
    return out


def _command(mav, sysid: int, command: int, *params: float):
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    return mav.command_long_encode(sysid, 1, command, 0, *p)
