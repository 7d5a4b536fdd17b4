"""Low-order fixed-wing plane: a point mass flown by a first-order speed and heading autopilot.

Pure function `step(state, command, wind_ned_mps, dt_s, params) -> FixedWingState`, no I/O,
plain Python floats (it runs at 400 Hz per vehicle, like vehicles/quadcopter.py).

The model is Zhao 2012, thesis ch. 3, eqs. (3.13)-(3.14) (spec zhao2012_mpc_ch1-4.md section 2.4):
the plane and its autopilot are one closed loop in which the airspeed and the heading follow
their commands with first-order lags,

    dV/dt = (V_c - V) / tau_v,   dpsi/dt = (psi_c - psi) / tau_psi,   tau_v = 5 s, tau_psi = 0.75 s.

The thesis models neither altitude nor limits; this module adds what a SITL plane needs:
- Climb: the climb rate follows its command with a first-order lag `tau_climb_s`.
- Limits: airspeed commands are clamped to [min, max] airspeed, climb commands to
  [-max sink, max climb]; the turn rate is clamped to g tan(phi_max) / V, so the coordinated
  bank phi = atan(V psi_dot / g) never exceeds the bank limit. The bank limit also shrinks at
  low airspeed so that the load factor 1/cos(phi) never exceeds (V / V_stall)^2 (the stall
  protection PX4 and ArduPlane apply): a turn never stalls the wing by itself.
- Energy: the thrust the manoeuvre needs is T = D + m g sin(gamma) + m dV/dt with a parabolic
  polar D = q S (CD0 + k CL^2), CL = m g cos(gamma) / (q S cos(phi)). It feeds the power model
  and caps the manoeuvre: the climb command is cut to what the thrust left after the commanded
  acceleration can sustain (airspeed has priority, so a climb never bleeds the speed into a
  stall), and when the thrust saturates the acceleration is what the thrust allows. A thrust
  need below zero (steep descent) is clipped to zero for the power and the kinematics are left
  ideal (the autopilot is assumed to shed the energy).
- Idle throttle (`throttle_idle`, landing flare): thrust 0; the autopilot still tracks the
  climb command with pitch and the airspeed follows the energy equation
  m dV/dt = -D - m g sin(gamma), so a flare or a climb at idle bleeds speed.
- Stall: below the stall airspeed in the air the wing cannot carry the weight. Simple model:
  lift is capped at CL_max, i.e. a fraction (V / V_stall)^2 of the weight, the autopilot levels
  the wings (no turning) and the climb rate accelerates downward at g (1 - (V / V_stall)^2);
  the airspeed follows the energy equation at full thrust (idle thrust under `throttle_idle`),
  so the nose-down sink rebuilds speed and the plane recovers once V >= V_stall. `stalled` is
  set while V < V_stall in the air.
- Ground (down = 0 is the ground): on the ground the plane rolls along its heading (no
  nose-wheel steering: the heading is held). With `on_ground_takeoff`, a finite commanded
  airspeed > 0 and no idle flag it accelerates at full thrust against rolling friction and
  drag, and lifts off at the rotation airspeed; otherwise it brakes to a stop and stays. A plane
  reaching down = 0 in the air touches down: the vertical speed at contact is recorded in
  `touchdown_descent_mps`, the along-heading ground speed is kept and the rest is absorbed.
- Wind: the plane lives in the air mass. Airspeed, heading and climb rate are air-relative;
  the ground velocity is the air velocity plus the wind (a wind change moves the plane over
  the ground at once, it does not change its airspeed). No sideslip: the air velocity lies
  along the heading. On the ground the velocity is the wheel velocity and the airspeed comes
  from it minus the wind; in a crosswind the velocity changes at lift-off when the plane starts
  to drift with the air.

Derived outputs (in the state, for telemetry, the navigation filter and the power model):
velocity_ned_mps (ground), attitude_q with roll = bank, pitch = flight-path angle + angle of
attack (alpha = CL / CL_alpha, zero-lift line along the body x axis), yaw = heading; body rates
from the Euler-angle rates; acceleration over the step; thrust. The model has no roll dynamics:
a step in the heading command banks the plane within one step and the reported roll rate
spikes for that step (continuous commands, as guidance gives, give continuous bank).

Where the numbers come from (FixedWingParams defaults: a 2 kg, 2 m span electric small UAV
flying PX4's default fixed-wing speeds; one airframe, chosen because PX4 SITL's defaults are
what clients of a PX4-dialect plane expect and because a 10-15 m/s class plane lands on a
short strip; Zhu 2017's 39/47 m/s aircraft can be configured through the same parameters):
- tau_airspeed_s 5.0, tau_heading_s 0.75: Zhao 2012 section 3.2.5 (spec section 2.4/2.9).
- Airspeeds stall 7, min 10, cruise 15, max 20 m/s: PX4 FW_AIRSPD_STALL, FW_AIRSPD_MIN,
  FW_AIRSPD_TRIM, FW_AIRSPD_MAX defaults (src/lib/fw_performance_model parameters).
- Max bank 50 deg: PX4 FW_R_LIM. Max climb 5 m/s, max sink 5 m/s: FW_T_CLMB_MAX, FW_T_SINK_MAX.
- Rotation airspeed 9 m/s: PX4 RWTO_ROT_AIRSPD default, 0.9 x the takeoff airspeed
  FW_TKO_AIRSPD, which defaults to FW_AIRSPD_MIN.
- tau_climb_s 1.0: project choice (none of the sources gives a flight-path loop time constant;
  1 s is of the order of a small UAV's pitch/flight-path loop).
- Mass 2.0 kg, wing area 0.5 m^2 (span 2.0 m, aspect ratio 8): project choice, a typical
  electric trainer. With V_stall 7 m/s they imply CL_max = 2 m g / (rho S V_stall^2) = 1.31.
- CD0 0.03: project choice (0.025-0.04 is typical of small UAVs with exposed gear).
  k = 1 / (pi e AR) = 1 / (pi x 0.8 x 8) = 0.0497, rounded to 0.05. CL_alpha 5.0 /rad:
  lifting-line 2 pi / (1 + 2 / AR) = 5.03. These give L/D 8.4 and 2.3 N drag at 15 m/s, a best
  glide of 12.9 at 9.1 m/s, and an idle sink of 1.8 m/s at trim (PX4's FW_T_SINK_MIN is 2 m/s).
- Max thrust 12 N (T/W 0.61), constant with airspeed (no propeller model): project choice,
  sized so the 5 m/s maximum climb is sustainable at every airspeed in [min, max] (11.2 N at
  10 m/s, 8.9 N at 15 m/s, 8.7 N at 20 m/s with wings level).
- Rolling friction 0.04 (wheels on a paved strip), braking friction 0.25 (brakes or grass on
  the roll-out): project choices; they give a 7 m take-off roll and a 15 m roll-out from 9 m/s.
- Power: propulsion = T max(V, v_i0) / eta, electrical = propulsion + avionics, with
  eta = 0.5 (motor x propeller), avionics 5 W and v_i0 = sqrt(T / (2 rho A)) the
  momentum-theory induced speed of the 0.254 m (10 in) propeller at zero airspeed: the
  static-thrust floor, so thrust at rest still costs power (v_i0 is 5-7 m/s at 3-6 N, 9.8 m/s
  at full thrust). Project choices; about 75 W in cruise, 240 W at full static thrust.

Frames: NED world, FRD body, quaternion (w, x, y, z) body -> NED (vehicles/frames.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from vehicles.frames import quat_from_euler

GRAVITY_MPS2 = 9.81
NAN = math.nan
_TWO_PI = 2.0 * math.pi
_PI = math.pi
_isfinite = math.isfinite
_sqrt = math.sqrt
_exp = math.exp
_cos = math.cos
_sin = math.sin


@dataclass(frozen=True, slots=True)
class FixedWingParams:
    mass_kg: float = 2.0
    wing_area_m2: float = 0.5
    air_density_kgpm3: float = 1.225  # ISA sea level
    stall_airspeed_mps: float = 7.0  # [FW_AIRSPD_STALL]
    min_airspeed_mps: float = 10.0  # [FW_AIRSPD_MIN]
    cruise_airspeed_mps: float = 15.0  # [FW_AIRSPD_TRIM]
    max_airspeed_mps: float = 20.0  # [FW_AIRSPD_MAX]
    tau_airspeed_s: float = 5.0  # Zhao 2012 tau_v
    tau_heading_s: float = 0.75  # Zhao 2012 tau_psi
    tau_climb_s: float = 1.0
    max_bank_rad: float = math.radians(50.0)  # [FW_R_LIM]
    max_climb_mps: float = 5.0  # [FW_T_CLMB_MAX]
    max_sink_mps: float = 5.0  # [FW_T_SINK_MAX]
    max_thrust_n: float = 12.0
    zero_lift_drag_coeff: float = 0.03  # CD0
    induced_drag_factor: float = 0.05  # k in CD = CD0 + k CL^2
    lift_slope_per_rad: float = 5.0  # CL_alpha, for the angle of attack shown in the attitude
    rotation_airspeed_mps: float = 9.0  # [RWTO_ROT_AIRSPD] default 0.9 x FW_TKO_AIRSPD
    rolling_friction_coeff: float = 0.04
    braking_friction_coeff: float = 0.25
    propeller_diameter_m: float = 0.254
    propulsion_efficiency: float = 0.5
    avionics_power_w: float = 5.0

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @property
    def max_lift_coeff(self) -> float:
        """CL_max implied by the stall airspeed: level flight at V_stall needs all of it."""
        v = self.stall_airspeed_mps
        return 2.0 * self.weight_n / (self.air_density_kgpm3 * self.wing_area_m2 * v * v)

    @property
    def takeoff_roll_accel_mps2(self) -> float:
        """Ground-roll acceleration at full thrust from rest (before drag builds up)."""
        return (self.max_thrust_n - self.rolling_friction_coeff * self.weight_n) / self.mass_kg

    def max_turn_rate_radps(self, airspeed_mps: float) -> float:
        """g tan(phi_max) / V: the coordinated turn rate at the bank limit."""
        return GRAVITY_MPS2 * math.tan(self.max_bank_rad) / max(airspeed_mps, 1.0)

    def drag_n(self, airspeed_mps: float, climb_rate_mps: float = 0.0, bank_rad: float = 0.0) -> float:
        """Parabolic-polar drag in steady flight (lift capped at CL_max)."""
        v = max(airspeed_mps, 0.1)
        qs = 0.5 * self.air_density_kgpm3 * v * v * self.wing_area_m2
        sg = max(-1.0, min(1.0, climb_rate_mps / v))
        cl = min(self.weight_n * _sqrt(1.0 - sg * sg) / (qs * math.cos(bank_rad)), self.max_lift_coeff)
        return qs * (self.zero_lift_drag_coeff + self.induced_drag_factor * cl * cl)


@dataclass(frozen=True, slots=True)
class FixedWingCommand:
    """What the plane's speed/heading/climb autopilot is asked to hold.

    Non-finite values mean "keep": a NaN airspeed holds the current airspeed (within limits), a
    NaN heading the current heading, a NaN climb rate level flight. A finite pitch_rad replaces
    the climb rate.
    """

    airspeed_mps: float = NAN
    heading_rad: float = NAN  # air-relative heading (yaw), NED: 0 north, pi/2 east
    climb_rate_mps: float = 0.0  # up positive, air-relative
    throttle_idle: bool = False  # thrust 0: landing flare and roll-out
    on_ground_takeoff: bool = False  # on the ground: full-thrust take-off roll, lift off at rotation speed
    # A pitch order (rad) instead of the climb rate: the 6-DOF's NDI flies it as its pitch order
    # theta_d (Zhu 2017's formation orders); the low-order model reads it as the flight path
    # pitch - alpha (vehicles/simulated_plane.py). NaN: fly climb_rate_mps.
    pitch_rad: float = NAN


# Not frozen: built every physics step (or position-loop step), and a frozen dataclass costs 1.7 us
# to build against 0.35 us. Treat it as immutable all the same: every step returns a new one.
@dataclass(slots=True)
class FixedWingState:
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    airspeed_mps: float = 0.0
    heading_rad: float = 0.0  # air-relative heading = yaw
    climb_rate_mps: float = 0.0  # air-relative, up positive
    bank_rad: float = 0.0
    on_ground: bool = True
    stalled: bool = False
    # Descent speed over the ground (m/s, down positive) at the last touchdown; NaN before one.
    touchdown_descent_mps: float = NAN
    # Derived each step:
    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)  # over the ground: air velocity + wind
    pitch_rad: float = 0.0  # flight-path angle + angle of attack
    attitude_q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    body_rates_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thrust_n: float = 0.0


def state_on_ground(position_ned_m=(0.0, 0.0, 0.0), heading_rad: float = 0.0) -> FixedWingState:
    """A plane at rest on the ground (down = 0) at `position_ned_m`, pointing along `heading_rad`."""
    n, e, _ = position_ned_m
    return FixedWingState(
        position_ned_m=(float(n), float(e), 0.0),
        heading_rad=float(heading_rad),
        attitude_q=quat_from_euler(0.0, 0.0, float(heading_rad)),
        on_ground=True,
    )


def state_in_flight(
    position_ned_m,
    heading_rad: float,
    airspeed_mps: float,
    params: FixedWingParams,
    wind_ned_mps=(0.0, 0.0, 0.0),
) -> FixedWingState:
    """A plane in straight and level flight (steady: thrust = drag)."""
    n, e, d = (float(v) for v in position_ned_m)
    v = float(airspeed_mps)
    psi = float(heading_rad)
    p = params
    qs = 0.5 * p.air_density_kgpm3 * v * v * p.wing_area_m2
    cl = min(p.weight_n / qs, p.max_lift_coeff) if qs > 0.0 else p.max_lift_coeff
    pitch = cl / p.lift_slope_per_rad
    return FixedWingState(
        position_ned_m=(n, e, min(d, 0.0)),
        airspeed_mps=v,
        heading_rad=psi,
        on_ground=False,
        stalled=v < p.stall_airspeed_mps,
        velocity_ned_mps=(v * _cos(psi) + wind_ned_mps[0], v * _sin(psi) + wind_ned_mps[1], wind_ned_mps[2]),
        pitch_rad=pitch,
        attitude_q=quat_from_euler(0.0, pitch, psi),
        thrust_n=min(p.drag_n(v), p.max_thrust_n),
    )


class PoweredState(Protocol):
    """What the power model reads of a plane's state (FixedWingState or the 6-DOF SixDofState)."""

    @property
    def thrust_n(self) -> float: ...
    @property
    def airspeed_mps(self) -> float: ...


