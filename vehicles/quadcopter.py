"""6-DOF quadcopter rigid body: four rotors with first-order motor lag and battery-voltage sag,
gravity, rotor drag plus parasitic body drag, optional ground effect, ground contact.

Pure function `step(state, rotor_cmd_rpm, wind_ned_mps, dt_s, params, supply_voltage_ratio=1.0)
-> QuadState`, no I/O. Written with plain Python floats, not numpy: for 3- and 4-vectors CPython
float arithmetic is several times faster than numpy's per-call overhead, and this runs at 400 Hz
per vehicle. Airframes other than the default one are data files (vehicles/airframes/*.yaml,
loaded by vehicles/quad_airframes.py).

Where the numbers come from (QuadParams defaults, the "thesis Hummingbird"):
- mass 0.68 kg, inertia diag(0.007, 0.007, 0.012) kg m^2, arm 0.17 m, 8 x 4.5 inch propellers:
  Zhao 2012 thesis, Table 5.2 (AscTec Hummingbird), spec zhao2012_mpc_ch5-7.md section 1.6.
- Rotor thrust k_F = 6.11e-8 N/rpm^2 and moment k_M = 1.5e-9 N m/rpm^2, rotor speed range
  1200..7800 rpm and motor gain k_m = 20 1/s (time constant 0.05 s): Michael, Mellinger, Lindsey,
  Kumar, "The GRASP Multiple Micro-UAV Testbed", IEEE Robotics & Automation Magazine 2010, which
  identified them on the same airframe. The thesis gives none of these (spec section 1.6).
  Per rotor: 0.088 N at idle, 3.72 N at full speed; 4 x 3.72 N = 14.9 N = 2.23 x the 6.67 N weight;
  hover at 5224 rpm. In propeller-coefficient form (T = C_T rho n^2 D^4, Q = C_Q rho n^2 D^5, n in
  rev/s, D = 0.2032 m, rho = 1.225 kg/m^3) these are C_T = 0.105 and C_Q = 0.0127; the other
  shipped airframes scale them to their propeller diameter (see their YAML files).
- Rotor radius 0.1 m: the 8-inch propeller (4 in = 0.1016 m, rounded to the 0.1 m the power model
  in vehicles/battery.py has used; the true radius would lower hover power by 1.6 %).
- Rotor-plane height above the skids 0.06 m: project estimate for the Hummingbird's short
  landing gear (used only when ground effect is switched on).
- Drag, see "Aerodynamic drag" below: 0.25 N/(m/s) in the rotor plane at hover rotor speed, 80 % of
  it rotor drag; 0.10 N/(m/s) along body z; rotational damping 2e-4 N m/(rad/s). Project choices
  (no source gives them for this airframe), of the order of the rotor-induced drag of a 0.5-0.7 kg
  quad. Terminal airspeed at the 0.3 rad tilt limit: 8.3 m/s (tests/test_quadcopter.py).
- Mixer: "+" layout of the thesis (spec section 1.6): rotor 1 front, 2 right, 3 back, 4 left;
  tau_roll = l (T4 - T2), tau_pitch = l (T1 - T3), tau_yaw = (k_M/k_F)(T2 + T4 - T1 - T3).

Motors. Each rotor follows its speed target through the exact discretisation of a first-order lag
(time constant motor_time_constant_s), inside [0, rotor_max_rpm]; rotor_min_rpm is the idle speed
an armed ESC holds (the controllers command it; this model does not impose it, so a disarmed
vehicle can stop its rotors). One time constant for spin-up and spin-down: the only identification
of this airframe (GRASP 2010) gives a single motor gain, ESCs with active braking (complementary
PWM, "damped light") decelerate about as fast as they accelerate, and the controllers' rate loops
are tuned to one lag; a second, unsourced constant would be invented precision.

Thrust sag with battery voltage. An ESC is an open-loop throttle: the commanded speed is read as
throttle = cmd / rotor_max_rpm (clamped to 0..1), and the motor settles where its back-EMF meets
the applied voltage, i.e. at throttle * rotor_max_rpm * supply_voltage_ratio, where the ratio is
the battery voltage over the voltage the commands were scaled for (full charge). So the reachable
rotor speed falls in proportion to the voltage and the thrust with its square (at ratio 0.85 the
maximum thrust is 72 % of full). Ratio 1.0 (the default) reproduces the model without sag exactly;
a ratio slightly above 1 (up to 1 + 1e-6, rounding) is read as 1; NaN, negative or larger ratios
raise ValueError (a voltage passed instead of a ratio must not fly silently at full thrust).
Closed-loop (rpm-governed) ESCs would not sag until saturation; they are not modelled. The
cascaded PID (vehicles/control/pid.py) does not know the voltage: its vertical-velocity integrator
(limit 4 m/s^2) takes up a sag to a ratio of 1 / sqrt(1 + 4 / 9.81) = 0.84 with no altitude error,
below that the vehicle settles lower, and below ratio sqrt(1 / thrust_to_weight) it sinks.

Aerodynamic drag, in body axes on the air-relative velocity (v - wind):
- in the rotor plane (body x, y): F = -(c_body + k_rotor * sum_i omega_i) * v_air_xy. The rotor
  term is the lumped induced drag and blade-flapping drag of the rotors, proportional to rotor
  speed (Mahony, Kumar, Corke, "Multirotor Aerial Vehicles: Modeling, Estimation, and Control of
  Quadrotor", IEEE Robotics & Automation Magazine 19(3), 2012, rotor-drag section; Martin and
  Salaun, "The True Role of Accelerometer Feedback in Quadrotor Control", ICRA 2010, show it
  dominates the in-plane drag of small quads at low speed); c_body is a small parasitic body drag,
  linear (quadratic form drag is not modelled; it matters above ~10 m/s).
  Parametrisation: drag_xy_n_per_mps is the whole in-plane coefficient at hover rotor speed (what a
  flight test measures: the steady speed at a given tilt), rotor_drag_fraction the share of it that
  scales with rotor speed. So k_rotor = fraction * drag_xy / (4 hover_rpm) and c_body =
  (1 - fraction) * drag_xy, precomputed at construction. This keeps the hovering Hummingbird's drag
  what it was, and drag_xy = 0 still means no in-plane drag. Rotor speeds above hover (climbing,
  tilted flight, gusts) drag more, stopped rotors only the body's share.
- along body z: F = -drag_z * w_air (body drag of the vertical fall; rotor drag acts in-plane only).
- rotational damping -angular_drag * omega.

Ground effect (optional, ground_effect_enabled): Cheeseman and Bennett, "The Effect of the Ground
on a Helicopter Rotor in Forward Flight", ARC R&M 3021, 1955 (method of images):
T_IGE / T_OGE = 1 / (1 - (R / 4 z)^2), z the height of the rotor plane above the ground, here
rotor_plane_height_m - down (down = 0 is the ground, the vehicle's skids on it). Applied at
constant rotor speed (the formula is stated at constant power; the common simplification for
multirotor simulation), with one z for all four rotors (tilt ignored), to every rotor's thrust
and so to the roll/pitch torques; the yaw reaction torque is left as it is. It is 1.016 at z = 2 R,
1.004 at 4 R. It diverges at z = R / 4; below z = R / 2 the image-vortex picture is no longer
meaningful, so the ratio is capped at its z = R / 2 value, GROUND_EFFECT_MAX_RATIO = 4/3
(project choice). Off by default, so the default airframe takes off and lands as before (the
SITL tests were tuned on it; on this airframe it would act only in the last ~0.2 m). The Chen and
generic airframe files switch it on. A vehicle that touches down while still braking against it
can lift off once by about a millimetre before the controller eases off (1.3 mm measured on the
Chen airframes, tests/test_quad_airframes.py): the thrust is real, the contact model is rigid.

Frames: NED world, FRD body, quaternion (w, x, y, z) body -> NED. The ground is the plane
down = 0 of the vehicle's local frame (its home). Attitude update: q <- q (cos(a/2), n sin(a/2))
with a = |omega_mid| dt about n = omega_mid / |omega_mid|, omega_mid the mean of the body rates
at the two ends of the step. (Before 2026-12 the step put a where a/2 belongs and turned the body
twice as fast as its rates; tests/test_quadcopter.py checks a torque-free spin.)

Cost (2 shared cores, so figures move with the load): benchmarks/bench_vehicle_step.py,
"quadcopter.step" median, hovering / manoeuvring: 5.02 / 5.91 us before rotor drag, voltage sag
and ground effect, 5.08 / 5.77 us after. Timed alternately in one process on the same recorded
manoeuvre inputs: within the noise of the old step (-8 % .. -1 % over two runs) at the defaults,
+1 % .. +5 % with a voltage ratio below 1 and ground effect on. The new work is a branch on the
ratio, a branch on the ground-effect flag and two precomputed drag terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

GRAVITY_MPS2 = 9.81
GROUND_EFFECT_MAX_RATIO = 4.0 / 3.0  # Cheeseman-Bennett at z = R/2, see the module docstring
_RATIO_ROUNDING = 1e-6  # supply_voltage_ratio up to 1 + this is read as 1


class InvalidQuadParams(ValueError):
    """A QuadParams field is out of range; `field_name` names it."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"QuadParams.{field_name}: {message}")
        self.field_name = field_name
        self.reason = message


