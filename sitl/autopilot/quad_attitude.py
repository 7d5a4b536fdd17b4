"""A multicopter's SET_ATTITUDE_TARGET: attitude quaternion + collective thrust, PX4 and ArduCopter.

What the real autopilots do with it (read in PX4-Autopilot's mavlink_receiver.cpp and
ArduCopter's GCS_Mavlink.cpp / mode_guided.cpp; written here from that reading):
- PX4 (OFFBOARD): type_mask bit 128 (ATTITUDE_IGNORE) clear -> q is the attitude setpoint;
  bit 64 (THROTTLE_IGNORE) clear -> `thrust` is the collective thrust normalised to [0, 1] of
  the maximum (PX4's thrust_body[2] = -thrust). Body rates (bits 0-2 clear) are taken with
  the attitude ignored. The messages keep the offboard stream alive like position setpoints
  (COM_OF_LOSS_T; the commander's offboard-loss check), and OFFBOARD cannot be entered
  without the stream.
- ArduCopter (GUIDED): attitude targets only in GUIDED; with GUID_OPTIONS bit 3
  (SetAttTarget_InterpretThrustAsThrust) `thrust` is a normalised thrust; without it, as by
  default, `thrust` is a climb rate: 0.5 = hold height, 0 = full descent (WPNAV_SPEED_DN), 1 =
  full climb (PILOT_SPEED_UP); here the descent/climb limits are the vehicle's FlightLimits.
  A target older than GUID_TIMEOUT makes the vehicle stop (ArduCopter levels and holds
  height; ours holds position: the commander's GUIDED timeout, since an attitude target is
  velocity-like).
Not flown (refused with a reason, counted as a rejected setpoint): body-rate targets (a
project limit: our attitude loops take angles), a target for a controller without an attitude
input (only `nn_adaptive` takes one: the thesis's chapter-6 loop, docs/methods/
zhao2012_ch6_reach.md), a quaternion that is not a finite unit quaternion, a thrust outside
[0, 1]. The yaw of q is the heading target. The thrust becomes newtons with the airframe's
maximum, 4 x rotor_max_thrust_n.
"""

from __future__ import annotations

import math

from mavproto.modes import FlightMode
from mavproto.setpoints import ATT_IGNORE_ATTITUDE, ATT_IGNORE_THROTTLE
from vehicles.control.setpoint import Setpoint
from vehicles.frames import euler_from_quat

# Controllers whose attitude loop takes an attitude target (Setpoint.is_attitude_target).
ATTITUDE_CONTROLLERS = ("nn_adaptive",)
GUID_OPTIONS_THRUST_BIT = 8  # ArduCopter GUID_OPTIONS bit 3: the thrust field is a thrust


def quad_attitude_setpoint(ap, q, type_mask: int, thrust: float) -> tuple[Setpoint | None, str | None]:
    """(the setpoint to fly, None) or (None, why it is refused) for a multicopter's target."""
    controller = getattr(ap.airframe, "controller_name", "")
    if controller not in ATTITUDE_CONTROLLERS:
        return None, f"controller {controller!r} takes no attitude target (fly {ATTITUDE_CONTROLLERS[0]})"
    if ap.dialect == "ardupilot" and ap.mode is not FlightMode.OFFBOARD:
        return None, "attitude targets are taken in GUIDED only"
    if type_mask & ATT_IGNORE_ATTITUDE:
        return None, "body-rate targets are not supported (send the attitude: type_mask bit 128 clear)"
    if not all(math.isfinite(x) for x in q) or abs(sum(x * x for x in q) - 1.0) > 1e-3:
        return None, "the quaternion is not a finite unit quaternion"
    roll, pitch, yaw = euler_from_quat(tuple(float(x) for x in q))
    if type_mask & ATT_IGNORE_THROTTLE:
        # No thrust: hold the height (PX4 keeps the last thrust; a project simplification).
        return Setpoint(velocity_ned_mps=(math.nan, math.nan, 0.0), yaw_rad=yaw,
                        roll_rad=roll, pitch_rad=pitch), None  # fmt: skip
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return None, f"thrust {thrust} is outside [0, 1]"
    if ap.dialect == "ardupilot" and not _guid_options(ap) & GUID_OPTIONS_THRUST_BIT:
        lim = ap.airframe.controller.limits
        climb = (thrust - 0.5) * 2.0 * (lim.max_climb_mps if thrust >= 0.5 else lim.max_descent_mps)
        return Setpoint(velocity_ned_mps=(math.nan, math.nan, -climb), yaw_rad=yaw,
                        roll_rad=roll, pitch_rad=pitch), None  # fmt: skip
    thrust_n = thrust * 4.0 * ap.sim.params.rotor_max_thrust_n
    return Setpoint(yaw_rad=yaw, roll_rad=roll, pitch_rad=pitch, thrust_n=thrust_n), None


def _guid_options(ap) -> int:
    return int(ap.params["GUID_OPTIONS"]) if "GUID_OPTIONS" in ap.params else 0
