"""Setpoints the onboard controllers track, and the limits they respect.

A setpoint component that is not commanded is NaN (as in PX4's trajectory_setpoint), so one
type covers position, velocity, position+velocity, velocity+acceleration and acceleration
setpoints per axis. Yaw: a finite `yaw_rad` is tracked; otherwise a finite `yaw_rate_radps`
is followed; otherwise the heading is held.

A fixed-wing also takes attitude orders (Zhu 2017's formation orders, docs/methods/
zhu2017_consensus.md): a finite `pitch_rad` or `airspeed_mps` with no horizontal position or
velocity is "fly this pitch, this heading (`yaw_rad`) and this airspeed" (`is_attitude_order`;
a NaN pitch holds the altitude, a NaN heading the heading). Multicopters never get one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.frames import wrap_angle_rad

NAN = math.nan
NAN3 = (NAN, NAN, NAN)


@dataclass(frozen=True, slots=True)
class Setpoint:
    position_ned_m: tuple[float, float, float] = NAN3
    velocity_ned_mps: tuple[float, float, float] = NAN3
    acceleration_ned_mps2: tuple[float, float, float] = NAN3
    yaw_rad: float = NAN
    yaw_rate_radps: float = NAN
    pitch_rad: float = NAN  # a fixed-wing's pitch order (attitude orders only)
    airspeed_mps: float = NAN  # a fixed-wing's airspeed order (attitude orders only)
    # A multicopter's attitude target (SET_ATTITUDE_TARGET, sitl/autopilot/quad_attitude.py):
    # a finite roll_rad makes (roll_rad, pitch_rad, yaw_rad) the attitude to fly; thrust_n the
    # collective thrust (N), or NaN: the vertical channel follows position/velocity[2].
    roll_rad: float = NAN
    thrust_n: float = NAN

    def is_attitude_target(self) -> bool:
        """A multicopter's attitude (+ thrust) target: roll and pitch given."""
        return math.isfinite(self.roll_rad) and math.isfinite(self.pitch_rad)

    def is_attitude_order(self) -> bool:
        """A fixed-wing's pitch / heading / airspeed orders (module docstring)."""
        if not (math.isfinite(self.pitch_rad) or math.isfinite(self.airspeed_mps)):
            return False
        if math.isfinite(self.roll_rad):
            return False  # a multicopter's attitude target
        p, v = self.position_ned_m, self.velocity_ned_mps
        return not (math.isfinite(p[0]) or math.isfinite(p[1]) or math.isfinite(v[0]) or math.isfinite(v[1]))

    def is_trackable(self) -> bool:
        """Every axis has a position, velocity or acceleration to follow."""
        for axis in range(3):
            if not (
                math.isfinite(self.position_ned_m[axis])
                or math.isfinite(self.velocity_ned_mps[axis])
                or math.isfinite(self.acceleration_ned_mps2[axis])
            ):
                return False
        return True


def hold_position(position_ned_m, yaw_rad: float) -> Setpoint:
    n, e, d = position_ned_m
    return Setpoint(position_ned_m=(float(n), float(e), float(d)), yaw_rad=float(yaw_rad))


@dataclass(frozen=True, slots=True)
class FlightLimits:
    """Limits of the onboard controller (PX4 names in brackets, SI units here).

    Defaults are PX4's multicopter defaults; missions set the paper's Table I values.
    """

    max_speed_xy_mps: float = 12.0  # [MPC_XY_VEL_MAX]
    max_climb_mps: float = 3.0  # [MPC_Z_VEL_MAX_UP]
    max_descent_mps: float = 1.5  # [MPC_Z_VEL_MAX_DN]
    max_tilt_rad: float = math.radians(45.0)  # [MPC_TILTMAX_AIR]
    max_roll_pitch_rate_radps: float = math.radians(220.0)  # [MC_ROLLRATE_MAX, MC_PITCHRATE_MAX]
    max_yaw_rate_radps: float = math.radians(200.0)  # [MC_YAWRATE_MAX]


def heading_target(
    sp: Setpoint, yaw_sp_rad: float, yaw_rad: float, dt_s: float, max_rate_radps: float, lead_limit_rad: float
) -> tuple[float, float]:
    """The heading a position loop aims at next, and its yaw-rate feed-forward (rad, rad/s).

    A finite `sp.yaw_rad` is the target. Else a finite `sp.yaw_rate_radps` (clamped to the
    limit) is integrated into the target, which leads the measured heading by at most
    `lead_limit_rad` (so a rate the vehicle cannot follow does not wind up). Else the target
    is held. Shared by every multicopter controller, so they all read a setpoint alike.
    """
    if math.isfinite(sp.yaw_rad):
        return wrap_angle_rad(sp.yaw_rad), 0.0
    if math.isfinite(sp.yaw_rate_radps):
        r = sp.yaw_rate_radps
        rate = -max_rate_radps if r < -max_rate_radps else max_rate_radps if r > max_rate_radps else r
        lead = wrap_angle_rad(yaw_sp_rad + rate * dt_s - yaw_rad)
        lim = lead_limit_rad
        lead = -lim if lead < -lim else lim if lead > lim else lead
        return wrap_angle_rad(yaw_rad + lead), rate
    return yaw_sp_rad, 0.0


def limit_thrust_vector(
    fn: float, fe: float, fd: float, fd_max_n: float, f_max_n: float, max_tilt_rad: float
):
    """The rotors' force (NED, N; fd < 0 lifts) a position loop may ask for, vertical first:
    fd within [-f_max_n, fd_max_n] (fd_max_n < 0 keeps the rotors loaded), then the horizontal part
    cut to the tilt limit and to what the total-thrust limit leaves. Returns (fn, fe, fd)."""
    fd = fd_max_n if fd > fd_max_n else fd
    fd = -f_max_n if fd < -f_max_n else fd
    f_xy = math.hypot(fn, fe)
    f_xy_max = min(-fd * math.tan(max_tilt_rad), math.sqrt(max(f_max_n * f_max_n - fd * fd, 0.0)))
    if f_xy > f_xy_max:
        k = f_xy_max / f_xy
        fn *= k
        fe *= k
    return fn, fe, fd