# Fields that must be > 0, and those that may be 0 (all must be finite real numbers).
_POSITIVE = (
    "mass_kg",
    "ixx_kgm2",
    "iyy_kgm2",
    "izz_kgm2",
    "arm_m",
    "k_thrust_n_per_rpm2",
    "k_moment_nm_per_rpm2",
    "rotor_max_rpm",
    "motor_time_constant_s",
    "rotor_radius_m",
    "rotor_plane_height_m",
)
_NON_NEGATIVE = (
    "rotor_min_rpm",
    "drag_xy_n_per_mps",
    "drag_z_n_per_mps",
    "angular_drag_nm_per_radps",
    "rotor_drag_fraction",
)


# init=False: the constructor below checks every value's type before it is stored, so a wrong type
# is refused by name (InvalidQuadParams) in the compiled build too, whose typed attributes would
# otherwise raise a bare TypeError first (vehicles/native.py).
@dataclass(frozen=True, slots=True, init=False)
class QuadParams:
    mass_kg: float = 0.68
    ixx_kgm2: float = 0.007
    iyy_kgm2: float = 0.007
    izz_kgm2: float = 0.012
    arm_m: float = 0.17  # centre to each rotor axis ("+" layout)
    k_thrust_n_per_rpm2: float = 6.11e-8
    k_moment_nm_per_rpm2: float = 1.5e-9
    rotor_min_rpm: float = 1200.0  # idle speed of an armed rotor (ESC minimum)
    rotor_max_rpm: float = 7800.0  # at full throttle and full battery voltage
    motor_time_constant_s: float = 0.05
    drag_xy_n_per_mps: float = 0.25  # whole rotor-plane drag at hover rotor speed
    drag_z_n_per_mps: float = 0.10
    angular_drag_nm_per_radps: float = 2e-4
    rotor_drag_fraction: float = 0.8  # share of drag_xy that scales with rotor speed
    rotor_radius_m: float = 0.1
    rotor_plane_height_m: float = 0.06  # rotor plane above the bottom of the skids
    ground_effect_enabled: bool = False
    # Derived in __post_init__ (not arguments): the two terms of the rotor-plane drag.
    body_drag_xy_n_per_mps: float = field(init=False, repr=False, compare=False)
    rotor_drag_n_per_mps_per_rpm: float = field(init=False, repr=False, compare=False)

    def __init__(self, **values: Any) -> None:
        """Keyword arguments only, every field optional (its default above)."""
        for f in fields(QuadParams):
            if not f.init:
                continue
            v = values.pop(f.name, f.default)
            if f.name == "ground_effect_enabled":
                if not isinstance(v, bool):
                    raise InvalidQuadParams(f.name, f"must be true or false, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, int | float):
                raise InvalidQuadParams(f.name, f"must be a number, got {v!r}")
            elif not math.isfinite(v):
                raise InvalidQuadParams(f.name, f"must be finite, got {v!r}")
            else:
                v = float(v)
            object.__setattr__(self, f.name, v)
        if values:
            raise TypeError(f"QuadParams got unknown parameter(s): {', '.join(sorted(values))}")
        self._check_ranges()

    def _check_ranges(self) -> None:
        for name in _POSITIVE:
            if not getattr(self, name) > 0.0:
                raise InvalidQuadParams(name, f"must be > 0, got {getattr(self, name)!r}")
        for name in _NON_NEGATIVE:
            if not getattr(self, name) >= 0.0:
                raise InvalidQuadParams(name, f"must be >= 0, got {getattr(self, name)!r}")
        if self.rotor_drag_fraction > 1.0:
            raise InvalidQuadParams("rotor_drag_fraction", f"must be <= 1, got {self.rotor_drag_fraction!r}")
        if not self.rotor_min_rpm < self.rotor_max_rpm:
            raise InvalidQuadParams(
                "rotor_min_rpm",
                f"idle speed {self.rotor_min_rpm!r} must be below rotor_max_rpm {self.rotor_max_rpm!r}",
            )
        drag_xy = self.drag_xy_n_per_mps
        fraction = self.rotor_drag_fraction
        object.__setattr__(self, "body_drag_xy_n_per_mps", drag_xy * (1.0 - fraction))
        object.__setattr__(self, "rotor_drag_n_per_mps_per_rpm", fraction * drag_xy / (4.0 * self.hover_rpm))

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

    @property
    def thrust_to_weight(self) -> float:
        """Full thrust of the four rotors (full battery, out of ground effect) over the weight."""
        return 4.0 * self.rotor_max_thrust_n / self.weight_n


# Not frozen: built every physics step (or position-loop step), and a frozen dataclass costs 1.7 us
# to build against 0.35 us. Treat it as immutable all the same: every step returns a new one. The
# constructor is written out (init=False) so that the compiled build (vehicles/native.py) compiles
# it too; the dataclass's generated one would stay interpreted.
@dataclass(slots=True, init=False)
class QuadState:
    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    attitude_q: tuple[float, float, float, float]
    body_rates_radps: tuple[float, float, float]
    rotor_speeds_rpm: tuple[float, float, float, float]
    # Acceleration over the last step (what an ideal accelerometer plus gravity would give).
    acceleration_ned_mps2: tuple[float, float, float]
    on_ground: bool

    def __init__(
        self,
        position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        attitude_q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
        body_rates_radps: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rotor_speeds_rpm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        acceleration_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0),
        on_ground: bool = True,
    ) -> None:
        self.position_ned_m = position_ned_m
        self.velocity_ned_mps = velocity_ned_mps
        self.attitude_q = attitude_q
        self.body_rates_radps = body_rates_radps
        self.rotor_speeds_rpm = rotor_speeds_rpm
        self.acceleration_ned_mps2 = acceleration_ned_mps2
        self.on_ground = on_ground


