"""A multicopter's SET_ATTITUDE_TARGET: attitude quaternion + collective thrust, PX4 and ArduCopter.

What the autopilots do with it, checked against their sources (PX4-Autopilot
src/modules/mavlink/mavlink_receiver.cpp `handle_message_set_attitude_target`; ArduCopter
GCS_MAVLink_Copter.cpp `handle_message_set_attitude_target` and mode_guided.cpp
`angle_control_run`, `set_attitude_target_provides_thrust`), read in indexed copies of those
files (the whole repositories were too large to fetch; the versions read are not pinned):
- PX4: every target publishes offboard_control_mode (attitude), so it keeps the offboard
  stream alive in any mode (COM_OF_LOSS_T); the attitude setpoint is flown only in OFFBOARD.
  THROTTLE_IGNORE (bit 64) clear: thrust_body[2] = -thrust (normalised, not clamped by the
  receiver; the attitude controller keeps it in [0, 1]; we clamp). THROTTLE_IGNORE set:
  the setpoint's thrust stays at its zero initialisation, so PX4 flies zero thrust; ours too.
  PX4 takes no unit-length check of q (ours refuses a non-unit q: a project check).
- ArduCopter: taken only in a guided mode, silently ignored otherwise (ours: refused, counted).
  THROTTLE_IGNORE set, a non-unit q (1e-3) or partly given body rates: mode_guided.init(true),
  the vehicle stops and holds (ours: refused; the last target is flown until GUID_TIMEOUT). GUID_OPTIONS bit 3
  (SetAttitudeTarget_ThrustAsThrust): thrust is a normalised thrust, clamped to [-1, 1]
  (ours [0, 1]: a quad has no negative thrust); without it thrust is clamped to [0, 1] and
  is a climb rate: 0.5 hold, 1 = WPNAV_SPEED_UP, 0 = WPNAV_SPEED_DN (ours: the vehicle's
  FlightLimits climb/descent rates). No target for GUID_TIMEOUT (3 s): angle_control_run
  levels roll and pitch, keeps the yaw target and holds the height (climb 0); commander.py.
Not flown (refused with a reason, counted as a rejected setpoint): body-rate targets (a
project limit: our attitude loops take angles; both autopilots fly them), a target for a
controller without an attitude input (only `nn_adaptive` takes one: the thesis's chapter-6
loop, docs/methods/zhao2012_ch6_reach.md), a quaternion that is not a finite unit
quaternion, a non-finite thrust. The yaw of q is the heading target. The thrust becomes
newtons with the airframe's maximum, 4 x rotor_max_thrust_n.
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
        if ap.dialect == "ardupilot":  # mode_guided.init(true): stop and hold
            return None, "the thrust is ignored (type_mask bit 64): ArduCopter stops on such a target"
        return Setpoint(yaw_rad=yaw, roll_rad=roll, pitch_rad=pitch, thrust_n=0.0), None  # PX4: zero thrust
    if not math.isfinite(thrust):
        return None, f"thrust {thrust} is not finite"
    thrust = min(1.0, max(0.0, thrust))  # both autopilots clamp (module docstring)
    if ap.dialect == "ardupilot" and not _guid_options(ap) & GUID_OPTIONS_THRUST_BIT:
        lim = ap.airframe.controller.limits
        climb = (thrust - 0.5) * 2.0 * (lim.max_climb_mps if thrust >= 0.5 else lim.max_descent_mps)
        return Setpoint(velocity_ned_mps=(math.nan, math.nan, -climb), yaw_rad=yaw,
                        roll_rad=roll, pitch_rad=pitch), None  # fmt: skip
    thrust_n = thrust * 4.0 * ap.sim.params.rotor_max_thrust_n
    return Setpoint(yaw_rad=yaw, roll_rad=roll, pitch_rad=pitch, thrust_n=thrust_n), None


def _guid_options(ap) -> int:
    return ap.settings.guided_options
