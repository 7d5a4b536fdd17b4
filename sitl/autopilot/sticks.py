"""Stick input from a joystick script: MANUAL_CONTROL (PX4, ArduPilot) and RC_CHANNELS_OVERRIDE
(ArduPilot), and the setpoints of the modes flown by sticks (multicopters).

Inputs, normalised to pitch/roll/yaw in [-1, 1] (forward, right, clockwise positive) and a
throttle in [-1, 1] centred on 0 (hover / hold the height):
- MANUAL_CONTROL x, y, r in [-1000, 1000] and z in [0, 1000] (PX4 mavlink_receiver.cpp
  handle_message_manual_control: throttle = z / 1000 * 2 - 1; ArduPilot GCS_MAVLINK
  handle_manual_control turns the same fields into RC overrides).
- RC_CHANNELS_OVERRIDE chan1 roll, chan2 pitch (reversed: 1000 us is full forward), chan3
  throttle, chan4 yaw, 1000-2000 us (ArduCopter's default RCMAP); 0 releases a channel (it
  returns to centre here: the simulation has no transmitter), UINT16_MAX leaves it as it was.

Modes (a stick group centred, inside the deadzone: the vehicle brakes and holds where it is
once slower than MPC_HOLD_MAX_XY / _Z, 0.8 / 0.6 m/s, PX4's defaults, ours for ArduPilot too):
- POSCTL (PX4 POSCTL, ArduCopter POSHOLD) and ArduCopter LOITER: the sticks are a velocity in
  the heading frame, MPC_VEL_MANUAL (ArduCopter LOIT_SPEED) at full deflection; the throttle a
  climb rate up to MPC_Z_VEL_MAX_UP / _DN (ArduCopter PILOT_SPEED_UP / _DN); yaw a rate,
  MPC_MAN_Y_MAX (ArduCopter PILOT_Y_RATE).
- ALTCTL (PX4 ALTCTL, ArduCopter ALT_HOLD): the sticks tilt the vehicle up to MPC_MAN_TILT_MAX
  (ArduCopter ANGLE_MAX): flown as the horizontal acceleration g tan(tilt) that tilt gives
  (our controllers take acceleration setpoints), so centred sticks level it and it drifts on;
  the throttle a climb rate as above.
- MANUAL (PX4 MANUAL/STABILIZED, ArduCopter STABILIZE): tilt as ALTCTL; the throttle the
  collective thrust, 0 to the airframe's maximum (flown as the vertical acceleration it gives).
Deadzone: MPC_HOLD_DZ (PX4) on every stick; ArduCopter's THR_DZ (100 us of the 500 us half
travel: 0.2) on the throttle, and ours on the other sticks too (ArduPilot's are the RCn_DZ).
Stick loss (check_sticks): PX4 after COM_RC_LOSS_T runs NAV_RCL_ACT in a stick mode, once
MANUAL_CONTROL has come (PX4 raises no manual-control loss for a vehicle that never had it);
ArduPilot drops the overrides after RC_OVERRIDE_TIME and the sticks return to centre. Our
choice: POSCTL without any stick input yet holds position, as before (failsafes and a plane's
boot use it); ALTCTL and MANUAL are refused without a live stick input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavproto.modes import FlightMode
from vehicles.control.setpoint import Setpoint

GRAVITY_MPS2 = 9.81
HOLD_MAX_XY_MPS, HOLD_MAX_Z_MPS = 0.8, 0.6  # PX4 MPC_HOLD_MAX_XY / _Z defaults: lock below these
SEV_CRITICAL, SEV_WARNING = 2, 4  # MAV_SEVERITY (the commander's constants; it imports this module)
UINT16_MAX = 65535


@dataclass(frozen=True, slots=True)
class StickSettings:
    """What the sticks do, SI units (settings.py fills it per dialect)."""

    manual_speed_mps: float = 10.0  # full stick horizontal speed
    climb_mps: float = 3.0
    descent_mps: float = 1.5
    yaw_rate_radps: float = math.radians(150.0)
    tilt_max_rad: float = math.radians(35.0)
    deadzone: float = 0.1
    loss_s: float = 0.5  # PX4: COM_RC_LOSS_T; ArduPilot: RC_OVERRIDE_TIME
    loss_failsafe: bool = True  # PX4 runs the loss action; ArduPilot returns the sticks to centre


@dataclass(slots=True)
class Sticks:
    pitch: float = 0.0
    roll: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0
    t_s: float = -math.inf  # when the last input came

    def from_manual_control(self, x: float, y: float, z: float, r: float, t_s: float) -> None:
        self.pitch, self.roll, self.yaw = _unit(x / 1000.0), _unit(y / 1000.0), _unit(r / 1000.0)
        self.throttle = _unit(z / 1000.0 * 2.0 - 1.0)
        self.t_s = t_s

    def from_rc_override(self, channels_us, t_s: float) -> None:
        """chan1..chan4 in microseconds (ArduCopter RCMAP defaults: roll, pitch, throttle, yaw)."""
        for name, raw, sign in zip(("roll", "pitch", "throttle", "yaw"), channels_us[:4], (1, -1, 1, 1)):
            if raw == UINT16_MAX:
                continue
            value = 0.0 if raw == 0 else _unit(sign * (raw - 1500.0) / 500.0)
            setattr(self, name, value)
        self.t_s = t_s

    def centre(self) -> None:
        self.pitch = self.roll = self.throttle = self.yaw = 0.0


def _unit(v: float) -> float:
    return max(-1.0, min(1.0, v)) if math.isfinite(v) else 0.0


def _dz(v: float, deadzone: float) -> float:
    """Deadzone with the rest of the travel rescaled to [0, 1] (PX4 math::deadzone)."""
    if abs(v) <= deadzone:
        return 0.0
    return math.copysign((abs(v) - deadzone) / (1.0 - deadzone), v)


class StickFlight:
    """The setpoint of a stick-flown mode, holding what is centred where it was let go."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._hold_ne: tuple[float, float] | None = None
        self._hold_down: float | None = None
        self._yaw: float | None = None

    def setpoint(self, kind: str, sticks: Sticks, s: StickSettings, pos, vel, yaw: float, dt_s: float,
                 hover_thrust_ratio: float) -> Setpoint:  # fmt: skip
        """kind: "position" | "altitude" | "manual"; hover_thrust_ratio: weight / max thrust."""
        pitch, roll = _dz(sticks.pitch, s.deadzone), _dz(sticks.roll, s.deadzone)
        throttle, yaw_in = _dz(sticks.throttle, s.deadzone), _dz(sticks.yaw, s.deadzone)
        if self._yaw is None or yaw_in != 0.0:
            self._yaw = yaw if self._yaw is None else self._yaw
            self._yaw = math.remainder(self._yaw + yaw_in * s.yaw_rate_radps * dt_s, math.tau)
        c, sn = math.cos(self._yaw), math.sin(self._yaw)
        # vertical
        if kind == "manual":
            thrust = (sticks.throttle + 1.0) / 2.0  # no deadzone: the thrust itself
            vz, pz, az = math.nan, math.nan, GRAVITY_MPS2 * (1.0 - thrust / max(hover_thrust_ratio, 1e-3))
            self._hold_down = None
        elif throttle == 0.0:  # brake, then lock the height once slow (PX4 MPC_HOLD_MAX_Z)
            if self._hold_down is None and abs(vel[2]) < HOLD_MAX_Z_MPS:
                self._hold_down = pos[2]
            vz, az = 0.0, math.nan
            pz = self._hold_down if self._hold_down is not None else math.nan
        else:
            self._hold_down = None
            vz, pz, az = -throttle * (s.climb_mps if throttle > 0 else s.descent_mps), math.nan, math.nan
        # horizontal
        if kind == "position":
            if pitch == 0.0 and roll == 0.0:  # brake, then lock the position (PX4 MPC_HOLD_MAX_XY)
                if self._hold_ne is None and math.hypot(vel[0], vel[1]) < HOLD_MAX_XY_MPS:
                    self._hold_ne = (pos[0], pos[1])
                pn, pe = self._hold_ne if self._hold_ne is not None else (math.nan, math.nan)
                vn, ve = 0.0, 0.0
            else:
                self._hold_ne = None
                fwd, right = pitch * s.manual_speed_mps, roll * s.manual_speed_mps
                pn, pe, vn, ve = math.nan, math.nan, c * fwd - sn * right, sn * fwd + c * right
            return Setpoint(position_ned_m=(pn, pe, pz), velocity_ned_mps=(vn, ve, vz),
                            acceleration_ned_mps2=(math.nan, math.nan, az), yaw_rad=self._yaw)  # fmt: skip
        self._hold_ne = None
        fwd = GRAVITY_MPS2 * math.tan(pitch * s.tilt_max_rad)
        right = GRAVITY_MPS2 * math.tan(roll * s.tilt_max_rad)
        an, ae = c * fwd - sn * right, sn * fwd + c * right
        return Setpoint(position_ned_m=(math.nan, math.nan, pz), velocity_ned_mps=(math.nan, math.nan, vz),
                        acceleration_ned_mps2=(an, ae, az), yaw_rad=self._yaw)  # fmt: skip