def level_state_on_ground(position_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> QuadState:
    """A vehicle sitting level on the ground at `position_ned_m` (down clamped to 0)."""
    n, e, d = position_ned_m
    return QuadState(
        position_ned_m=(float(n), float(e), min(float(d), 0.0)),
        attitude_q=(math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)),
        on_ground=d >= 0.0,
    )


def rotor_thrusts_n(rotor_speeds_rpm, params: QuadParams) -> tuple[float, float, float, float]:
    """Thrust of each rotor out of ground effect, k_F omega^2 (what the power model costs)."""
    k = params.k_thrust_n_per_rpm2
    r1, r2, r3, r4 = rotor_speeds_rpm
    return (k * r1 * r1, k * r2 * r2, k * r3 * r3, k * r4 * r4)


def ground_effect_thrust_ratio(rotor_height_m: float, rotor_radius_m: float) -> float:
    """Cheeseman-Bennett T_IGE / T_OGE = 1 / (1 - (R / 4 z)^2), capped at z = R/2 (ratio 4/3).

    `rotor_height_m` is the rotor plane's height above the ground; at or below R/2 (including
    on or under the ground) the cap applies.
    """
    if rotor_height_m <= 0.5 * rotor_radius_m:
        return GROUND_EFFECT_MAX_RATIO
    r = rotor_radius_m / (4.0 * rotor_height_m)
    return 1.0 / (1.0 - r * r)


