"""Nonlinear 6-DOF rigid-body fixed-wing model of a small UAV (the Aerosonde), launcher and belly skid.

Pure function `step(state, controls, wind_ned_mps, dt_s, params) -> SixDofState`, no I/O, plain
Python floats (it runs at 400 Hz per vehicle). It is the plant of Zhu 2017 section 2.2 (spec
zhu2017_consensus.md section 2, eqs. (3)-(6)): 12 states, inputs aileron, elevator, rudder,
throttle. The NDI flight control that flies it is vehicles/control/fixed_wing_ndi.py.

State (12 degrees of freedom, 13 numbers): position NED, the inertial (ground) velocity in body
axes (u, v, w), the attitude quaternion (w, x, y, z) body FRD -> NED (vehicles/frames.py) and
the body rates (p, q, r). (u, v, w) instead of Zhu's (V, alpha, beta): the same state, but the
equations have no singularity at V = 0 or beta = 90 deg and a changing wind (gusts) enters
correctly (the airframe's momentum is inertial; only the aerodynamics see the air).

Equations (Beard & McLain 2012, ch. 3 and 4; identical to Zhu's (3)-(6) rewritten in body axes):
- Translation: m (u_dot, v_dot, w_dot) = m (r v - q w, p w - r u, q u - p v) + F_gravity + F_aero
  + (T, 0, 0); gravity rotated into the body with the quaternion.
- Rotation: p_dot = (c1 r + c2 p) q + c3 L + c4 N, q_dot = c5 p r - c6 (p^2 - r^2) + c7 M,
  r_dot = (c8 p - c2 r) q + c4 L + c9 N, with c1..c9 of Zhu eq. (5) (Stevens & Lewis' Gamma
  constants; J_xz product of inertia).
- Kinematics: q_dot = 1/2 q (x) (0, p, q, r) (quaternion, renormalised each step: no gimbal
  lock in a loop or a vertical climb); position_dot = R(q) (u, v, w).
- Aerodynamics on the air-relative velocity v_r = (u, v, w) - R^T wind (B&M eq. (2.8)): airspeed
  V, alpha = atan2(w_r, u_r), beta = asin(v_r / V), qbar = rho V^2 / 2:
  lift CL(alpha) + CL_q c q / 2V + CL_de de, drag CD(alpha) + CD_q c q / 2V + CD_de de, rotated
  from the stability into the body axes (B&M eq. (4.19)); side force, roll, pitch and yaw moments
  linear in beta, p b / 2V, r b / 2V, alpha, q c / 2V and the surfaces (B&M eqs. (4.14)-(4.16)).
- Stall (B&M eqs. (4.9)-(4.10)): CL(alpha) = (1 - sigma) (CL0 + CL_alpha alpha)
  + sigma 2 sign(alpha) sin^2(alpha) cos(alpha), sigma = (1 + e^(-M (a - a0)) + e^(M (a + a0)))
  / ((1 + e^(-M (a - a0))) (1 + e^(M (a + a0)))), M = 50, a0 = 0.4712 rad. Lift peaks at
  `stall_alpha_rad` (CL_max, computed from the curve) and falls away past it; the state's
  `stalled` flag is alpha beyond the peak (either sign). Drag: B&M's CD_p + CL_lin^2 / (pi e AR)
  blended with the same sigma into a flat plate CD_p + 2 sin^2(alpha) (project addition: without
  it a stalled wing would have less drag than the attached one at the same alpha).
- The minimum level-flight airspeed follows: V_stall = sqrt(2 m g / (rho S CL_max)). With the
  Aerosonde numbers CL_max = 1.63 at alpha = 23.6 deg and V_stall = 15.5 m/s (wing only; the
  elevator's own lift, CL_delta_e de with the book's sign, lets `trim` go down to ~0.95 V_stall).

Propulsion (project model, documented because the book's is not usable here): B&M 2012 use
T = 1/2 rho S_prop C_prop ((k_motor dt)^2 - V^2), whose k_motor = 80 gives 820 N static thrust
and, at idle, a windmill drag of 190 N at 39 m/s. Instead a fixed-pitch propeller at its governed
rpm: the thrust coefficient falls about linearly with the advance ratio, so
T = throttle T_static (1 - u_r / V_pitch), zero at the pitch speed and never negative (idle =
no thrust, no windmill drag). T_static = 70 N (T/W 0.53) and V_pitch = 89 m/s are sized so that
full-throttle level flight tops out at V_max = 47 m/s (Zhu 2017; 33 N drag there) and 39 m/s
level needs about 60 % throttle, with 4.8 m/s of climb in hand at 39 m/s. Power for the battery
model: vehicles/fixed_wing.propulsion_power_w (T max(V, v_induced) / eta) with the airframe's
20 in propeller, through the performance figures `performance_params`.

Numbers (vehicles/airframes/aerosonde.yaml; SixDofParams defaults are the same, a test checks):
- Mass 13.5 kg, J_x 0.8244, J_y 1.135, J_z 1.759, J_xz 0.1204 kg m^2, S 0.55 m^2, b 2.8956 m,
  c 0.18994 m, e 0.9, and every aerodynamic coefficient: Beard & McLain 2012, appendix E (the
  Aerosonde table), written from memory of the book. Least sure of: CL_delta_e = -0.36 (the
  sign; a tail elevator's lift is usually positive with trailing edge down) and Cn_delta_a =
  +0.06 (proverse rather than the usual adverse yaw). The rest (CL0 0.28, CL_alpha 3.45, CD_p
  0.0437, Cm0 -0.02338, Cm_alpha -0.38, Cm_q -3.6, Cm_delta_e -0.5, M 50, alpha0 0.4712, CY_beta
  -0.98, Cl_beta -0.12, Cl_p -0.26, Cl_r 0.14, Cl_delta_a 0.08, Cl_delta_r 0.105, Cn_beta 0.25,
  Cn_p 0.022, Cn_r -0.35, Cn_delta_r -0.032, CY_delta_r -0.17) I recall with confidence.
- Air density 1.225 kg/m^3 (ISA sea level; the book uses 1.2682).
- Surfaces +-25 deg: project choice (typical servo throw of a small UAV).
- Envelope (the FixedWingParams the guidance flies, `performance_params`): min airspeed 22 m/s
  (1.42 V_stall, margin for the 45 deg bank's load factor 1.41), cruise 39 m/s (Zhu's V_ref),
  max 47 m/s (Zhu's V_max, the full-throttle level speed), bank 45 deg, climb 4 m/s (sustainable
  at 39 m/s, 4.8 m/s available), sink 5 m/s: project choices.
- Trim at 39 m/s: alpha -0.58 deg, elevator -2.2 deg, throttle 0.59 (23 N).

Ground (the Aerosonde has no wheels: it is launched from a car-top cradle and lands on its belly):
- Launcher (1.5 m cradle, 0.10 rad pitch, 6 m/s^2, release at 25 m/s = 1.6 V_stall: project
  choices after the Aerosonde's car-top launch): a plane at rest sits on the cradle,
  `rail_height_m` above the ground, pitched `rail_pitch_rad` nose up (the angle of attack at
  which the wing carries the weight at the release airspeed, so it leaves the rail without
  dropping or ballooning). With `Controls.launch` set the cradle accelerates it along its yaw at
  `launch_acceleration_mps2` (a car driving off; the propeller's thrust is included in that
  figure) and releases it when the airspeed along the rail reaches
  `launch_release_airspeed_mps`, with zero body rates: from then it is the free rigid body.
  Without `launch` it stays put.
- Belly skid: reaching down = 0 in the air is a touchdown. The vertical velocity is stopped and
  recorded in `touchdown_descent_mps` (down positive, the number a landing is judged by), the
  attitude is levelled (roll, pitch 0, yaw kept), rates zeroed, and the horizontal ground velocity
  slides along its track decelerated by Coulomb friction mu g (mu = 0.45, a belly on grass) until
  it stops. A plane that has landed can be launched again (the cradle is put under it).
- Wind: on the cradle and on the ground the plane moves with the ground; the airspeed is then the
  ground velocity minus the wind (a headwind lets it leave the rail at a lower ground speed).

Derived outputs each step, for the autopilot and telemetry (the same names as
vehicles.fixed_wing.FixedWingState): velocity_ned_mps (ground), acceleration_ned_mps2 (over the
step), airspeed_mps, alpha/beta, heading_rad (direction of the horizontal AIR velocity: what the
guidance's wind triangle calls heading; it differs from the yaw by the sideslip; on the ground it
is the yaw), climb_rate_mps
(air-relative, up positive), thrust_n, bank/pitch/yaw in `euler_rad`.

Integration: explicit midpoint (RK2) with the controls and the wind held over the step. The
fastest open-loop mode is the roll subsidence, about -21 1/s at 47 m/s, and the NDI rate loop
closes at 20 rad/s; at dt = 2.5 ms lambda dt ~ 0.05, deep inside RK2's stability region.

Bad input: a non-finite control is replaced by its neutral value (0, throttle 0), controls are
clipped to the surface limits and [0, 1]; a non-finite wind is taken as calm; dt <= 0 returns the
state unchanged. A state that still becomes non-finite (it cannot with finite inputs and
the clipped controls; the soak test drives it with garbage) raises FloatingPointError rather
than handing NaN on.

Cost: about 9-11 us per 400 Hz step on the development machine (two derivative evaluations
with every coefficient in locals, a NamedTuple state), measured with timeit on one cruise step
(no test times it: the shared CI machine is too noisy for a timing bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from vehicles.frames import euler_from_quat, quat_from_euler

GRAVITY_MPS2 = 9.81
NAN = math.nan
_exp = math.exp
_sin = math.sin
_cos = math.cos
_sqrt = math.sqrt
_atan2 = math.atan2
_asin = math.asin
_isfinite = math.isfinite


@dataclass(frozen=True, slots=True)
class SixDofParams:
    """Airframe data (defaults: the Aerosonde of vehicles/airframes/aerosonde.yaml)."""

    mass_kg: float = 13.5
    jx_kgm2: float = 0.8244
    jy_kgm2: float = 1.135
    jz_kgm2: float = 1.759
    jxz_kgm2: float = 0.1204
    wing_area_m2: float = 0.55
    span_m: float = 2.8956
    chord_m: float = 0.18994
    oswald_efficiency: float = 0.9
    air_density_kgpm3: float = 1.225
    cl0: float = 0.28
    cl_alpha: float = 3.45
    cl_q: float = 0.0
    cl_de: float = -0.36
    cd_p: float = 0.0437
    cd_q: float = 0.0
    cd_de: float = 0.0
    cm0: float = -0.02338
    cm_alpha: float = -0.38
    cm_q: float = -3.6
    cm_de: float = -0.5
    blend_rate: float = 50.0
    blend_alpha0_rad: float = 0.4712
    cy0: float = 0.0
    cy_beta: float = -0.98
    cy_p: float = 0.0
    cy_r: float = 0.0
    cy_da: float = 0.0
    cy_dr: float = -0.17
    cl_roll0: float = 0.0
    cl_beta: float = -0.12
    cl_p: float = -0.26
    cl_r: float = 0.14
    cl_da: float = 0.08
    cl_dr: float = 0.105
    cn0: float = 0.0
    cn_beta: float = 0.25
    cn_p: float = 0.022
    cn_r: float = -0.35
    cn_da: float = 0.06
    cn_dr: float = -0.032
    static_thrust_n: float = 70.0
    pitch_speed_mps: float = 89.0
    propeller_diameter_m: float = 0.508
    propulsion_efficiency: float = 0.5
    avionics_power_w: float = 15.0
    max_aileron_rad: float = 0.4363
    max_elevator_rad: float = 0.4363
    max_rudder_rad: float = 0.4363
    rail_height_m: float = 1.5
    rail_pitch_rad: float = 0.10
    launch_acceleration_mps2: float = 6.0
    launch_release_airspeed_mps: float = 25.0
    skid_friction_coeff: float = 0.45
    min_airspeed_mps: float = 22.0
    cruise_airspeed_mps: float = 39.0
    max_airspeed_mps: float = 47.0
    max_bank_rad: float = 0.7854  # 45 deg
    max_climb_mps: float = 4.0
    max_sink_mps: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and _isfinite(v)):
                raise ValueError(f"SixDofParams.{f.name} must be a finite number, got {v!r}")
        for name in (
            "mass_kg",
            "jx_kgm2",
            "jy_kgm2",
            "jz_kgm2",
            "wing_area_m2",
            "span_m",
            "chord_m",
            "oswald_efficiency",
            "air_density_kgpm3",
            "blend_rate",
            "blend_alpha0_rad",
            "pitch_speed_mps",
            "propeller_diameter_m",
            "propulsion_efficiency",
            "max_aileron_rad",
            "max_elevator_rad",
            "max_rudder_rad",
            "launch_acceleration_mps2",
            "launch_release_airspeed_mps",
            "min_airspeed_mps",
            "max_bank_rad",
            "max_climb_mps",
            "max_sink_mps",
        ):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"SixDofParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.jx_kgm2 * self.jz_kgm2 <= self.jxz_kgm2**2:
            raise ValueError("SixDofParams: inertia not positive definite (jx jz <= jxz^2)")
        if not self.min_airspeed_mps < self.cruise_airspeed_mps <= self.max_airspeed_mps:
            raise ValueError("SixDofParams: need min_airspeed < cruise_airspeed <= max_airspeed")
        if self.static_thrust_n < 0.0 or self.skid_friction_coeff < 0.0 or self.rail_height_m < 0.0:
            raise ValueError("SixDofParams: thrust, skid friction and rail height must be >= 0")

    @property
    def aspect_ratio(self) -> float:
        return self.span_m * self.span_m / self.wing_area_m2

    @property
    def induced_drag_factor(self) -> float:
        """k of the attached-flow drag CD_p + k CL_lin^2 (module docstring, "Drag"): 1 / (pi e AR)."""
        return 1.0 / (math.pi * self.oswald_efficiency * self.aspect_ratio)

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @property
    def stall_alpha_rad(self) -> float:
        return _stall_point(self)[0]

    @property
    def max_lift_coeff(self) -> float:
        return _stall_point(self)[1]

    @property
    def stall_airspeed_mps(self) -> float:
        """Minimum level-flight airspeed, wings level: all of CL_max carries the weight."""
        return _sqrt(2.0 * self.weight_n / (self.air_density_kgpm3 * self.wing_area_m2 * self.max_lift_coeff))

    def thrust_n(self, throttle: float, axial_airspeed_mps: float) -> float:
        x = 1.0 - axial_airspeed_mps / self.pitch_speed_mps
        return throttle * self.static_thrust_n * (x if x > 0.0 else 0.0)


# ---------------------------------------------------------------------- aerodynamics
def lift_coeff(alpha_rad: float, p: SixDofParams) -> float:
    """CL(alpha): linear lift blended into flat-plate lift past stall (B&M eq. (4.9))."""
    return _coeffs(alpha_rad, p)[0]


def drag_coeff(alpha_rad: float, p: SixDofParams) -> float:
    return _coeffs(alpha_rad, p)[1]


def _coeffs(a: float, p: SixDofParams) -> tuple[float, float]:
    m = p.blend_rate
    a0 = p.blend_alpha0_rad
    x1 = -m * (a - a0)
    x2 = m * (a + a0)
    # exp overflows beyond ~709: sigma is 1 there anyway.
    if x1 > 700.0 or x2 > 700.0:
        sigma = 1.0
    else:
        e1 = _exp(x1)
        e2 = _exp(x2)
        sigma = (1.0 + e1 + e2) / ((1.0 + e1) * (1.0 + e2))
    sa = _sin(a)
    ca = _cos(a)
    cl_lin = p.cl0 + p.cl_alpha * a
    plate = 2.0 * sa * sa
    cl = (1.0 - sigma) * cl_lin + sigma * (plate * ca if a >= 0.0 else -plate * ca)
    cd = p.cd_p + (1.0 - sigma) * cl_lin * cl_lin * p.induced_drag_factor + sigma * plate
    return cl, cd


_STALL_CACHE: dict[int, tuple[SixDofParams, float, float]] = {}


def _stall_point(p: SixDofParams) -> tuple[float, float]:
    hit = _STALL_CACHE.get(id(p))
    if hit is not None and hit[0] is p:
        return hit[1], hit[2]
    best_a, best_cl = 0.0, -math.inf
    for k in range(0, 1001):  # 0 .. 0.8 rad by 0.8 mrad
        a = 0.0008 * k
        cl = _coeffs(a, p)[0]
        if cl > best_cl:
            best_a, best_cl = a, cl
    _STALL_CACHE[id(p)] = (p, best_a, best_cl)
    return best_a, best_cl


# ---------------------------------------------------------------------- state and inputs
class Controls(NamedTuple):
    """Surface deflections in rad with B&M's sign conventions (a positive aileron rolls right,
    Cl_delta_a > 0; a positive elevator pitches nose down, Cm_delta_e < 0; a positive rudder
    yaws left, Cn_delta_r < 0) and the throttle in [0, 1]. `launch` fires the launcher while
    on the ground."""

    aileron_rad: float = 0.0
    elevator_rad: float = 0.0
    rudder_rad: float = 0.0
    throttle: float = 0.0
    launch: bool = False


NEUTRAL = Controls()


class SixDofState(NamedTuple):
    """The airframe's state (a NamedTuple: built 400 times a second, and tuples are the cheapest
    immutable record in CPython; use `_replace` to change a field)."""

    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_body_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # inertial velocity, body axes
    attitude_q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    body_rates_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    on_ground: bool = True  # on the launcher cradle or on the ground
    on_launcher: bool = True
    stalled: bool = False
    touchdown_descent_mps: float = NAN  # down positive at the last touchdown; NaN before one
    # Derived each step:
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airspeed_mps: float = 0.0
    alpha_rad: float = 0.0
    beta_rad: float = 0.0
    heading_rad: float = 0.0  # direction of the horizontal air velocity (yaw on the ground or slow)
    climb_rate_mps: float = 0.0  # air-relative, up positive
    thrust_n: float = 0.0
    controls: Controls = NEUTRAL  # what was applied over the last step (after limits)

    @property
    def euler_rad(self) -> tuple[float, float, float]:
        return euler_from_quat(self.attitude_q)


def _rot(q0, q1, q2, q3):
    """Rotation matrix body -> NED rows."""
    return (
        1.0 - 2.0 * (q2 * q2 + q3 * q3),
        2.0 * (q1 * q2 - q0 * q3),
        2.0 * (q1 * q3 + q0 * q2),
        2.0 * (q1 * q2 + q0 * q3),
        1.0 - 2.0 * (q1 * q1 + q3 * q3),
        2.0 * (q2 * q3 - q0 * q1),
        2.0 * (q1 * q3 - q0 * q2),
        2.0 * (q2 * q3 + q0 * q1),
        1.0 - 2.0 * (q1 * q1 + q2 * q2),
    )


def _finish(
    pos, vb, q, rates, on_ground, on_launcher, touchdown, old_vel, wind, controls, thrust, dt_s, p
) -> SixDofState:
    """Derived outputs at the new state. `thrust` None: the throttle of `controls` at this
    state's body-x airspeed (the flight case); the ground cases pass their own figure.
    The rotation is written out rather than taken from _rot: this runs every step and the call
    plus unpacking costs about 2 % of it."""
    q0, q1, q2, q3 = q
    r11 = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    r12 = 2.0 * (q1 * q2 - q0 * q3)
    r13 = 2.0 * (q1 * q3 + q0 * q2)
    r21 = 2.0 * (q1 * q2 + q0 * q3)
    r22 = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    r23 = 2.0 * (q2 * q3 - q0 * q1)
    r31 = 2.0 * (q1 * q3 - q0 * q2)
    r32 = 2.0 * (q2 * q3 + q0 * q1)
    r33 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    u, v, w = vb
    vn = r11 * u + r12 * v + r13 * w
    ve = r21 * u + r22 * v + r23 * w
    vd = r31 * u + r32 * v + r33 * w
    an, ae, ad = vn - wind[0], ve - wind[1], vd - wind[2]
    ur = r11 * an + r21 * ae + r31 * ad
    vr = r12 * an + r22 * ae + r32 * ad
    wr = r13 * an + r23 * ae + r33 * ad
    va = _sqrt(ur * ur + vr * vr + wr * wr)
    if va > 1e-6:
        alpha = _atan2(wr, ur)
        s = vr / va
        beta = _asin(s if s < 1.0 else 1.0) if s > -1.0 else -0.5 * math.pi
    else:
        alpha = beta = 0.0
    h_air = an * an + ae * ae
    heading = _atan2(r21, r11) if on_ground or h_air < 1.0 else _atan2(ae, an)  # yaw on the ground
    if thrust is None:
        thrust = p.thrust_n(controls.throttle, ur)
    stall_a = _derived(p)[3]
    stalled = (not on_ground) and (alpha > stall_a or alpha < -stall_a)
    inv_dt = 1.0 / dt_s
    return SixDofState(
        pos,
        vb,
        q,
        rates,
        on_ground,
        on_launcher,
        stalled,
        touchdown,
        (vn, ve, vd),
        ((vn - old_vel[0]) * inv_dt, (ve - old_vel[1]) * inv_dt, (vd - old_vel[2]) * inv_dt),
        va,
        alpha,
        beta,
        heading,
        -ad,
        thrust,
        controls,
    )


def state_on_launcher(
    position_ned_m=(0.0, 0.0, 0.0), heading_rad: float = 0.0, params: SixDofParams | None = None
):
    """At rest on the launcher cradle at (north, east) of `position_ned_m`, pointing along `heading_rad`."""
    p = params or DEFAULT_PARAMS
    q = quat_from_euler(0.0, p.rail_pitch_rad, float(heading_rad))
    return SixDofState(
        position_ned_m=(float(position_ned_m[0]), float(position_ned_m[1]), -p.rail_height_m),
        attitude_q=q,
        heading_rad=float(heading_rad),
        on_ground=True,
        on_launcher=True,
    )


def state_in_flight(
    position_ned_m,
    heading_rad: float,
    airspeed_mps: float,
    params: SixDofParams,
    wind_ned_mps=(0.0, 0.0, 0.0),
) -> SixDofState:
    """Trimmed straight and level flight (trim from `trim`), with its trim controls applied."""
    t = trim(airspeed_mps, params)
    q = quat_from_euler(0.0, t.alpha_rad, float(heading_rad))
    v = float(airspeed_mps)
    ca, sa = _cos(t.alpha_rad), _sin(t.alpha_rad)
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = _rot(*q)
    wn, we, wd = wind_ned_mps
    # Inertial velocity = air velocity + wind, in body axes.
    ub = v * ca + r11 * wn + r21 * we + r31 * wd
    vb = r12 * wn + r22 * we + r32 * wd
    wb = v * sa + r13 * wn + r23 * we + r33 * wd
    ctl = Controls(0.0, t.elevator_rad, 0.0, t.throttle)
    vel = (r11 * ub + r12 * vb + r13 * wb, r21 * ub + r22 * vb + r23 * wb, r31 * ub + r32 * vb + r33 * wb)
    # The old velocity is the new one: a zero acceleration (whatever dt_s, 1.0 here).
    return _finish(
        tuple(float(x) for x in position_ned_m),
        (ub, vb, wb),
        q,
        (0.0, 0.0, 0.0),
        False,
        False,
        NAN,
        vel,
        tuple(wind_ned_mps),
        ctl,
        None,
        1.0,
        params,
    )


# ---------------------------------------------------------------------- trim
@dataclass(frozen=True, slots=True)
class Trim:
    alpha_rad: float
    elevator_rad: float
    throttle: float  # may exceed 1 when the speed is beyond what the engine can hold
    thrust_n: float


def trim(airspeed_mps: float, p: SixDofParams, climb_rate_mps: float = 0.0) -> Trim:
    """Wings-level steady flight at `airspeed_mps` and `climb_rate_mps` (no wind, beta = 0, q = 0).

    Newton iteration on alpha for the force balance normal to the path with T from the axial
    balance; then Cm = 0 gives the elevator. Raises ValueError when no trim exists below stall.
    """
    v = float(airspeed_mps)
    if not (_isfinite(v) and v > 0.0):
        raise ValueError(f"trim airspeed must be finite and > 0, got {airspeed_mps!r}")
    sg = max(-1.0, min(1.0, climb_rate_mps / v))
    gamma = math.asin(sg)
    qs = 0.5 * p.air_density_kgpm3 * v * v * p.wing_area_m2
    w = p.weight_n

    def residual(a):
        de = -(p.cm0 + p.cm_alpha * a) / p.cm_de
        cl, cd = _coeffs(a, p)
        lift = qs * (cl + p.cl_de * de)
        drag = qs * (cd + p.cd_de * de)
        # Along the body x-axis (thrust) and normal to the path.
        thrust = (drag + w * math.sin(gamma)) / _cos(a)
        normal = lift + thrust * _sin(a) - w * math.cos(gamma)
        return normal, de, thrust

    a = 0.05
    for _ in range(50):
        f, de, thrust = residual(a)
        f2, _, _ = residual(a + 1e-6)
        d = (f2 - f) / 1e-6
        if d <= 0.0:
            break
        step_a = -f / d
        a += max(-0.05, min(0.05, step_a))
        if abs(step_a) < 1e-12:
            break
    f, de, thrust = residual(a)
    if abs(f) > 1e-6 * w or a > p.stall_alpha_rad:
        raise ValueError(f"no trim at {v} m/s: the wing cannot carry the weight below stall")
    ua = v * _cos(a)
    avail = p.thrust_n(1.0, ua)
    return Trim(a, de, thrust / avail if avail > 0.0 else math.inf, thrust)


def max_level_airspeed_mps(p: SixDofParams) -> float:
    """Top speed in level flight at full throttle (bisection on throttle(trim) = 1)."""
    lo, hi = p.stall_airspeed_mps * 1.05, p.pitch_speed_mps * 0.999
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if trim(mid, p).throttle < 1.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------- dynamics
_DERIVED: dict[int, tuple] = {}


def _derived(p: SixDofParams) -> tuple:
    """Constants of the hot loop, computed once per params object: the Gamma constants c1..c9
    of Zhu eq. (5), the induced-drag factor, the stall alpha and the coefficients packed in a
    tuple (locals are much faster than attribute look-ups in CPython)."""
    hit = _DERIVED.get(id(p))
    if hit is not None and hit[0] is p:
        return hit
    jx, jy, jz, jxz = p.jx_kgm2, p.jy_kgm2, p.jz_kgm2, p.jxz_kgm2
    gam = jx * jz - jxz * jxz
    c = (
        ((jy - jz) * jz - jxz * jxz) / gam,
        (jx - jy + jz) * jxz / gam,
        jz / gam,
        jxz / gam,
        (jz - jx) / jy,
        jxz / jy,
        1.0 / jy,
        (jx * (jx - jy) + jxz * jxz) / gam,
        jx / gam,
    )
    k_ind = p.induced_drag_factor
    half_rho_s = 0.5 * p.air_density_kgpm3 * p.wing_area_m2
    packed = (
        GRAVITY_MPS2, 1.0 / p.mass_kg, half_rho_s, p.span_m, p.chord_m,
        p.blend_rate, p.blend_alpha0_rad, p.cl0, p.cl_alpha, p.cl_q, p.cl_de, p.cd_p, p.cd_q, p.cd_de, k_ind,
        p.cm0, p.cm_alpha, p.cm_q, p.cm_de,
        p.cy0, p.cy_beta, p.cy_p, p.cy_r, p.cy_da, p.cy_dr,
        p.cl_roll0, p.cl_beta, p.cl_p, p.cl_r, p.cl_da, p.cl_dr,
        p.cn0, p.cn_beta, p.cn_p, p.cn_r, p.cn_da, p.cn_dr,
        p.static_thrust_n, 1.0 / p.pitch_speed_mps,
    )  # fmt: skip
    limits = (p.max_aileron_rad, p.max_elevator_rad, p.max_rudder_rad)
    hit = (p, c, k_ind, _stall_point(p)[0], packed, limits)
    _DERIVED[id(p)] = hit
    return hit


def inertia_constants(p: SixDofParams) -> tuple:
    """c1..c9 of Zhu eq. (5)."""
    return _derived(p)[1]


def _deriv(x, da, de, dr, dt_cmd, wn, we, wd, k, c):
    """State derivative. x = (n, e, d, u, v, w, q0, q1, q2, q3, p, q, r); k, c from _derived."""
    _, _, _, u, v, w, q0, q1, q2, q3, pr, qr, rr = x
    (g, inv_m, half_rho_s, span, chord, blend_m, blend_a0, cl0, cl_alpha, cl_q, cl_de, cd_p, cd_q, cd_de,
     k_ind, cm0, cm_alpha, cm_q, cm_de, cy0, cy_beta, cy_p, cy_r, cy_da, cy_dr, cr0, cr_beta, cr_p, cr_r,
     cr_da, cr_dr, cn0, cn_beta, cn_p, cn_r, cn_da, cn_dr, t_static, inv_vp) = k  # fmt: skip
    r11 = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    r12 = 2.0 * (q1 * q2 - q0 * q3)
    r13 = 2.0 * (q1 * q3 + q0 * q2)
    r21 = 2.0 * (q1 * q2 + q0 * q3)
    r22 = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    r23 = 2.0 * (q2 * q3 - q0 * q1)
    r31 = 2.0 * (q1 * q3 - q0 * q2)
    r32 = 2.0 * (q2 * q3 + q0 * q1)
    r33 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    ur = u - (r11 * wn + r21 * we + r31 * wd)
    vr = v - (r12 * wn + r22 * we + r32 * wd)
    wr = w - (r13 * wn + r23 * we + r33 * wd)
    va2 = ur * ur + vr * vr + wr * wr
    ax = g * r31
    ay = g * r32
    az = g * r33
    lm = mm = nm = 0.0
    if va2 > 1e-4:
        va = _sqrt(va2)
        alpha = _atan2(wr, ur)
        sb = vr / va
        beta = _asin(sb if sb < 1.0 else 1.0) if sb > -1.0 else -1.5707963267948966
        qbar_s = half_rho_s * va2
        inv2v = 0.5 / va
        # CL, CD with the stall blend (the same as _coeffs, inlined: this runs twice per step).
        # Well inside the attached range (M (a0 - |a|) > 13.8, |a| < 0.19 rad here) sigma < 2e-6:
        # taken as 0, which saves the two exponentials in cruise.
        x1 = -blend_m * (alpha - blend_a0)
        x2 = blend_m * (alpha + blend_a0)
        if x1 > 13.8 and x2 > 13.8:
            sigma = 0.0
        elif x1 > 700.0 or x2 > 700.0:
            sigma = 1.0
        else:
            e1 = _exp(x1)
            e2 = _exp(x2)
            sigma = (1.0 + e1 + e2) / ((1.0 + e1) * (1.0 + e2))
        sa = _sin(alpha)
        ca = _cos(alpha)
        cl_lin = cl0 + cl_alpha * alpha
        plate = 2.0 * sa * sa
        cl = (1.0 - sigma) * cl_lin + sigma * (plate * ca if alpha >= 0.0 else -plate * ca)
        cd = cd_p + (1.0 - sigma) * cl_lin * cl_lin * k_ind + sigma * plate
        cqn = qr * chord * inv2v
        cl += cl_q * cqn + cl_de * de
        cd += cd_q * cqn + cd_de * de
        qs_m = qbar_s * inv_m
        ax += qs_m * (cl * sa - cd * ca)
        az -= qs_m * (cd * sa + cl * ca)
        pb = pr * span * inv2v
        rb = rr * span * inv2v
        ay += qs_m * (cy0 + cy_beta * beta + cy_p * pb + cy_r * rb + cy_da * da + cy_dr * dr)
        qsb = qbar_s * span
        lm = qsb * (cr0 + cr_beta * beta + cr_p * pb + cr_r * rb + cr_da * da + cr_dr * dr)
        mm = qbar_s * chord * (cm0 + cm_alpha * alpha + cm_q * cqn + cm_de * de)
        nm = qsb * (cn0 + cn_beta * beta + cn_p * pb + cn_r * rb + cn_da * da + cn_dr * dr)
    if dt_cmd > 0.0:
        xt = 1.0 - ur * inv_vp
        if xt > 0.0:
            ax += dt_cmd * t_static * xt * inv_m
    c1, c2, c3, c4, c5, c6, c7, c8, c9 = c
    return (
        r11 * u + r12 * v + r13 * w,
        r21 * u + r22 * v + r23 * w,
        r31 * u + r32 * v + r33 * w,
        rr * v - qr * w + ax,
        pr * w - rr * u + ay,
        qr * u - pr * v + az,
        0.5 * (-q1 * pr - q2 * qr - q3 * rr),
        0.5 * (q0 * pr + q2 * rr - q3 * qr),
        0.5 * (q0 * qr - q1 * rr + q3 * pr),
        0.5 * (q0 * rr + q1 * qr - q2 * pr),
        (c1 * rr + c2 * pr) * qr + c3 * lm + c4 * nm,
        c5 * pr * rr - c6 * (pr * pr - rr * rr) + c7 * mm,
        (c8 * pr - c2 * rr) * qr + c4 * lm + c9 * nm,
    )


def step(
    state: SixDofState,
    controls: Controls,
    wind_ned_mps: tuple[float, float, float],
    dt_s: float,
    params: SixDofParams,
) -> SixDofState:
    """Advance the airframe by dt_s (see the module docstring)."""
    if not dt_s > 0.0:
        return state
    p = params
    wn, we, wd = wind_ned_mps
    if not (_isfinite(wn) and _isfinite(we) and _isfinite(wd)):
        wn = we = wd = 0.0
    wind = (wn, we, wd)
    _, c, _, _, k, (la, le, lr) = _derived(p)
    aileron, elevator, rudder, th, launch = controls
    # Clip to the limits; NaN fails every comparison and becomes 0 (neutral).
    da = aileron if -la <= aileron <= la else la if aileron > la else -la if aileron < -la else 0.0
    de = elevator if -le <= elevator <= le else le if elevator > le else -le if elevator < -le else 0.0
    dr = rudder if -lr <= rudder <= lr else lr if rudder > lr else -lr if rudder < -lr else 0.0
    if not 0.0 <= th <= 1.0:
        th = 1.0 if th > 1.0 else 0.0
    if state.on_ground:
        return _ground_step(state, launch, th, wind, dt_s, p)
    applied = controls
    if da != aileron or de != elevator or dr != rudder or th != controls.throttle:
        applied = Controls(da, de, dr, th, launch)

    pn, pe, pd = state.position_ned_m
    u, v, w = state.velocity_body_mps
    q0, q1, q2, q3 = state.attitude_q
    pr, qr, rr = state.body_rates_radps
    x = (pn, pe, pd, u, v, w, q0, q1, q2, q3, pr, qr, rr)
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12 = _deriv(x, da, de, dr, th, wn, we, wd, k, c)
    h = 0.5 * dt_s
    xm = (
        pn + h * d0,
        pe + h * d1,
        pd + h * d2,
        u + h * d3,
        v + h * d4,
        w + h * d5,
        q0 + h * d6,
        q1 + h * d7,
        q2 + h * d8,
        q3 + h * d9,
        pr + h * d10,
        qr + h * d11,
        rr + h * d12,
    )
    d0, d1, d2, d3, d4, d5, d6, d7, d8, d9, d10, d11, d12 = _deriv(xm, da, de, dr, th, wn, we, wd, k, c)
    n_pn = pn + dt_s * d0
    n_pe = pe + dt_s * d1
    n_pd = pd + dt_s * d2
    nu = u + dt_s * d3
    nv = v + dt_s * d4
    nw = w + dt_s * d5
    a0 = q0 + dt_s * d6
    a1 = q1 + dt_s * d7
    a2 = q2 + dt_s * d8
    a3 = q3 + dt_s * d9
    npr = pr + dt_s * d10
    nqr = qr + dt_s * d11
    nrr = rr + dt_s * d12
    nq2 = a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3
    if not (_isfinite(n_pd) and _isfinite(nq2) and nq2 > 0.0):
        raise FloatingPointError("6-DOF state became non-finite")
    inv = 1.0 / _sqrt(nq2)
    q = (a0 * inv, a1 * inv, a2 * inv, a3 * inv)

    if n_pd >= 0.0:
        return _touchdown(state, (n_pn, n_pe), (nu, nv, nw), q, wind, applied, dt_s, p)
    # Thrust (None): _finish evaluates it at the new state, what the motor makes now.
    return _finish(
        (n_pn, n_pe, n_pd),
        (nu, nv, nw),
        q,
        (npr, nqr, nrr),
        False,
        False,
        state.touchdown_descent_mps,
        state.velocity_ned_mps,
        wind,
        applied,
        None,
        dt_s,
        p,
    )


def _touchdown(state, ne, vb, q, wind, applied, dt_s, p) -> SixDofState:
    """Belly contact: stop the vertical motion, record it, level the attitude, slide on."""
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = _rot(*q)
    u, v, w = vb
    vn = r11 * u + r12 * v + r13 * w
    ve = r21 * u + r22 * v + r23 * w
    vd = r31 * u + r32 * v + r33 * w
    yaw = euler_from_quat(q)[2]
    return _ground_state(state, (ne[0], ne[1], 0.0), yaw, vn, ve, max(vd, 0.0), wind, applied, dt_s, p, False)


def _ground_state(
    state,
    pos,
    yaw,
    vn,
    ve,
    touchdown,
    wind,
    applied,
    dt_s,
    p,
    on_launcher,
    pitch=0.0,
    thrust=0.0,
    on_ground=True,
):
    """Zero rates, wings level at `pitch` and `yaw`, horizontal velocity (vn, ve). With
    on_ground=False it is the launcher's release into free flight."""
    q = quat_from_euler(0.0, pitch, yaw)
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = _rot(*q)
    vb = (r11 * vn + r21 * ve, r12 * vn + r22 * ve, r13 * vn + r23 * ve)
    return _finish(
        pos,
        vb,
        q,
        (0.0, 0.0, 0.0),
        on_ground,
        on_launcher,
        touchdown,
        state.velocity_ned_mps,
        wind,
        applied,
        thrust,
        dt_s,
        p,
    )


