"""The autopilot: arming, flight modes, takeoff/land/hold, offboard setpoints, land detection.

Pure logic on simulated time (no sockets, no clocks): the vehicle process calls `tick()` at
the physics rate and the MAVLink layer calls the command methods, which answer with a
MAV_RESULT and queue a STATUSTEXT for every refusal, mode change and failsafe, as PX4 does.

Behaviour follows PX4 (commander, navigator, land detector), simplified where noted:
- Boots disarmed in HOLD; arming needs a position fix (home set) and a landed vehicle.
- TAKEOFF climbs at MPC_TKO_SPEED over the takeoff point, then switches to HOLD.
- LAND descends at MPC_LAND_SPEED; after touchdown it disarms after COM_DISARM_LAND and
  returns to HOLD. An armed vehicle left on the ground disarms after COM_DISARM_PRFLT.
- OFFBOARD needs a setpoint stream first; after COM_OF_LOSS_T without setpoints the vehicle
  holds position (PX4's COM_OBL_RC_ACT default is Position mode, which without sticks is a
  position hold; HOLD here).
- Land detector (PX4's idea, fewer states): landed when the estimated speed is below 0.3 m/s
  vertically and 1 m/s horizontally and either the commanded thrust is below 30 % of the weight
  or a descent is commanded without vertical motion (ground contact), for 0.5 s.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from mavproto.modes import FlightMode
from sitl.autopilot.params import ParamTable, limits_from_params
from vehicles.control.pid import CascadedPidController
from vehicles.control.setpoint import Setpoint, hold_position
from vehicles.frames import GeoPoint, euler_from_quat
from vehicles.simulated_quad import SimulatedQuad

# MAV_RESULT
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_SEVERITY
SEV_CRITICAL, SEV_ERROR, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 3, 4, 5, 6


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


LAND_DETECT_TIME_S = 0.5
LAND_THRUST_FRACTION = 0.3
TAKEOFF_DONE_TOLERANCE_M = 0.2


class Autopilot:
    def __init__(self, quad: SimulatedQuad, params: ParamTable, home: GeoPoint, physics_dt_s: float) -> None:
        self.quad = quad
        self.params = params
        self.home = home
        self.dt_s = physics_dt_s
        self.controller = CascadedPidController(quad.params, limits_from_params(params))
        self._params_version = params.version
        self.mode = FlightMode.HOLD
        self.armed = False
        self.landed = True
        self.status_texts: deque[StatusText] = deque(maxlen=64)
        self.mode_changes = 0  # counts every mode change (the heartbeat encoder reads `mode`)
        self._hold_target: Setpoint | None = None
        self._takeoff_xy = (0.0, 0.0)
        self._takeoff_target_down_m = 0.0
        self._takeoff_ramp_down_m = 0.0
        self._offboard_sp: Setpoint | None = None
        self._offboard_sp_time_s = -math.inf
        self._land_timer_s = 0.0
        self._on_ground_since_s = 0.0
        self._took_off_since_arming = False
        self.last_thrust_n = 0.0
        self.active_setpoint: Setpoint | None = None
        self.home_announced = False

    # ------------------------------------------------------------------ state
    @property
    def t_s(self) -> float:
        return self.quad.t_s

    @property
    def position_valid(self) -> bool:
        return self.quad.position_valid

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is FlightMode.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR

    def say(self, severity: int, text: str) -> None:
        self.status_texts.append(StatusText(severity, text))

    def _yaw(self) -> float:
        return euler_from_quat(self.quad.state.attitude_q)[2]

    def _set_mode(self, mode: FlightMode, reason: str = "") -> None:
        if mode is self.mode:
            return
        self.mode = mode
        self.mode_changes += 1
        est = self.quad.estimate()
        if mode is FlightMode.HOLD:
            self._hold_target = hold_position(est.position_ned_m, self._yaw())
        self.controller.hold_yaw(self._yaw())
        self.say(SEV_INFO, f"Mode {mode.value}{': ' + reason if reason else ''}")

    # ------------------------------------------------------------------ commands
    def arm(self) -> int:
        if self.armed:
            return ACCEPTED
        problem = self.prearm_problem()
        if problem:
            self.say(SEV_CRITICAL, f"Arming denied: {problem}")
            return TEMPORARILY_REJECTED
        self.armed = True
        self._took_off_since_arming = False
        self._on_ground_since_s = self.t_s
        self.controller.reset(self._yaw())
        self.say(SEV_INFO, "Armed")
        return ACCEPTED

    def prearm_problem(self) -> str:
        if not self.position_valid:
            return "no position fix yet (GPS)"
        if not self.landed:
            return "vehicle is not landed"
        if self.mode is FlightMode.LAND:
            return "switch out of LAND first"
        if self.mode is FlightMode.OFFBOARD and not self._offboard_stream_alive():
            return "OFFBOARD without a setpoint stream"
        return ""

    def disarm(self, force: bool = False) -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self.say(SEV_CRITICAL, "Disarming denied: not landed")
            return TEMPORARILY_REJECTED
        self._disarm("forced" if force and not self.landed else "by command")
        return ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.say(SEV_INFO, f"Disarmed ({why})")
        if self.mode is not FlightMode.HOLD:
            self._set_mode(FlightMode.HOLD, "disarmed")

    def takeoff(self, altitude_amsl_m: float) -> int:
        """NAV_TAKEOFF: param7 is the AMSL altitude, NaN meaning MIS_TAKEOFF_ALT above home."""
        if not self.armed:
            self.say(SEV_CRITICAL, "Takeoff denied: disarmed")
            return TEMPORARILY_REJECTED
        if not self.position_valid:
            self.say(SEV_CRITICAL, "Takeoff denied: no position fix")
            return TEMPORARILY_REJECTED
        if math.isnan(altitude_amsl_m):
            height_m = self.params["MIS_TAKEOFF_ALT"]
        elif not math.isfinite(altitude_amsl_m):
            self.say(SEV_ERROR, "Takeoff denied: altitude is not finite")
            return DENIED
        else:
            height_m = altitude_amsl_m - self.home.alt_m
            if height_m < 0.5:
                self.say(
                    SEV_ERROR,
                    f"Takeoff denied: altitude {altitude_amsl_m:.1f} m AMSL is not above home "
                    f"({self.home.alt_m:.1f} m)",
                )
                return DENIED
        est = self.quad.estimate()
        self._takeoff_xy = (est.position_ned_m[0], est.position_ned_m[1])
        self._takeoff_target_down_m = -height_m
        self._takeoff_ramp_down_m = min(est.position_ned_m[2], 0.0)
        self._set_mode(FlightMode.TAKEOFF, f"climbing to {height_m:.1f} m")
        return ACCEPTED

    def land(self) -> int:
        if not self.armed and self.landed:
            return ACCEPTED
        est = self.quad.estimate()
        self._hold_target = hold_position(est.position_ned_m, self._yaw())
        self._set_mode(FlightMode.LAND)
        return ACCEPTED

    def request_mode(self, mode: FlightMode) -> int:
        if mode is self.mode:
            return ACCEPTED
        if mode is FlightMode.OFFBOARD:
            if not self._offboard_stream_alive():
                self.say(SEV_CRITICAL, "Switching to OFFBOARD denied: no offboard setpoint stream")
                return TEMPORARILY_REJECTED
            if not self.position_valid:
                self.say(SEV_CRITICAL, "Switching to OFFBOARD denied: no position fix")
                return TEMPORARILY_REJECTED
        if mode is FlightMode.TAKEOFF:
            return self.takeoff(math.nan)
        if mode is FlightMode.LAND:
            return self.land()
        self._set_mode(mode)
        return ACCEPTED

    def set_offboard_setpoint(self, sp: Setpoint) -> None:
        self._offboard_sp = sp
        self._offboard_sp_time_s = self.t_s

    def _offboard_stream_alive(self) -> bool:
        return (
            self._offboard_sp is not None
            and self.t_s - self._offboard_sp_time_s <= self.params["COM_OF_LOSS_T"]
        )

    # ------------------------------------------------------------------ loop
    def tick(self) -> None:
        """One physics step: choose the setpoint of the mode, control, advance, detect."""
        if self.params.version != self._params_version:
            self._params_version = self.params.version
            self.controller.limits = limits_from_params(self.params)
        if self.mode is FlightMode.OFFBOARD and not self._offboard_stream_alive():
            self._set_mode(
                FlightMode.HOLD, f"offboard setpoints lost for {self.params['COM_OF_LOSS_T']:.1f} s"
            )
            self.say(SEV_WARNING, "Failsafe: offboard lost, holding position")

        sp = self._mode_setpoint() if self.armed else None
        self.active_setpoint = sp
        if sp is None:
            rotors = (0.0, 0.0, 0.0, 0.0) if not self.armed else (self.quad.params.rotor_min_rpm,) * 4
            self.last_thrust_n = 0.0
        else:
            est = self.quad.estimate()
            out = self.controller.update(
                est.position_ned_m, est.velocity_ned_mps, est.attitude_q, est.body_rates_radps, sp, self.dt_s
            )
            rotors = out.rotor_cmd_rpm
            self.last_thrust_n = out.collective_thrust_n
        self.quad.advance(rotors, self.dt_s)
        self._detect_landing(sp is not None)
        self._auto_disarm()
        if self.mode is FlightMode.TAKEOFF:
            self._check_takeoff_done()

    def _mode_setpoint(self) -> Setpoint | None:
        """The setpoint the current mode flies, or None for idle rotors on the ground."""
        mode = self.mode
        if mode is FlightMode.OFFBOARD:
            return self._offboard_sp
        if mode is FlightMode.TAKEOFF:
            speed = self.params["MPC_TKO_SPEED"]
            self._takeoff_ramp_down_m = max(
                self._takeoff_target_down_m, self._takeoff_ramp_down_m - speed * self.dt_s
            )
            climbing = self._takeoff_ramp_down_m > self._takeoff_target_down_m
            return Setpoint(
                position_ned_m=(self._takeoff_xy[0], self._takeoff_xy[1], self._takeoff_ramp_down_m),
                velocity_ned_mps=(0.0, 0.0, -speed if climbing else 0.0),
            )
        if self.landed:
            return None  # HOLD or LAND on the ground: idle
        if mode is FlightMode.LAND:
            hold = self._hold_target
            n, e, _ = hold.position_ned_m
            return Setpoint(
                position_ned_m=(n, e, math.nan),
                velocity_ned_mps=(0.0, 0.0, self.params["MPC_LAND_SPEED"]),
                yaw_rad=hold.yaw_rad,
            )
        if self._hold_target is None:
            self._hold_target = hold_position(self.quad.estimate().position_ned_m, self._yaw())
        return self._hold_target

    def _detect_landing(self, controlling: bool) -> None:
        est = self.quad.estimate()
        vn, ve, vd = est.velocity_ned_mps
        if self.landed:
            # Lift-off: thrust above the weight and climbing.
            if controlling and self.last_thrust_n > 0.9 * self.quad.params.weight_n and vd < -0.2:
                self.landed = False
                self._took_off_since_arming = True
                self._land_timer_s = 0.0
            return
        low_thrust = self.last_thrust_n < LAND_THRUST_FRACTION * self.quad.params.weight_n
        still = abs(vd) < 0.3 and math.hypot(vn, ve) < 1.0
        # Ground contact: a descent is commanded but the vehicle does not move down.
        pushing_down = self.controller.last_velocity_sp[2] > 0.2 and abs(vd) < 0.1
        if self.armed and still and (low_thrust or pushing_down):
            self._land_timer_s += self.dt_s
        elif not self.armed and self.quad.state.on_ground:
            self._land_timer_s += self.dt_s  # disarmed in the air: it fell, and now lies still
        else:
            self._land_timer_s = 0.0
        if self._land_timer_s >= LAND_DETECT_TIME_S:
            self.landed = True
            self._on_ground_since_s = self.t_s
            self.say(SEV_INFO, "Landing detected")

    def _auto_disarm(self) -> None:
        if not (self.armed and self.landed):
            return
        limit = (
            self.params["COM_DISARM_LAND"] if self._took_off_since_arming else self.params["COM_DISARM_PRFLT"]
        )
        if self.mode is FlightMode.TAKEOFF or limit < 0.0:
            return
        if self.t_s - self._on_ground_since_s >= limit:
            self._disarm("landed" if self._took_off_since_arming else "no takeoff after arming")

    def _check_takeoff_done(self) -> None:
        est = self.quad.estimate()
        if (
            self._takeoff_ramp_down_m <= self._takeoff_target_down_m
            and abs(est.position_ned_m[2] - self._takeoff_target_down_m) < TAKEOFF_DONE_TOLERANCE_M
        ):
            self.say(SEV_INFO, "Takeoff complete")
            self._set_mode(FlightMode.HOLD, "takeoff complete")
            n, e, _ = est.position_ned_m
            self._hold_target = hold_position((n, e, self._takeoff_target_down_m), self._yaw())
