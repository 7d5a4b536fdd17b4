"""A fixed-wing's attitude orders over MAVLink: pitch, heading and airspeed, as each dialect takes them.

Zhu 2017's formation control hands the flight control three orders (pitch, yaw, airspeed; docs/
methods/zhu2017_consensus.md section 6). No autopilot takes exactly these in one message; each dialect
gets them the way its real autopilot comes closest (both read on plane SITLs only):

ArduPilot (ArduPlane GUIDED, read as ArduPlane's GCS_Mavlink.cpp reads it):
- SET_ATTITUDE_TARGET forces Euler angles of q, only in GUIDED (ignored in other modes). The
  type_mask picks them: with the attitude bit set (q "ignored"), each CLEARED body-rate bit
  selects that angle of q (type_mask 197: pitch only); with the attitude bit clear all three are
  forced. We fly the forced pitch; a forced roll or yaw (ArduPlane: the rudder) is not flown by
  these planes (they bank for their heading), said once and ignored, as is a forced throttle.
- MAV_CMD_GUIDED_CHANGE_HEADING (43002): param1 HEADING_TYPE (0 course over ground, 1 heading,
  2 cancel), param2 the heading in degrees [0, 360). GUIDED only (FAILED otherwise), DENIED out
  of range, as ArduPlane. A course is flown as a heading (no wind correction).
- MAV_CMD_GUIDED_CHANGE_SPEED (43000): param1 SPEED_TYPE (0 airspeed; others DENIED), param2 the
  airspeed in m/s (> 0). GUIDED only.
PX4 (OFFBOARD):
- SET_ATTITUDE_TARGET with the attitude (type_mask bit 128 clear; 71 = no rates, no thrust): the
  pitch of q is the pitch order, its yaw the heading order. PX4's own fixed-wing attitude
  control flies q's roll and pitch on the message's thrust and ignores the yaw in flight; PX4 has
  no fixed-wing heading or airspeed offboard order over MAVLink. Our PX4-dialect plane extends
  it (a project choice): the yaw is a heading it banks for (q's roll is not flown), the thrust is
  not read, and the airspeed is the one of the last MAV_CMD_DO_CHANGE_SPEED (else the cruise
  airspeed FW_AIRSPD_TRIM). The message also keeps the offboard stream alive, as in PX4.
Body-rate targets (attitude ignored, rates given) are refused on both. Until an order comes its
default is: pitch none (the plane holds its altitude), heading none (wings level), airspeed the
cruise airspeed (ArduPlane flies AIRSPEED_CRUISE in GUIDED without a speed order). A mode change
clears the orders (ArduPlane resets its guided heading); silence stops them as any offboard
velocity stream does (PX4 COM_OF_LOSS_T, ArduPilot GUID_TIMEOUT: commander.py).
"""

from __future__ import annotations

import math

from mavproto.modes import FlightMode
from mavproto.setpoints import (
    ATT_IGNORE_ATTITUDE,
    ATT_IGNORE_PITCH_RATE,
    ATT_IGNORE_RATES,
    ATT_IGNORE_ROLL_RATE,
    ATT_IGNORE_THROTTLE,
    ATT_IGNORE_YAW_RATE,
    HEADING_TYPE_COURSE_OVER_GROUND,
    HEADING_TYPE_DEFAULT,
    HEADING_TYPE_HEADING,
    SPEED_TYPE_AIRSPEED,
)
from sitl.autopilot import commander as cmdr
from sitl.autopilot.quad_attitude import quad_attitude_setpoint
from vehicles.control.setpoint import Setpoint
from vehicles.frames import euler_from_quat

NAN = math.nan