def propulsion_power_w(state: PoweredState, params: FixedWingParams) -> float:
    """Electrical power the motor draws: T max(V, v_i0) / eta (see the module docstring)."""
    p = params
    thrust = state.thrust_n
    if thrust <= 0.0:
        return 0.0
    disk_m2 = 0.25 * math.pi * p.propeller_diameter_m * p.propeller_diameter_m
    induced_mps = _sqrt(thrust / (2.0 * p.air_density_kgpm3 * disk_m2))
    speed = state.airspeed_mps if state.airspeed_mps > induced_mps else induced_mps
    return thrust * speed / p.propulsion_efficiency


def electrical_power_w(state: PoweredState, params: FixedWingParams) -> float:
    """Propulsion plus avionics power."""
    return propulsion_power_w(state, params) + params.avionics_power_w


def step(
    state: FixedWingState,
    command: FixedWingCommand,
    wind_ned_mps: tuple[float, float, float],
    dt_s: float,
    params: FixedWingParams,
) -> FixedWingState:
    """Advance the plane by dt_s (see the module docstring for the model).

    First-order lags use their exact discretisation (V_c + (V - V_c) exp(-dt / tau)), so the
    response does not depend on the step size while no limit is active; position uses the
    trapezoid rule on the ground velocity.
    """
    if not dt_s > 0.0:
        return state
    if state.on_ground:
        return _ground_step(state, command, wind_ned_mps, dt_s, params)
    return _air_step(state, command, wind_ned_mps, dt_s, params)