def _ground_step(
    state: SixDofState, launch: bool, throttle: float, wind, dt_s, p: SixDofParams
) -> SixDofState:
    yaw = euler_from_quat(state.attitude_q)[2]
    vn, ve, _ = state.velocity_ned_mps
    pn, pe, pd = state.position_ned_m
    speed = math.hypot(vn, ve)
    if launch and (state.on_launcher or speed < 0.1):
        # Cradle run along the yaw, accelerating at the launcher's rate.
        ch, sh = _cos(yaw), _sin(yaw)
        along = vn * ch + ve * sh
        new_along = (along if along > 0.0 else 0.0) + p.launch_acceleration_mps2 * dt_s
        nvn, nve = new_along * ch, new_along * sh
        npn = pn + 0.5 * (vn + nvn) * dt_s
        npe = pe + 0.5 * (ve + nve) * dt_s
        air_along = new_along - (wind[0] * ch + wind[1] * sh)
        ctl = Controls(0.0, 0.0, 0.0, throttle, True)
        thrust = p.thrust_n(throttle, air_along)
        rail_down = -p.rail_height_m
        if air_along >= p.launch_release_airspeed_mps:
            # Release: from here the free rigid body, at the cradle's attitude, zero rates.
            return _ground_state(
                state,
                (npn, npe, rail_down),
                yaw,
                nvn,
                nve,
                state.touchdown_descent_mps,
                wind,
                ctl,
                dt_s,
                p,
                False,
                p.rail_pitch_rad,
                thrust,
                on_ground=False,
            )
        return _ground_state(
            state,
            (npn, npe, rail_down),
            yaw,
            nvn,
            nve,
            state.touchdown_descent_mps,
            wind,
            ctl,
            dt_s,
            p,
            True,
            p.rail_pitch_rad,
            thrust,
        )
    if state.on_launcher:
        return _ground_state(
            state,
            (pn, pe, pd),
            yaw,
            0.0,
            0.0,
            state.touchdown_descent_mps,
            wind,
            NEUTRAL,
            dt_s,
            p,
            True,
            p.rail_pitch_rad,
        )
    # Belly skid: Coulomb friction along the ground track until it stops.
    if speed > 0.0:
        new_speed = speed - p.skid_friction_coeff * GRAVITY_MPS2 * dt_s
        k = new_speed / speed if new_speed > 0.0 else 0.0
        nvn, nve = vn * k, ve * k
    else:
        nvn = nve = 0.0
    npn = pn + 0.5 * (vn + nvn) * dt_s
    npe = pe + 0.5 * (ve + nve) * dt_s
    return _ground_state(
        state, (npn, npe, 0.0), yaw, nvn, nve, state.touchdown_descent_mps, wind, NEUTRAL, dt_s, p, False
    )


DEFAULT_PARAMS = SixDofParams()
