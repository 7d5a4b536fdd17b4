"""6-DOF quadcopter rigid body: four rotors with first-order motor lag, gravity, linear drag, ground.

Pure function `step(state, rotor_cmd_rpm, wind_ned_mps, dt_s, params) -> QuadState`, no I/O.
Written with plain Python floats, not numpy: for 3- and 4-vectors CPython float arithmetic
is several times faster than numpy's per-call overhead, and this runs at 400 Hz per vehicle.

Where the numbers come from (QuadParams defaults, the "thesis Hummingbird"):
- mass 0.68 kg, inertia diag(0.007, 0.007, 0.012) kg m^2, arm 0.17 m: Zhao 2012 thesis,
  Table 5.2 (AscTec Hummingbird), spec zhao2012_mpc_ch5-7.md section 1.6.
- Rotor thrust k_F = 6.11e-8 N/rpm^2 and moment k_M = 1.5e-9 N m/rpm^2, rotor speed range
  1200..7800 rpm and motor gain k_m = 20 1/s (time constant 0.05 s): Michael, Mellinger, Lindsey,
  Kumar, "The GRASP Multiple Micro-UAV Testbed", IEEE Robotics & Automation Magazine 2010, which
  identified them on the same airframe. The thesis gives none of these (spec section 1.6).
  Per rotor: 0.088 N at idle, 3.72 N at full speed; 4 x 3.72 N = 14.9 N = 2.23 x the 6.67 N weight.
- Linear drag 0.25 N/(m/s) in the body x/y plane and 0.10 N/(m/s) along body z, rotational
  damping 2e-4 N m/(rad/s): project choices (no source gives them for this airframe), of the
  order of rotor-induced drag for a 0.5-0.7 kg quad; they make the terminal airspeed at the
  0.3 rad tilt limit about 8 m/s.
- Mixer: "+" layout of the thesis (spec section 1.6): rotor 1 front, 2 right, 3 back, 4 left;
  tau_roll = l (T4 - T2), tau_pitch = l (T1 - T3), tau_yaw = (k_M/k_F)(T2 + T4 - T1 - T3).

Frames: NED world, FRD body, quaternion (w, x, y, z) body -> NED. The ground is the plane
down = 0 of the vehicle's local frame (its home).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True, slots=True)
class QuadParams:
    mass_kg: float = 0.68
    ixx_kgm2: float = 0.007
    iyy_kgm2: float = 0.007
    izz_kgm2: float = 0.012
    arm_m: float = 0.17
    k_thrust_n_per_rpm2: float = 6.11e-8
    k_moment_nm_per_rpm2: float = 1.5e-9
    rotor_min_rpm: float = 1200.0  # idle speed of an armed rotor (ESC minimum)
    rotor_max_rpm: float = 7800.0
    motor_time_constant_s: float = 0.05
    drag_xy_n_per_mps: float = 0.25
    drag_z_n_per_mps: float = 0.10
    angular_drag_nm_per_radps: float = 2e-4

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @property
    def rotor_max_thrust_n(self) -> float:
        return self.k_thrust_n_per_rpm2 * self.rotor_max_rpm**2

    @property
    def rotor_min_thrust_n(self) -> float:
        return self.k_thrust_n_per_rpm2 * self.rotor_min_rpm**2

    @property
    def hover_rpm(self) -> float:
        return math.sqrt(self.weight_n / 4.0 / self.k_thrust_n_per_rpm2)


@dataclass(frozen=True, slots=True)
class QuadState:
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    body_rates_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotor_speeds_rpm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    # Acceleration over the last step (what an ideal accelerometer plus gravity would give).
    acceleration_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    on_ground: bool = True


def level_state_on_ground(position_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> QuadState:
    """A vehicle sitting level on the ground at `position_ned_m` (down clamped to 0)."""
    n, e, d = position_ned_m
    return QuadState(
        position_ned_m=(float(n), float(e), min(float(d), 0.0)),
        attitude_q=(math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)),
        on_ground=d >= 0.0,
    )


def rotor_thrusts_n(rotor_speeds_rpm, params: QuadParams) -> tuple[float, float, float, float]:
    k = params.k_thrust_n_per_rpm2
    r1, r2, r3, r4 = rotor_speeds_rpm
    return (k * r1 * r1, k * r2 * r2, k * r3 * r3, k * r4 * r4)


def step(
    state: QuadState,
    rotor_cmd_rpm: tuple[float, float, float, float],
    wind_ned_mps: tuple[float, float, float],
    dt_s: float,
    params: QuadParams,
) -> QuadState:
    """Advance the rigid body by dt_s.

    Rotor speeds follow the command through the exact discretisation of a first-order lag;
    translation uses the trapezoid rule on velocity (exact for constant acceleration, so free
    fall is exact and gravity alone adds no energy); attitude uses the exponential map of the
    mid-step body rate.
    """
    p = params
    max_rpm = p.rotor_max_rpm
    decay = math.exp(-dt_s / p.motor_time_constant_s)
    c1, c2, c3, c4 = rotor_cmd_rpm
    c1 = 0.0 if c1 < 0.0 else max_rpm if c1 > max_rpm else c1
    c2 = 0.0 if c2 < 0.0 else max_rpm if c2 > max_rpm else c2
    c3 = 0.0 if c3 < 0.0 else max_rpm if c3 > max_rpm else c3
    c4 = 0.0 if c4 < 0.0 else max_rpm if c4 > max_rpm else c4
    w1, w2, w3, w4 = state.rotor_speeds_rpm
    w1 = c1 + (w1 - c1) * decay
    w2 = c2 + (w2 - c2) * decay
    w3 = c3 + (w3 - c3) * decay
    w4 = c4 + (w4 - c4) * decay

    kf = p.k_thrust_n_per_rpm2
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    thrust = kf * (s1 + s2 + s3 + s4)
    arm_kf = p.arm_m * kf
    tau_x = arm_kf * (s4 - s2)
    tau_y = arm_kf * (s1 - s3)
    tau_z = p.k_moment_nm_per_rpm2 * (s2 + s4 - s1 - s3)

    qw, qx, qy, qz = state.attitude_q
    # Rotation matrix body -> NED.
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)

    vn, ve, vd = state.velocity_ned_mps
    an_, ae_, ad_ = vn - wind_ned_mps[0], ve - wind_ned_mps[1], vd - wind_ned_mps[2]
    # Air velocity in body axes (R^T v_air), then linear drag.
    ub = r00 * an_ + r10 * ae_ + r20 * ad_
    vb = r01 * an_ + r11 * ae_ + r21 * ad_
    wb = r02 * an_ + r12 * ae_ + r22 * ad_
    fx = -p.drag_xy_n_per_mps * ub
    fy = -p.drag_xy_n_per_mps * vb
    fz = -p.drag_z_n_per_mps * wb - thrust
    inv_m = 1.0 / p.mass_kg
    acc_n = (r00 * fx + r01 * fy + r02 * fz) * inv_m
    acc_e = (r10 * fx + r11 * fy + r12 * fz) * inv_m
    acc_d = (r20 * fx + r21 * fy + r22 * fz) * inv_m + GRAVITY_MPS2

    # Euler's equations with rotational damping.
    wx, wy, wz = state.body_rates_radps
    ixx, iyy, izz = p.ixx_kgm2, p.iyy_kgm2, p.izz_kgm2
    cw = p.angular_drag_nm_per_radps
    dwx = (tau_x - cw * wx - (izz - iyy) * wy * wz) / ixx
    dwy = (tau_y - cw * wy - (ixx - izz) * wz * wx) / iyy
    dwz = (tau_z - cw * wz - (iyy - ixx) * wx * wy) / izz
    nwx, nwy, nwz = wx + dwx * dt_s, wy + dwy * dt_s, wz + dwz * dt_s

    nvn, nve, nvd = vn + acc_n * dt_s, ve + acc_e * dt_s, vd + acc_d * dt_s
    pn, pe, pd = state.position_ned_m
    half_dt = 0.5 * dt_s
    npn = pn + (vn + nvn) * half_dt
    npe = pe + (ve + nve) * half_dt
    npd = pd + (vd + nvd) * half_dt

    # Attitude: q <- q * exp(omega_mid dt / 2).
    ox, oy, oz = (wx + nwx) * half_dt, (wy + nwy) * half_dt, (wz + nwz) * half_dt
    angle = math.sqrt(ox * ox + oy * oy + oz * oz)
    if angle > 1e-12:
        sin_over = math.sin(angle) / angle
        dw, dx, dy, dz = math.cos(angle), ox * sin_over, oy * sin_over, oz * sin_over
        nqw = qw * dw - qx * dx - qy * dy - qz * dz
        nqx = qw * dx + qx * dw + qy * dz - qz * dy
        nqy = qw * dy - qx * dz + qy * dw + qz * dx
        nqz = qw * dz + qx * dy - qy * dx + qz * dw
        norm = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
        nqw, nqx, nqy, nqz = nqw * norm, nqx * norm, nqy * norm, nqz * norm
    else:
        nqw, nqx, nqy, nqz = qw, qx, qy, qz

    # Ground contact: the ground pushes back, never pulls. A vehicle that reaches down >= 0
    # while the net force does not lift it is stopped there, levelled on its skids (yaw kept).
    on_ground = False
    if npd >= 0.0 and (acc_d >= 0.0 or nvd > 0.0):
        on_ground = True
        npd = 0.0
        nvn = nve = nvd = 0.0
        acc_n = acc_e = acc_d = 0.0
        nwx = nwy = nwz = 0.0
        yaw = math.atan2(2.0 * (nqw * nqz + nqx * nqy), 1.0 - 2.0 * (nqy * nqy + nqz * nqz))
        nqw, nqx, nqy, nqz = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)
        if state.on_ground:
            npn, npe = pn, pe  # static friction: a landed vehicle does not slide

    return QuadState(
        (npn, npe, npd),
        (nvn, nve, nvd),
        (nqw, nqx, nqy, nqz),
        (nwx, nwy, nwz),
        (w1, w2, w3, w4),
        (acc_n, acc_e, acc_d),
        on_ground,
    )


def kinetic_plus_potential_energy_j(state: QuadState, params: QuadParams) -> float:
    """Translational + rotational kinetic energy + gravitational potential (down is -height)."""
    vn, ve, vd = state.velocity_ned_mps
    wx, wy, wz = state.body_rates_radps
    translational = 0.5 * params.mass_kg * (vn * vn + ve * ve + vd * vd)
    rotational = 0.5 * (params.ixx_kgm2 * wx * wx + params.iyy_kgm2 * wy * wy + params.izz_kgm2 * wz * wz)
    potential = -params.mass_kg * GRAVITY_MPS2 * state.position_ned_m[2]
    return translational + rotational + potential