def _air_step(state, command, wind_ned_mps, dt_s, p: FixedWingParams) -> FixedWingState:
    g = GRAVITY_MPS2
    m = p.mass_kg
    weight = m * g
    v = state.airspeed_mps
    c = state.climb_rate_mps
    psi = state.heading_rad
    v_stall = p.stall_airspeed_mps
    stalled = v < v_stall
    idle = command.throttle_idle

    # Commands, clamped to the autopilot's limits; non-finite means "keep".
    v_cmd = command.airspeed_mps
    if not _isfinite(v_cmd):
        v_cmd = v
    lo, hi = p.min_airspeed_mps, p.max_airspeed_mps
    v_cmd = lo if v_cmd < lo else hi if v_cmd > hi else v_cmd
    c_cmd = command.climb_rate_mps
    if not _isfinite(c_cmd):
        c_cmd = 0.0
    lo, hi = -p.max_sink_mps, p.max_climb_mps
    c_cmd = lo if c_cmd < lo else hi if c_cmd > hi else c_cmd
    psi_cmd = command.heading_rad
    if not _isfinite(psi_cmd):
        psi_cmd = psi

    v_div = v if v > 1.0 else 1.0
    # Heading: first-order towards the command, turn rate limited by the bank limit.
    if stalled:
        turn_rate = 0.0
        tan_bank = 0.0
        cos_bank = 1.0
        new_psi = psi
    else:
        tan_max = math.tan(p.max_bank_rad)
        cos_min = (v_stall / v_div) ** 2  # load factor <= (V / V_stall)^2: a turn never stalls the wing
        if cos_min > _cos(p.max_bank_rad):
            tan_max = _sqrt(1.0 - cos_min * cos_min) / cos_min
        max_step = g * tan_max / v_div * dt_s
        err = (psi_cmd - psi + _PI) % _TWO_PI - _PI
        dpsi = err * (1.0 - _exp(-dt_s / p.tau_heading_s))
        dpsi = -max_step if dpsi < -max_step else max_step if dpsi > max_step else dpsi
        turn_rate = dpsi / dt_s
        tan_bank = v * turn_rate / g
        cos_bank = 1.0 / _sqrt(1.0 + tan_bank * tan_bank)
        new_psi = (psi + dpsi + _PI) % _TWO_PI - _PI
    bank = math.atan(tan_bank)

    # Aerodynamics at the start of the step.
    qs = 0.5 * p.air_density_kgpm3 * v * v * p.wing_area_m2
    sg = c / v_div
    sg = -1.0 if sg < -1.0 else 1.0 if sg > 1.0 else sg
    cg = _sqrt(1.0 - sg * sg)
    cl_max = 2.0 * weight / (p.air_density_kgpm3 * p.wing_area_m2 * v_stall * v_stall)
    cl = weight * cg / (qs * cos_bank) if qs > 1e-9 else cl_max
    if cl > cl_max:
        cl = cl_max
    drag = qs * (p.zero_lift_drag_coeff + p.induced_drag_factor * cl * cl)
    t_max = p.max_thrust_n

    # Climb rate.
    if stalled:
        lift_fraction = (v / v_stall) ** 2
        new_c = c - g * (1.0 - lift_fraction) * dt_s
    else:
        a_wanted = (v_cmd - v) * (1.0 - _exp(-dt_s / p.tau_airspeed_s)) / dt_s
        if not idle:
            # Airspeed first: climb only as fast as the thrust left after the acceleration allows.
            spare_n = t_max - drag - (m * a_wanted if a_wanted > 0.0 else 0.0)
            c_avail = v * spare_n / weight
            if c_cmd > c_avail:
                c_cmd = c_avail if c_avail > 0.0 else 0.0
        new_c = c_cmd + (c - c_cmd) * _exp(-dt_s / p.tau_climb_s)

    # Airspeed from the energy balance along the path.
    sg_new = new_c / v_div
    sg_new = -1.0 if sg_new < -1.0 else 1.0 if sg_new > 1.0 else sg_new
    gravity_along_n = weight * sg_new
    if idle:
        thrust = 0.0
        accel = (-drag - gravity_along_n) / m
    elif stalled:
        thrust = t_max  # stall recovery: full power, nose down
        accel = (t_max - drag - gravity_along_n) / m
    else:
        thrust = drag + gravity_along_n + m * a_wanted
        accel = a_wanted
        if thrust > t_max:
            thrust = t_max
            accel = (t_max - drag - gravity_along_n) / m
        elif thrust < 0.0:
            thrust = 0.0
    new_v = v + accel * dt_s
    if new_v < 0.1:
        new_v = 0.1
    # The air velocity cannot point more than straight up or down.
    if new_c > new_v:
        new_c = new_v
    elif new_c < -new_v:
        new_c = -new_v

    # Ground velocity and position.
    v_h = _sqrt(new_v * new_v - new_c * new_c)
    wn, we, wd = wind_ned_mps
    nvn = v_h * _cos(new_psi) + wn
    nve = v_h * _sin(new_psi) + we
    nvd = -new_c + wd
    ovn, ove, ovd = state.velocity_ned_mps
    pn, pe, pd = state.position_ned_m
    half_dt = 0.5 * dt_s
    npn = pn + (ovn + nvn) * half_dt
    npe = pe + (ove + nve) * half_dt
    npd = pd + (ovd + nvd) * half_dt

    if npd >= 0.0:
        # Touchdown: the wheels keep the along-heading ground speed, the ground takes the rest.
        ch, sh = _cos(new_psi), _sin(new_psi)
        along = nvn * ch + nve * sh
        if along < 0.0:
            along = 0.0
        gvn, gve = along * ch, along * sh
        an, ae = gvn - wn, gve - we
        inv_dt = 1.0 / dt_s
        return _make_state(
            (npn, npe, 0.0),
            math.hypot(an, ae),
            new_psi,
            0.0,
            0.0,
            True,
            False,
            nvd,
            (gvn, gve, 0.0),
            0.0,
            state,
            0.0,
            ((gvn - ovn) * inv_dt, (gve - ove) * inv_dt, -ovd * inv_dt),
            0.0,
            dt_s,
        )

    # Attitude: pitch = flight-path angle + angle of attack.
    qs_new = 0.5 * p.air_density_kgpm3 * new_v * new_v * p.wing_area_m2
    if new_v < v_stall:
        cl_new = cl_max
    else:
        cl_new = weight * _sqrt(1.0 - sg_new * sg_new) / (qs_new * cos_bank)
        if cl_new > cl_max:
            cl_new = cl_max
    pitch = math.asin(sg_new) + cl_new / p.lift_slope_per_rad
    inv_dt = 1.0 / dt_s
    return _make_state(
        (npn, npe, npd),
        new_v,
        new_psi,
        new_c,
        bank,
        False,
        new_v < v_stall,
        state.touchdown_descent_mps,
        (nvn, nve, nvd),
        pitch,
        state,
        turn_rate,
        ((nvn - ovn) * inv_dt, (nve - ove) * inv_dt, (nvd - ovd) * inv_dt),
        thrust,
        dt_s,
    )


