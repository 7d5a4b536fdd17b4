"""Cascaded PID multicopter controller: position -> velocity -> attitude -> body rate -> rotors.

The structure and default gains follow PX4's multicopter controllers (mc_pos_control,
mc_att_control, mc_rate_control), re-expressed in SI units (velocity loop in (m/s^2)/(m/s),
rate loop in (rad/s^2)/(rad/s) multiplied by the inertia) so they transfer between airframes.
The rate-loop gains are chosen for the 0.05 s motor lag tau of the Hummingbird model: with P on
the rate error and D on the measured angular acceleration the loop is tau s^2 + (1 + K_d) s + K_p,
i.e. 26 rad/s natural frequency and 0.76 damping for K_p = 35, K_d = 1; the attitude loop sits
a factor 4 below at PX4's MC_ROLL_P/MC_PITCH_P 6.5 (MC_YAW_P 2.8 for the heading), so a
saturated tilt or rate command overshoots its limit by under 4 %.
Tilt and heading are controlled separately: the thrust axis is aligned by the shortest rotation,
the heading is turned about the vertical, so a large heading change never adds tilt.

Step responses this gives on the default airframe (tested in tests/test_control.py): a 2 m
position step settles within 5 cm in under 6 s with under 10 % overshoot, a 1 m/s velocity step
within 5 % in under 3 s, a 0.5 rad yaw step within 0.02 rad in under 3 s.

Timing: call `update` at the physics rate (400 Hz). The attitude and rate loops run every call;
the position/velocity loop runs every `outer_divider`-th call (100 Hz by default), as PX4 runs
its position controller slower than its rate controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.control.setpoint import FlightLimits, Setpoint, heading_target, limit_thrust_vector
from vehicles.frames import wrap_angle_rad
from vehicles.quadcopter import GRAVITY_MPS2, QuadParams

_isfinite = math.isfinite
_sqrt = math.sqrt


@dataclass(frozen=True, slots=True)
class PidGains:
    pos_xy_p: float = 0.95  # [MPC_XY_P] (m/s)/m
    pos_z_p: float = 1.0  # [MPC_Z_P]
    vel_xy_p: float = 1.8  # [MPC_XY_VEL_P_ACC] (m/s^2)/(m/s)
    vel_xy_i: float = 0.4  # [MPC_XY_VEL_I_ACC]
    vel_z_p: float = 4.0  # [MPC_Z_VEL_P_ACC]
    vel_z_i: float = 2.0  # [MPC_Z_VEL_I_ACC]
    vel_xy_i_limit_mps2: float = 2.0
    vel_z_i_limit_mps2: float = 4.0
    att_roll_pitch_p: float = 6.5  # [MC_ROLL_P, MC_PITCH_P] (rad/s)/rad
    att_yaw_p: float = 2.8  # [MC_YAW_P]
    rate_roll_pitch_p: float = 35.0  # (rad/s^2)/(rad/s)
    rate_roll_pitch_i: float = 5.0
    rate_roll_pitch_d: float = 1.0  # on the measured angular acceleration: damping against motor lag
    rate_yaw_p: float = 8.0
    rate_yaw_i: float = 2.0
    rate_i_limit_radps2: float = 10.0
    min_thrust_fraction: float = 0.12  # of the weight; keeps the rotors loaded [MPC_THR_MIN]
    yaw_setpoint_lead_limit_rad: float = 0.5  # stops an integrated yaw-rate setpoint winding up


SAT_THRUST, SAT_ROLL, SAT_PITCH, SAT_YAW = 1, 2, 4, 8  # bits of ControlOutput.saturated_axes


@dataclass(slots=True, init=False)  # the constructor written out: see quadcopter.QuadState
class ControlOutput:
    rotor_cmd_rpm: tuple[float, float, float, float]
    collective_thrust_n: float
    saturated: bool  # the mixer had to give up part of the demanded torque or thrust
    saturated_axes: int  # which: SAT_THRUST | SAT_ROLL | SAT_PITCH | SAT_YAW
    # Pseudo-control hedge (rad/s^2 about roll, pitch, yaw): the angular acceleration the
    # controller asked for and did not get because of saturation (nn_adaptive's PCH; others 0).
    hedge_radps2: tuple[float, float, float]

    def __init__(
        self,
        rotor_cmd_rpm: tuple[float, float, float, float],
        collective_thrust_n: float,
        saturated: bool,
        saturated_axes: int = 0,
        hedge_radps2: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        self.rotor_cmd_rpm = rotor_cmd_rpm
        self.collective_thrust_n = collective_thrust_n
        self.saturated = saturated
        self.saturated_axes = saturated_axes
        self.hedge_radps2 = hedge_radps2


class CascadedPidController:
    """Tracks a Setpoint from the navigation estimate. Holds only integrator and yaw state."""

    inner_rate_hz = 400.0  # attitude and rate loops: every physics tick

    def __init__(
        self,
        params: QuadParams,
        limits: FlightLimits | None = None,
        gains: PidGains | None = None,
        outer_divider: int = 4,
    ) -> None:
        self.params = params
        self.limits = limits or FlightLimits()
        self.gains = gains or PidGains()
        self.outer_divider = outer_divider
        self._tick = 0
        self.reset(0.0)

    def reset(self, yaw_rad: float) -> None:
        """Clear integrators and hold the given heading (call on arming and mode changes)."""
        self._vel_int = [0.0, 0.0, 0.0]
        self._rate_int = [0.0, 0.0, 0.0]
        self._prev_rates: tuple[float, float, float] | None = None
        self._yaw_sp = yaw_rad
        self._yaw_rate_ff = 0.0
        self._q_sp = (1.0, 0.0, 0.0, 0.0)
        self._thrust_vec = (0.0, 0.0, -self.params.weight_n)
        self._tick = 0
        self.last_velocity_sp = (math.nan, math.nan, math.nan)
        self.last_acceleration_sp = (0.0, 0.0, 0.0)

    def hold_yaw(self, yaw_rad: float) -> None:
        self._yaw_sp = yaw_rad

    # ---------------------------------------------------------------- outer loop
    def _outer(self, pos, vel, yaw, sp: Setpoint, dt_s: float) -> None:
        g = self.gains
        lim = self.limits
        kp_pos = (g.pos_xy_p, g.pos_xy_p, g.pos_z_p)
        v_cmd = [math.nan, math.nan, math.nan]
        for i in range(3):
            ps = sp.position_ned_m[i]
            vs = sp.velocity_ned_mps[i]
            if _isfinite(ps):
                v_cmd[i] = kp_pos[i] * (ps - pos[i]) + (vs if _isfinite(vs) else 0.0)
            elif _isfinite(vs):
                v_cmd[i] = vs
        # Speed limits: horizontal norm (direction kept), vertical climb/descent.
        if _isfinite(v_cmd[0]) and _isfinite(v_cmd[1]):
            speed = math.hypot(v_cmd[0], v_cmd[1])
            if speed > lim.max_speed_xy_mps:
                k = lim.max_speed_xy_mps / speed
                v_cmd[0] *= k
                v_cmd[1] *= k
        else:
            for i in (0, 1):
                if _isfinite(v_cmd[i]):
                    v_cmd[i] = max(-lim.max_speed_xy_mps, min(lim.max_speed_xy_mps, v_cmd[i]))
        if _isfinite(v_cmd[2]):
            v_cmd[2] = max(-lim.max_climb_mps, min(lim.max_descent_mps, v_cmd[2]))

        a_ffs = [a if _isfinite(a) else 0.0 for a in sp.acceleration_ned_mps2]
        # Past a speed limit the feed-forward must not push further out: the velocity loop,
        # clamped at the limit, would lose against a large one (a velocity + acceleration
        # setpoint asking 40 m/s^2 up would climb at 11 m/s against a 3 m/s limit).
        h_speed = math.hypot(vel[0], vel[1])
        if h_speed > lim.max_speed_xy_mps and (_isfinite(v_cmd[0]) or _isfinite(v_cmd[1])):
            along = (a_ffs[0] * vel[0] + a_ffs[1] * vel[1]) / h_speed
            if along > 0.0:
                a_ffs[0] -= along * vel[0] / h_speed
                a_ffs[1] -= along * vel[1] / h_speed
        too_fast_up = vel[2] < -lim.max_climb_mps and a_ffs[2] < 0.0
        too_fast_down = vel[2] > lim.max_descent_mps and a_ffs[2] > 0.0
        if _isfinite(v_cmd[2]) and (too_fast_up or too_fast_down):
            a_ffs[2] = 0.0
        kp_vel = (g.vel_xy_p, g.vel_xy_p, g.vel_z_p)
        ki_vel = (g.vel_xy_i, g.vel_xy_i, g.vel_z_i)
        i_lim = (g.vel_xy_i_limit_mps2, g.vel_xy_i_limit_mps2, g.vel_z_i_limit_mps2)
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            a_ff = a_ffs[i]
            if _isfinite(v_cmd[i]):
                err = v_cmd[i] - vel[i]
                integ = self._vel_int[i] + ki_vel[i] * err * dt_s
                integ = max(-i_lim[i], min(i_lim[i], integ))
                self._vel_int[i] = integ
                acc[i] = kp_vel[i] * err + integ + a_ff
            else:
                acc[i] = a_ff

        # Thrust vector f = m (a - g), vertical first, then the tilt and total-thrust limits.
        p = self.params
        m = p.mass_kg
        f_max = 4.0 * p.rotor_max_thrust_n * 0.95
        fn, fe = m * acc[0], m * acc[1]
        fn, fe, fd = limit_thrust_vector(
            fn, fe, m * (acc[2] - GRAVITY_MPS2), -g.min_thrust_fraction * p.weight_n, f_max, lim.max_tilt_rad
        )
        self._thrust_vec = (fn, fe, fd)
        self.last_velocity_sp = (v_cmd[0], v_cmd[1], v_cmd[2])
        self.last_acceleration_sp = (fn / m, fe / m, fd / m + GRAVITY_MPS2)

        self._yaw_sp, self._yaw_rate_ff = heading_target(
            sp, self._yaw_sp, yaw, dt_s, lim.max_yaw_rate_radps, g.yaw_setpoint_lead_limit_rad
        )
        self._q_sp = _attitude_from_thrust_and_yaw(fn, fe, fd, self._yaw_sp)

    # ---------------------------------------------------------------- inner loops
    def update(
        self, position_ned_m, velocity_ned_mps, attitude_q, body_rates_radps, sp: Setpoint, dt_s: float
    ):
        """One control tick at the physics rate. Returns a ControlOutput."""
        qw, qx, qy, qz = attitude_q
        if self._tick % self.outer_divider == 0:
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            self._outer(position_ned_m, velocity_ned_mps, yaw, sp, dt_s * self.outer_divider)
        self._tick += 1

        g = self.gains
        lim = self.limits
        p = self.params
        ex, ey = _tilt_error(attitude_q, self._q_sp)
        rate_x = 2.0 * g.att_roll_pitch_p * ex
        rate_y = 2.0 * g.att_roll_pitch_p * ey
        # Heading: a rate about the NED down axis (P on the yaw error plus the feed-forward),
        # expressed in body axes through the third row of R.
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        yaw_rate = g.att_yaw_p * wrap_angle_rad(self._yaw_sp - yaw) + self._yaw_rate_ff
        yr_max = lim.max_yaw_rate_radps
        yaw_rate = -yr_max if yaw_rate < -yr_max else yr_max if yaw_rate > yr_max else yaw_rate
        rate_x += yaw_rate * 2.0 * (qx * qz - qw * qy)
        rate_y += yaw_rate * 2.0 * (qy * qz + qw * qx)
        rate_z = yaw_rate * (1.0 - 2.0 * (qx * qx + qy * qy))
        rp_max = lim.max_roll_pitch_rate_radps
        rate_x = -rp_max if rate_x < -rp_max else rp_max if rate_x > rp_max else rate_x
        rate_y = -rp_max if rate_y < -rp_max else rp_max if rate_y > rp_max else rate_y
        rate_z = -yr_max if rate_z < -yr_max else yr_max if rate_z > yr_max else rate_z

        wx, wy, wz = body_rates_radps
        ri = self._rate_int
        il = g.rate_i_limit_radps2
        exr, eyr, ezr = rate_x - wx, rate_y - wy, rate_z - wz
        i0 = ri[0] + g.rate_roll_pitch_i * exr * dt_s
        i1 = ri[1] + g.rate_roll_pitch_i * eyr * dt_s
        i2 = ri[2] + g.rate_yaw_i * ezr * dt_s
        ri[0] = i0 = -il if i0 < -il else il if i0 > il else i0
        ri[1] = i1 = -il if i1 < -il else il if i1 > il else i1
        ri[2] = i2 = -il if i2 < -il else il if i2 > il else i2
        ixx, iyy, izz = p.ixx_kgm2, p.iyy_kgm2, p.izz_kgm2
        # Derivative on the measured rate (not the error, so a setpoint jump gives no kick).
        prev = self._prev_rates or (wx, wy, wz)
        self._prev_rates = (wx, wy, wz)
        kd = g.rate_roll_pitch_d / dt_s
        dx, dy = kd * (wx - prev[0]), kd * (wy - prev[1])
        # Torque = I * alpha_cmd + omega x I omega (cancels the gyroscopic coupling).
        tau_x = ixx * (g.rate_roll_pitch_p * exr + i0 - dx) + (izz - iyy) * wy * wz
        tau_y = iyy * (g.rate_roll_pitch_p * eyr + i1 - dy) + (ixx - izz) * wz * wx
        tau_z = izz * (g.rate_yaw_p * ezr + i2) + (iyy - ixx) * wx * wy

        fn, fe, fd = self._thrust_vec
        # Collective thrust: the demanded force projected on the current body z axis.
        thrust = -(
            fn * 2.0 * (qx * qz + qw * qy)
            + fe * 2.0 * (qy * qz - qw * qx)
            + fd * (1.0 - 2.0 * (qx * qx + qy * qy))
        )
        if thrust < 0.0:
            thrust = 0.0
        return mix(thrust, tau_x, tau_y, tau_z, p)


def _tilt_error(q, q_sp) -> tuple[float, float]:
    """Body x/y parts of the smallest rotation taking the body z axis onto the desired one.

    Tilt and heading are controlled separately (tilt first, as PX4 does): the heading is turned
    about the NED down axis, which changes the tilt direction but never its size.
    """
    qw, qx, qy, qz = q
    sw, sx, sy, sz = q_sp
    ax, ay, az = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
    bx, by, bz = 2.0 * (sx * sz + sw * sy), 2.0 * (sy * sz - sw * sx), 1.0 - 2.0 * (sx * sx + sy * sy)
    dot = ax * bx + ay * by + az * bz
    # Rotation axis a x b (NED) scaled by sin(angle); q_tilt = (cos(angle/2), axis sin(angle/2)).
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    half = 1.0 / math.sqrt(2.0 * (1.0 + max(dot, -0.999)))  # sin(a/2)/sin(a) = 1/(2 cos(a/2))
    vx, vy, vz = cx * half, cy * half, cz * half
    # Into body axes: R^T v.
    ex = (
        (1.0 - 2.0 * (qy * qy + qz * qz)) * vx
        + 2.0 * (qx * qy + qw * qz) * vy
        + 2.0 * (qx * qz - qw * qy) * vz
    )
    ey = (
        2.0 * (qx * qy - qw * qz) * vx
        + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy
        + 2.0 * (qy * qz + qw * qx) * vz
    )
    return ex, ey


def _attitude_from_thrust_and_yaw(fn: float, fe: float, fd: float, yaw: float):
    """Attitude whose body z axis is opposite the thrust force, with heading `yaw`."""
    norm = math.sqrt(fn * fn + fe * fe + fd * fd)
    zx, zy, zz = -fn / norm, -fe / norm, -fd / norm
    cx, cy = math.cos(yaw), math.sin(yaw)
    # y_b = z_b x x_c, with x_c = (cos yaw, sin yaw, 0)
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / n, yy / n, yz / n
    # x_b = y_b x z_b
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    return _quat_from_matrix(xx, yx, zx, xy, yy, zy, xz, yz, zz)


def _quat_from_matrix(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    trace = r00 + r11 + r22
    if trace > 0.0:
        s = 0.5 / math.sqrt(trace + 1.0)
        return (0.25 / s, (r21 - r12) * s, (r02 - r20) * s, (r10 - r01) * s)
    if r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        return ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    if r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        return ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
    return ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)


def mix(thrust_n: float, tau_x: float, tau_y: float, tau_z: float, p: QuadParams) -> ControlOutput:
    """Thesis "+" mixer with saturation priorities: roll/pitch first, then thrust, then yaw.

    Solves for rotor thrusts T1..T4 (front, right, back, left), keeps every rotor inside
    [idle, max] by giving up yaw torque first, then shifting the collective, then scaling
    roll/pitch, and converts thrusts to rotor speed commands.
    """
    kf = p.k_thrust_n_per_rpm2
    t_min = kf * p.rotor_min_rpm * p.rotor_min_rpm
    t_max = kf * p.rotor_max_rpm * p.rotor_max_rpm
    span = t_max - t_min
    # Roll/pitch differential per rotor: rotor 1 +dy, 2 -dx, 3 -dy, 4 +dx.
    half_arm = 0.5 / p.arm_m
    dx = tau_x * half_arm
    dy = tau_y * half_arm
    ax = dx if dx >= 0.0 else -dx
    ay = dy if dy >= 0.0 else -dy
    axes = 0
    m = ax if ax > ay else ay  # the largest differential
    if 2.0 * m > span:
        k = span / (2.0 * m)
        dx *= k
        dy *= k
        ax *= k
        ay *= k
        m *= k
        axes = SAT_ROLL | SAT_PITCH
    # Collective per rotor, shifted so the differential fits.
    c = 0.25 * thrust_n
    lo = t_min + m
    hi = t_max - m
    if c < lo:
        c = lo  # below idle: the rotors cannot push less (not a loss of authority)
    elif c > hi:
        c = hi
        axes |= SAT_THRUST
    # Yaw: rotors 2 and 4 get +y, rotors 1 and 3 get -y.
    y = tau_z * kf / (4.0 * p.k_moment_nm_per_rpm2)
    if y > 0.0:
        a, b = t_max - c - ax, c - ay - t_min
        room = a if a < b else b
        if y > room:
            y = room if room > 0.0 else 0.0
            axes |= SAT_YAW
    elif y < 0.0:
        a, b = c - ax - t_min, t_max - c - ay
        room = a if a < b else b
        if -y > room:
            y = -room if room > 0.0 else 0.0
            axes |= SAT_YAW
    inv_kf = 1.0 / kf
    t1, t2, t3, t4 = c + dy - y, c - dx + y, c - dy - y, c + dx + y
    t1 = t_min if t1 < t_min else t_max if t1 > t_max else t1
    t2 = t_min if t2 < t_min else t_max if t2 > t_max else t2
    t3 = t_min if t3 < t_min else t_max if t3 > t_max else t3
    t4 = t_min if t4 < t_min else t_max if t4 > t_max else t4
    sqrt = _sqrt
    return ControlOutput(
        (sqrt(t1 * inv_kf), sqrt(t2 * inv_kf), sqrt(t3 * inv_kf), sqrt(t4 * inv_kf)),
        thrust_n,
        axes != 0,
        axes,
    )