# ------------------------------------------------------------------ the commander's hooks
def stick_kind(ap) -> str:
    """How the autopilot's current mode uses the sticks ("": it does not)."""
    if ap.vehicle != "quad":
        return ""
    if ap.mode is FlightMode.POSCTL or (ap.mode is FlightMode.HOLD and ap.dialect == "ardupilot"):
        return "position"  # PX4 POSCTL; ArduCopter POSHOLD and LOITER
    return {FlightMode.ALTCTL: "altitude", FlightMode.MANUAL: "manual"}.get(ap.mode, "")


def stick_setpoint(ap, kind: str) -> Setpoint:
    p = ap.sim.params
    hover = p.mass_kg * GRAVITY_MPS2 / (4.0 * p.rotor_max_thrust_n)
    est = ap.sim.estimate()
    return ap.stick_flight.setpoint(kind, ap.sticks, ap.settings.sticks, est.position_ned_m,
                                    est.velocity_ned_mps, ap.yaw_rad(), ap.dt_s, hover)  # fmt: skip


def check_sticks(ap) -> None:
    """At the failsafe check rate: sticks silent for the loss time are centred (stale sticks fly
    nothing); PX4 then runs NAV_RCL_ACT if the mode is flown by sticks, ArduPilot just says so."""
    s = ap.settings.sticks
    if ap.sticks_lost or not math.isfinite(ap.sticks.t_s) or ap.sticks_alive():
        return
    ap.sticks_lost = True
    ap.sticks.centre()
    if not s.loss_failsafe:
        ap.say(SEV_WARNING, f"RC override expired after {s.loss_s:.1f} s: sticks centred")
        return
    if stick_kind(ap) and ap.armed and not ap.landed:
        action = ap.settings.manual_loss_action
        ap.say(SEV_CRITICAL, f"Failsafe: manual control lost for {s.loss_s:.1f} s: {action.value}")
        ap.run_failsafe(action, "manual control lost")