def _ground_step(state, command, wind_ned_mps, dt_s, p: FixedWingParams) -> FixedWingState:
    g = GRAVITY_MPS2
    m = p.mass_kg
    psi = state.heading_rad
    ch, sh = _cos(psi), _sin(psi)
    ovn, ove, ovd = state.velocity_ned_mps
    u = ovn * ch + ove * sh  # wheel speed along the heading
    if u < 0.0:
        u = 0.0
    wn, we, _wd = wind_ned_mps
    w_along = wn * ch + we * sh
    air_along = u - w_along
    v_cmd = command.airspeed_mps
    takeoff = command.on_ground_takeoff and not command.throttle_idle and _isfinite(v_cmd) and v_cmd > 0.0

    # Parasitic drag along the heading (the wing at rolling attitude; its lift is neglected, so
    # the friction acts on the full weight).
    drag_along = -0.5 * p.air_density_kgpm3 * p.wing_area_m2 * p.zero_lift_drag_coeff
    drag_along *= math.hypot(air_along, wn * sh - we * ch) * air_along
    if takeoff:
        thrust = p.max_thrust_n
        accel = (thrust + drag_along) / m - p.rolling_friction_coeff * g
        new_u = u + accel * dt_s
        if new_u < 0.0:
            new_u = 0.0
    else:
        thrust = 0.0
        if u > 0.0:
            accel = drag_along / m - p.braking_friction_coeff * g
            new_u = u + accel * dt_s
            if new_u < 0.0:
                new_u = 0.0
        else:
            new_u = 0.0  # static friction holds a plane at rest
    nvn, nve = new_u * ch, new_u * sh
    an, ae = nvn - wn, nve - we
    airspeed = math.hypot(an, ae)
    pn, pe, _pd = state.position_ned_m
    half_dt = 0.5 * dt_s
    npn = pn + (ovn + nvn) * half_dt
    npe = pe + (ove + nve) * half_dt
    inv_dt = 1.0 / dt_s
    acc = ((nvn - ovn) * inv_dt, (nve - ove) * inv_dt, -ovd * inv_dt)

    if takeoff and airspeed >= p.rotation_airspeed_mps:
        # Lift-off: from here the plane flies in the air mass along its heading.
        v = airspeed
        qs = 0.5 * p.air_density_kgpm3 * v * v * p.wing_area_m2
        cl_max = p.max_lift_coeff
        cl = p.weight_n / qs
        if cl > cl_max:
            cl = cl_max
        avn, ave = v * ch + wn, v * sh + we
        return _make_state(
            (npn, npe, 0.0),
            v,
            psi,
            0.0,
            0.0,
            False,
            v < p.stall_airspeed_mps,
            state.touchdown_descent_mps,
            (avn, ave, wind_ned_mps[2]),
            cl / p.lift_slope_per_rad,
            state,
            0.0,
            ((avn - ovn) * inv_dt, (ave - ove) * inv_dt, (wind_ned_mps[2] - ovd) * inv_dt),
            thrust,
            dt_s,
        )
    return _make_state(
        (npn, npe, 0.0),
        airspeed,
        psi,
        0.0,
        0.0,
        True,
        False,
        state.touchdown_descent_mps,
        (nvn, nve, 0.0),
        0.0,
        state,
        0.0,
        acc,
        thrust,
        dt_s,
    )


def _make_state(
    position,
    airspeed,
    heading,
    climb,
    bank,
    on_ground,
    stalled,
    touchdown,
    velocity,
    pitch,
    old: FixedWingState,
    turn_rate,
    acceleration,
    thrust,
    dt_s,
) -> FixedWingState:
    """Fill in attitude and body rates (ZYX Euler rates -> FRD body rates) and build the state."""
    inv_dt = 1.0 / dt_s
    roll_rate = (bank - old.bank_rad) * inv_dt
    pitch_rate = (pitch - old.pitch_rad) * inv_dt
    sr, cr = _sin(bank), _cos(bank)
    sp, cp = _sin(pitch), _cos(pitch)
    body_rates = (
        roll_rate - turn_rate * sp,
        pitch_rate * cr + turn_rate * sr * cp,
        -pitch_rate * sr + turn_rate * cr * cp,
    )
    return FixedWingState(
        position,
        airspeed,
        heading,
        climb,
        bank,
        on_ground,
        stalled,
        touchdown,
        velocity,
        pitch,
        quat_from_euler(bank, pitch, heading),
        body_rates,
        acceleration,
        thrust,
    )