def _checked_voltage_ratio(ratio: float) -> float:
    if 0.0 <= ratio <= 1.0:
        return ratio
    if 1.0 < ratio <= 1.0 + _RATIO_ROUNDING:
        return 1.0
    raise ValueError(
        f"supply_voltage_ratio must be battery voltage / full-charge voltage, in [0, 1]; got {ratio!r}"
    )


def step(
    state: QuadState,
    rotor_cmd_rpm: tuple[float, float, float, float],
    wind_ned_mps: tuple[float, float, float],
    dt_s: float,
    params: QuadParams,
    supply_voltage_ratio: float = 1.0,
) -> QuadState:
    """Advance the rigid body by dt_s.

    Rotor speeds follow the command (times the supply voltage ratio, see the module docstring)
    through the exact discretisation of a first-order lag; translation uses the trapezoid rule on
    velocity (exact for constant acceleration, so free fall is exact and gravity alone adds no
    energy); attitude uses the exponential map of the mid-step body rate.
    """
    p = params
    max_rpm = p.rotor_max_rpm
    decay = math.exp(-dt_s / p.motor_time_constant_s)
    c1, c2, c3, c4 = rotor_cmd_rpm
    c1 = 0.0 if c1 < 0.0 else max_rpm if c1 > max_rpm else c1
    c2 = 0.0 if c2 < 0.0 else max_rpm if c2 > max_rpm else c2
    c3 = 0.0 if c3 < 0.0 else max_rpm if c3 > max_rpm else c3
    c4 = 0.0 if c4 < 0.0 else max_rpm if c4 > max_rpm else c4
    if supply_voltage_ratio != 1.0:
        # Open-loop ESC: the steady speed of a throttle setting scales with the supply voltage.
        v = _checked_voltage_ratio(supply_voltage_ratio)
        c1, c2, c3, c4 = c1 * v, c2 * v, c3 * v, c4 * v
    w1, w2, w3, w4 = state.rotor_speeds_rpm
    w1 = c1 + (w1 - c1) * decay
    w2 = c2 + (w2 - c2) * decay
    w3 = c3 + (w3 - c3) * decay
    w4 = c4 + (w4 - c4) * decay

    kf = p.k_thrust_n_per_rpm2
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    thrust = kf * (s1 + s2 + s3 + s4)
    arm_kf = p.arm_m * kf
    pn, pe, pd = state.position_ned_m
    if p.ground_effect_enabled:
        ge = ground_effect_thrust_ratio(p.rotor_plane_height_m - pd, p.rotor_radius_m)
        thrust *= ge
        arm_kf *= ge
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
    # Air velocity in body axes (R^T v_air), then body drag plus rotor drag in the rotor plane.
    ub = r00 * an_ + r10 * ae_ + r20 * ad_
    vb = r01 * an_ + r11 * ae_ + r21 * ad_
    wb = r02 * an_ + r12 * ae_ + r22 * ad_
    c_xy = p.body_drag_xy_n_per_mps + p.rotor_drag_n_per_mps_per_rpm * (w1 + w2 + w3 + w4)
    fx = -c_xy * ub
    fy = -c_xy * vb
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
    half_dt = 0.5 * dt_s
    npn = pn + (vn + nvn) * half_dt
    npe = pe + (ve + nve) * half_dt
    npd = pd + (vd + nvd) * half_dt

    # Attitude: q <- q * exp(omega_mid dt / 2).
    # Half the rotation angle: the mean rate (w + w') / 2 times dt / 2. (Until 2026-12 this was
    # the whole angle, which turned the body at twice its rate; tests/test_quadcopter.py checks.)
    quarter_dt = 0.25 * dt_s
    ox, oy, oz = (wx + nwx) * quarter_dt, (wy + nwy) * quarter_dt, (wz + nwz) * quarter_dt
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