class AttitudeOrders:
    """The orders a plane has been given (module docstring); `handle_*` return a MAV_RESULT or a
    refusal text (None: taken)."""

    def __init__(self, autopilot) -> None:
        self.ap = autopilot
        self.pitch_rad = NAN
        self.heading_rad = NAN
        self.airspeed_mps = NAN
        self._mode_changes = autopilot.mode_changes

    def _fresh(self) -> None:
        """A mode change since the last order clears them."""
        if self.ap.mode_changes != self._mode_changes:
            self._mode_changes = self.ap.mode_changes
            self.pitch_rad = self.heading_rad = self.airspeed_mps = NAN

    def _push(self) -> None:
        airspeed = self.airspeed_mps if math.isfinite(self.airspeed_mps) else self.ap.cruise_speed_mps
        sp = Setpoint(yaw_rad=self.heading_rad, pitch_rad=self.pitch_rad, airspeed_mps=airspeed)
        self.ap.set_offboard_setpoint(sp)

    # ------------------------------------------------------------------ SET_ATTITUDE_TARGET
    def attitude_target(self, q, type_mask: int, thrust: float = math.nan) -> tuple[str | None, list[str]]:
        """Returns (refusal or None, notes on what of the message is not flown). A multicopter's
        target: sitl/autopilot/quad_attitude.py."""
        if self.ap.vehicle != "plane":
            sp, refused = quad_attitude_setpoint(self.ap, q, type_mask, thrust)
            if sp is not None:
                self.ap.set_offboard_setpoint(sp)
            return refused, []
        if not all(math.isfinite(x) for x in q) or abs(sum(x * x for x in q) - 1.0) > 1e-3:
            return "the quaternion is not a finite unit quaternion", []
        attitude = not type_mask & ATT_IGNORE_ATTITUDE
        if self.ap.dialect == "ardupilot":
            return self._arduplane_target(q, type_mask, attitude)
        if not attitude:
            return "body-rate targets are not supported (send the attitude: type_mask bit 128 clear)", []
        self._fresh()
        _, pitch, yaw = euler_from_quat(tuple(float(x) for x in q))
        self.pitch_rad, self.heading_rad = pitch, yaw
        notes = ["the roll of q is not flown: the plane banks for the yaw, its heading order"]
        if not type_mask & ATT_IGNORE_THROTTLE:
            notes.append("the thrust is not read: the airspeed order is MAV_CMD_DO_CHANGE_SPEED's")
        self._push()
        return None, notes

    def _arduplane_target(self, q, type_mask: int, attitude: bool) -> tuple[str | None, list[str]]:
        if self.ap.mode is not FlightMode.OFFBOARD:
            return "attitude targets are taken in GUIDED only", []
        # ArduPlane inverts the mask: with the attitude used, every angle is forced; with it
        # "ignored", the angles whose body-rate bit is clear.
        roll = attitude or not type_mask & ATT_IGNORE_ROLL_RATE
        pitch = attitude or not type_mask & ATT_IGNORE_PITCH_RATE
        yaw = attitude or not type_mask & ATT_IGNORE_YAW_RATE
        if not pitch:
            if not attitude and (type_mask & ATT_IGNORE_RATES) == ATT_IGNORE_RATES:
                return None, []  # nothing forced (ArduPlane: throttle at most, not read here)
            return "only a forced pitch is flown: set the pitch (clear bit 2 with bit 128 set)", []
        self._fresh()
        self.pitch_rad = euler_from_quat(tuple(float(x) for x in q))[1]
        notes = []
        if roll or yaw:
            notes.append("a forced roll or yaw (rudder) is not flown: the plane banks for its heading order")
        if not type_mask & ATT_IGNORE_THROTTLE:
            notes.append("a forced throttle is not flown: the airspeed order is GUIDED_CHANGE_SPEED's")
        self._push()
        return None, notes

    # ------------------------------------------------------------------ commands
    def guided_change_heading(self, heading_type: float, heading_deg: float) -> int:
        if self.ap.dialect != "ardupilot" or self.ap.vehicle != "plane":
            return cmdr.UNSUPPORTED
        if self.ap.mode is not FlightMode.OFFBOARD:
            self.ap.say(cmdr.SEV_ERROR, "Heading change failed: GUIDED only")
            return cmdr.FAILED
        if not (math.isfinite(heading_deg) and 0.0 <= heading_deg < 360.0):
            self.ap.say(cmdr.SEV_ERROR, f"Heading change denied: {heading_deg} deg is outside [0, 360)")
            return cmdr.DENIED
        kind = int(heading_type) if math.isfinite(heading_type) else -1
        if kind not in (HEADING_TYPE_COURSE_OVER_GROUND, HEADING_TYPE_HEADING, HEADING_TYPE_DEFAULT):
            self.ap.say(cmdr.SEV_ERROR, f"Heading change denied: heading type {heading_type} is unknown")
            return cmdr.DENIED
        self._fresh()
        heading = math.remainder(math.radians(heading_deg), 2 * math.pi)
        self.heading_rad = NAN if kind == HEADING_TYPE_DEFAULT else heading
        self._push()
        return cmdr.ACCEPTED

    def guided_change_speed(self, speed_type: float, speed_mps: float) -> int:
        if self.ap.dialect != "ardupilot" or self.ap.vehicle != "plane":
            return cmdr.UNSUPPORTED
        if self.ap.mode is not FlightMode.OFFBOARD:
            self.ap.say(cmdr.SEV_ERROR, "Speed change failed: GUIDED only")
            return cmdr.FAILED
        if speed_type != SPEED_TYPE_AIRSPEED:
            self.ap.say(cmdr.SEV_ERROR, f"Speed change denied: speed type {speed_type} (only 0, airspeed)")
            return cmdr.DENIED
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            self.ap.say(cmdr.SEV_ERROR, f"Speed change denied: {speed_mps} m/s is not a positive airspeed")
            return cmdr.DENIED
        self._fresh()
        self.airspeed_mps = float(speed_mps)
        self._push()
        return cmdr.ACCEPTED

    def change_speed(self) -> None:
        """After an accepted MAV_CMD_DO_CHANGE_SPEED: a PX4 plane flying attitude orders takes the
        new speed (the autopilot's cruise speed now) as its airspeed order at once."""
        if self.ap.dialect == "px4" and self.ap.vehicle == "plane":
            self._fresh()
            if math.isfinite(self.pitch_rad):
                self._push()
