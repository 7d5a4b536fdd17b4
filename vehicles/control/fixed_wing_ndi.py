"""Nonlinear dynamic inversion (NDI) flight control for the 6-DOF fixed-wing (Zhu 2017 section 4).

Three NDI blocks as in Zhu 2017 (spec zhu2017_consensus.md section 4, eqs. (18)-(32)); every
desired derivative is a "bandwidth x error" law and every inversion uses the airframe's own
model (vehicles/fixed_wing_6dof.py) evaluated at the measured state (air data -- airspeed,
alpha, beta -- and attitude and rates taken as perfect sensors):

- Rate loop (18)-(24): omega_dot = f_omega(x) + g_omega(x) u, u = (aileron, elevator, rudder).
  f_omega = inertial coupling of eq. (5) + the deflection-free aerodynamic moments;
  g_omega = qbar S [[b (c3 Cl_da + c4 Cn_da), 0, b (c3 Cl_dr + c4 Cn_dr)], [0, c7 c Cm_de, 0],
  [b (c4 Cl_da + c9 Cn_da), 0, b (c4 Cl_dr + c9 Cn_dr)]] (eq. (22)). Desired dynamics (23)
  omega_dot_d = (w_p (p_d - p), w_q (q_d - q), w_r (r_d - r)); control (24)
  u = g_omega^+ (omega_dot_d - f_omega). g_omega is square and invertible whenever qbar > 0 (its
  lateral 2x2 block has determinant b^2 qbar^2 S^2 (c3 c9 - c4^2)(Cl_da Cn_dr - Cl_dr Cn_da)
  != 0), so its Moore-Penrose pseudo-inverse is the inverse: a scalar for the elevator and a 2x2
  inverse for aileron/rudder. qbar is floored at the value of 10 m/s so the inverse stays finite
  at low speed (the surfaces then just saturate).
- Attitude loop (25)-(28): Theta_dot = g_Theta(Theta) omega with Zhu's g_Theta (eq. (26)),
  f_Theta = 0. Desired (27): phi_dot_d = w_phi (phi_d - phi), theta_dot_d = w_theta (theta_d -
  theta); the yaw row is the coordinated-turn yaw rate psi_dot = g tan(phi) / V (turn
  coordination: the yaw follows the bank, so the course is steered by the bank, which is how
  Zhu's missing roll order is supplied -- spec section 4.2), plus k_beta beta on r to wash out
  sideslip. Control (28): omega_d = g_Theta^-1 Theta_dot_d (exact inverse, pseudo-inverse =
  inverse for |theta| < 90 deg).
- Velocity loop (29)-(32): V_dot = f_V + g_V throttle with f_V = -D/m - g climb/V (the gravity
  term of eq. (3) is -g sin(gamma_air)) and g_V = T_static (1 - u_r / V_pitch) cos(alpha)
  cos(beta) / m (eq. (31) for the airframe's propeller); V_dot_d = w_V (V_d - V); throttle =
  (V_dot_d - f_V) / g_V (eq. (32)), clipped to [0, 1].

Bandwidths (project choices; the paper gives none -- spec section 7): rate 20 rad/s, attitude
5 rad/s, speed 0.5 rad/s, course 1/0.75 rad/s. Time-scale separation: each loop is at least 4x
slower than the one inside it (20 : 5 : 1.33), so the inner loop looks instantaneous to the
outer one; the speed loop (0.5) is an order of magnitude below the attitude loop and is the slow
energy loop. Upper bound: the rate loop at 20 rad/s with the 400 Hz step (w dt = 0.05) and
undelayed ideal servos is far from the discrete limit (w dt < 2); the roll subsidence of the
airframe itself is ~ -21 1/s at 47 m/s, so 20 rad/s asks no more than the airframe does
naturally (surface saturation stays rare in normal manoeuvres). The course time constant 0.75 s
is Zhao 2012's tau_psi (the guidance's turn feed-forward assumes the heading lags its command
by about that plus the bank loop's 0.2 s: `performance_params` reports tau_heading_s = 0.95).

Outer layer: a vehicles.fixed_wing.FixedWingCommand (what the guidance produces) -> orders:
- airspeed: V_d = command clamped to [min, max] airspeed (NaN: hold the present airspeed);
- heading (air-relative course; NaN: hold): psi_dot_d = w_psi wrap(psi_c - psi), limited to the
  coordinated turn rate at the bank limit; phi_d = atan(V psi_dot_d / g). The bank limit also
  shrinks at low airspeed so the load factor never exceeds (V / V_stall)^2 (stall protection);
- climb rate (air-relative; NaN: level): gamma_d = asin(c / V), clamped to the limits; the climb
  is capped to what the thrust left after (part of, at most 1 m/s^2) the commanded acceleration
  sustains (airspeed priority, as the low-order model does). The pitch order is built from the
  steady angle of attack the flight path needs, alpha_n = ((n_z m g - T sin(alpha)) / (qbar S)
  - CL_de de - CL0) / CL_alpha with n_z = cos(gamma_d) / cos(phi), capped at 90 % of the stall
  alpha (alpha protection), and a flight-path correction gamma_c = gamma_d + k_gamma (gamma_d -
  gamma) + ki_gamma int (gamma_d - gamma) dt (k_gamma = 1, ki_gamma = 0.5 1/s: the integral
  removes the steady climb-rate error the linear-lift alpha_n leaves, ~0.1 m/s without it);
  theta_d solves sin(gamma_c) = cos(alpha_n) sin(theta) - sin(alpha_n) cos(phi) cos(theta) (the
  exact kinematic relation at beta = 0) and is clipped to [-25, +30] deg. Feeding alpha_n (not
  the measured alpha) keeps the flight-path loop first order (gamma lags with the short period)
  instead of an underdamped loop;
- pitch order (command.pitch_rad finite, Zhu 2017's formation orders from the GCS): theta_d is
  that pitch, clipped to [-25, +30] deg, and the climb-rate law above stands by (its integrator
  reset); bank and airspeed as above. Nothing protects the airspeed then: a pitch the thrust
  cannot sustain bleeds speed, as it would on the paper's aircraft;
- throttle_idle: throttle 0 (the speed then bleeds along the energy equation);
- on the ground: with on_ground_takeoff the launcher is fired and the motor runs at full
  throttle; otherwise everything neutral (a belly lander does not taxi).

Saturation: surfaces are clipped to the airframe's limits (the lateral pair after the 2x2
solve) and the throttle to [0, 1]. The NDI loops have no integrator (proportional desired
dynamics), so saturation cannot wind them up: when the limit releases, they resume from the
present state. The one integrator, on the flight path, integrates conditionally: it is frozen
while the pitch order or the alpha protection is at its limit in the direction of the error,
clamped to +-3 deg, and reset on the ground. The outer orders (bank, pitch, speed) are limited
before they reach the inner loops, so a saturated inner loop is never asked for an unbounded
rate. Non-finite orders are replaced by "hold" values (never propagated).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.fixed_wing import FixedWingCommand, FixedWingParams
from vehicles.fixed_wing_6dof import (
    GRAVITY_MPS2,
    Controls,
    SixDofParams,
    SixDofState,
    inertia_constants,
)
from vehicles.frames import euler_from_quat, wrap_angle_rad

_isfinite = math.isfinite
_sin = math.sin
_cos = math.cos
_MIN_PITCH_RAD = math.radians(-25.0)
_MAX_PITCH_RAD = math.radians(30.0)
_QBAR_FLOOR_SPEED_MPS = 10.0


@dataclass(frozen=True, slots=True)
class NdiGains:
    omega_p: float = 20.0  # rad/s, rate loop
    omega_q: float = 20.0
    omega_r: float = 20.0
    omega_phi: float = 5.0  # rad/s, attitude loop
    omega_theta: float = 5.0
    omega_v: float = 0.5  # rad/s, speed loop
    omega_psi: float = 1.0 / 0.75  # rad/s, course loop (Zhao 2012 tau_psi)
    k_beta: float = 2.0  # 1/s, sideslip wash-out on r
    k_gamma: float = 1.0  # flight-path proportional correction
    ki_gamma: float = 0.5  # 1/s, flight-path integral (trims out the alpha_n model error)
    max_gamma_integral_rad: float = math.radians(3.0)
    max_accel_reserve_mps2: float = 1.0  # thrust kept for acceleration before climbing

    def __post_init__(self) -> None:
        for name in self.__slots__:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and _isfinite(v) and v >= 0.0):
                raise ValueError(f"NdiGains.{name} must be finite and >= 0, got {v!r}")
        if not (self.omega_p > 0 and self.omega_q > 0 and self.omega_r > 0):
            raise ValueError("NdiGains: rate-loop bandwidths must be > 0")


DEFAULT_GAINS = NdiGains()


class FixedWingNdi:
    """NDI rate, attitude and velocity loops plus the FixedWingCommand outer layer.

    The NDI loops are stateless; the outer layer holds one clamped flight-path integrator (see
    the module docstring), reset on the ground. `last_orders` keeps (phi_d, theta_d, V_d,
    psi_dot_d) of the last update for telemetry and tests.
    """

    def __init__(self, airframe: SixDofParams, gains: NdiGains = DEFAULT_GAINS) -> None:
        self.airframe = airframe
        self.gains = gains
        p = airframe
        c1, c2, c3, c4, c5, c6, c7, c8, c9 = inertia_constants(p)
        self._c = (c1, c2, c3, c4, c5, c6, c7, c8, c9)
        # Control-effectiveness per unit qbar (eq. (22)).
        self._g11 = p.span_m * (c3 * p.cl_da + c4 * p.cn_da)
        self._g13 = p.span_m * (c3 * p.cl_dr + c4 * p.cn_dr)
        self._g31 = p.span_m * (c4 * p.cl_da + c9 * p.cn_da)
        self._g33 = p.span_m * (c4 * p.cl_dr + c9 * p.cn_dr)
        self._g22 = c7 * p.chord_m * p.cm_de
        self._det = self._g11 * self._g33 - self._g13 * self._g31
        if self._det == 0.0 or self._g22 == 0.0:
            raise ValueError("airframe has no control authority (g_omega singular)")
        self._k_ind = p.induced_drag_factor
        self.last_orders = (0.0, 0.0, 0.0, 0.0)
        self.gamma_integral_rad = 0.0

    def reset(self) -> None:
        self.gamma_integral_rad = 0.0

    # ------------------------------------------------------------------ inner loops
    def rate_loop(self, state: SixDofState, p_d: float, q_d: float, r_d: float) -> tuple[float, float, float]:
        """Eq. (24): (aileron, elevator, rudder) that give the desired rate dynamics."""
        a = self.airframe
        g = self.gains
        pr, qr, rr = state.body_rates_radps
        va = state.airspeed_mps
        v_inv = va if va > _QBAR_FLOOR_SPEED_MPS else _QBAR_FLOOR_SPEED_MPS
        qbar_s = 0.5 * a.air_density_kgpm3 * v_inv * v_inv * a.wing_area_m2
        beta = state.beta_rad
        alpha = state.alpha_rad
        bn = a.span_m * 0.5 / v_inv
        pb, rb = pr * bn, rr * bn
        qsb = qbar_s * a.span_m
        l0 = qsb * (a.cl_roll0 + a.cl_beta * beta + a.cl_p * pb + a.cl_r * rb)
        m0 = qbar_s * a.chord_m * (a.cm0 + a.cm_alpha * alpha + a.cm_q * qr * a.chord_m * 0.5 / v_inv)
        n0 = qsb * (a.cn0 + a.cn_beta * beta + a.cn_p * pb + a.cn_r * rb)
        c1, c2, c3, c4, c5, c6, c7, c8, c9 = self._c
        fp = (c1 * rr + c2 * pr) * qr + c3 * l0 + c4 * n0
        fq = c5 * pr * rr - c6 * (pr * pr - rr * rr) + c7 * m0
        fr = (c8 * pr - c2 * rr) * qr + c4 * l0 + c9 * n0
        ep = g.omega_p * (p_d - pr) - fp
        eq = g.omega_q * (q_d - qr) - fq
        er = g.omega_r * (r_d - rr) - fr
        inv_q = 1.0 / qbar_s
        de = eq * inv_q / self._g22
        k = inv_q / self._det
        da = (self._g33 * ep - self._g13 * er) * k
        dr = (-self._g31 * ep + self._g11 * er) * k
        lim = a.max_aileron_rad
        da = -lim if da < -lim else lim if da > lim else da
        lim = a.max_elevator_rad
        de = -lim if de < -lim else lim if de > lim else de
        lim = a.max_rudder_rad
        dr = -lim if dr < -lim else lim if dr > lim else dr
        return da, de, dr

    def attitude_loop(
        self, state: SixDofState, phi_d: float, theta_d: float, psi_dot_d: float | None = None
    ) -> tuple[float, float, float]:
        """Eq. (28): desired body rates for the bank and pitch orders (yaw coordinated)."""
        phi, theta, _ = euler_from_quat(state.attitude_q)
        return self._attitude_rates(state, phi, theta, phi_d, theta_d, psi_dot_d)

    def _attitude_rates(self, state, phi, theta, phi_d, theta_d, psi_dot_d):
        """attitude_loop at the attitude (phi, theta) the caller has already extracted."""
        g = self.gains
        va = state.airspeed_mps
        if psi_dot_d is None:
            psi_dot_d = GRAVITY_MPS2 * math.tan(phi) / (va if va > 5.0 else 5.0)
        phi_dot = g.omega_phi * (phi_d - phi)
        theta_dot = g.omega_theta * (theta_d - theta)
        sp, cp = _sin(phi), _cos(phi)
        st, ct = _sin(theta), _cos(theta)
        p_d = phi_dot - psi_dot_d * st
        q_d = theta_dot * cp + psi_dot_d * sp * ct
        r_d = -theta_dot * sp + psi_dot_d * cp * ct + g.k_beta * state.beta_rad
        return p_d, q_d, r_d

    def velocity_loop(self, state: SixDofState, airspeed_d: float) -> float:
        """Eq. (32): throttle for the desired airspeed dynamics, in [0, 1]."""
        a = self.airframe
        va = state.airspeed_mps
        v = va if va > 1.0 else 1.0
        alpha = state.alpha_rad
        ca = _cos(alpha)
        cl_lin = a.cl0 + a.cl_alpha * alpha
        # Drag in the attached-flow region (this loop is for normal flight).
        cd = a.cd_p + cl_lin * cl_lin * self._k_ind + a.cd_de * state.controls.elevator_rad
        drag = 0.5 * a.air_density_kgpm3 * v * v * a.wing_area_m2 * cd
        f_v = -drag / a.mass_kg - GRAVITY_MPS2 * state.climb_rate_mps / v
        ur = v * ca * _cos(state.beta_rad)
        x = 1.0 - ur / a.pitch_speed_mps
        g_v = a.static_thrust_n * (x if x > 0.0 else 0.0) * ca * _cos(state.beta_rad) / a.mass_kg
        if g_v <= 1e-9:
            return 1.0 if airspeed_d > va else 0.0
        t = (self.gains.omega_v * (airspeed_d - va) - f_v) / g_v
        return 0.0 if t < 0.0 else 1.0 if t > 1.0 else t

    # ------------------------------------------------------------------ orders
    def update_orders(
        self,
        state: SixDofState,
        phi_d: float,
        theta_d: float,
        airspeed_d: float,
        psi_dot_d: float | None = None,
    ) -> Controls:
        """Zhu's flight-control algorithm (24) + (28) + (32) for bank, pitch and airspeed orders."""
        phi, theta, _ = euler_from_quat(state.attitude_q)
        if not _isfinite(phi_d):
            phi_d = phi
        if not _isfinite(theta_d):
            theta_d = theta
        if not _isfinite(airspeed_d):
            airspeed_d = state.airspeed_mps
        if psi_dot_d is not None and not _isfinite(psi_dot_d):
            psi_dot_d = None
        p_d, q_d, r_d = self._attitude_rates(state, phi, theta, phi_d, theta_d, psi_dot_d)
        da, de, dr = self.rate_loop(state, p_d, q_d, r_d)
        self.last_orders = (phi_d, theta_d, airspeed_d, math.nan if psi_dot_d is None else psi_dot_d)
        return Controls(da, de, dr, self.velocity_loop(state, airspeed_d))

    def update(
        self, state: SixDofState, command: FixedWingCommand, perf: FixedWingParams, dt_s: float = 0.01
    ) -> Controls:
        """The outer layer: a FixedWingCommand (airspeed, heading, climb, flags) -> surface and
        throttle controls, within the envelope `perf` (the guidance's FixedWingParams). `dt_s`
        is the time since the previous call (for the flight-path integrator)."""
        if state.on_ground:
            self.gamma_integral_rad = 0.0
            if command.on_ground_takeoff and not command.throttle_idle:
                return Controls(0.0, 0.0, 0.0, 1.0, True)
            return Controls()
        g = self.gains
        grav = GRAVITY_MPS2
        va = state.airspeed_mps
        v = va if va > 1.0 else 1.0
        phi, theta, _ = euler_from_quat(state.attitude_q)

        v_d = command.airspeed_mps
        if not _isfinite(v_d):
            v_d = va
        lo, hi = perf.min_airspeed_mps, perf.max_airspeed_mps
        v_d = lo if v_d < lo else hi if v_d > hi else v_d

        # Course -> coordinated-turn bank, limited (bank limit, and load factor <= (V/V_stall)^2).
        tan_max = math.tan(perf.max_bank_rad)
        cos_min = (perf.stall_airspeed_mps / v) ** 2
        if cos_min >= 1.0:
            tan_max = 0.0
        elif cos_min > _cos(perf.max_bank_rad):
            tan_max = math.sqrt(1.0 - cos_min * cos_min) / cos_min
        psi_c = command.heading_rad
        if _isfinite(psi_c):
            psi_dot_d = g.omega_psi * wrap_angle_rad(psi_c - state.heading_rad)
        else:
            psi_dot_d = 0.0
        rate_max = grav * tan_max / v
        psi_dot_d = -rate_max if psi_dot_d < -rate_max else rate_max if psi_dot_d > rate_max else psi_dot_d
        phi_d = math.atan(v * psi_dot_d / grav)

        idle = command.throttle_idle
        pitch = command.pitch_rad
        if _isfinite(pitch):
            # A pitch order (Zhu 2017's formation orders): the attitude loop's theta_d as given,
            # within the pitch limits; the flight-path law and its integrator stand by.
            theta_d = min(max(pitch, _MIN_PITCH_RAD), _MAX_PITCH_RAD)
            self.gamma_integral_rad = 0.0
        else:
            theta_d = self._flight_path_pitch(state, command, perf, v, v_d, phi, dt_s)
        p_d, q_d, r_d = self._attitude_rates(state, phi, theta, phi_d, theta_d, None)
        da, de, dr = self.rate_loop(state, p_d, q_d, r_d)
        throttle = 0.0 if idle else self.velocity_loop(state, v_d)
        self.last_orders = (phi_d, theta_d, v_d, psi_dot_d)
        return Controls(da, de, dr, throttle)

    def _flight_path_pitch(
        self,
        state: SixDofState,
        command: FixedWingCommand,
        perf: FixedWingParams,
        v: float,
        v_d: float,
        phi: float,
        dt_s: float,
    ) -> float:
        """Climb -> flight path -> pitch order theta_d (module docstring: the outer layer)."""
        a = self.airframe
        g = self.gains
        va = state.airspeed_mps
        climb = command.climb_rate_mps
        if not _isfinite(climb):
            climb = 0.0
        climb = -perf.max_sink_mps if climb < -perf.max_sink_mps else climb
        climb = perf.max_climb_mps if climb > perf.max_climb_mps else climb
        qbar_s = 0.5 * a.air_density_kgpm3 * v * v * a.wing_area_m2
        idle = command.throttle_idle
        if not idle and climb > 0.0:
            alpha = state.alpha_rad
            ur = v * _cos(alpha)
            x = 1.0 - ur / a.pitch_speed_mps
            t_avail = a.static_thrust_n * (x if x > 0.0 else 0.0)
            cl_lin = a.cl0 + a.cl_alpha * alpha
            drag = qbar_s * (a.cd_p + cl_lin * cl_lin * self._k_ind)
            acc = g.omega_v * (v_d - va)
            acc = 0.0 if acc < 0.0 else g.max_accel_reserve_mps2 if acc > g.max_accel_reserve_mps2 else acc
            c_avail = v * (t_avail * _cos(alpha) - drag - a.mass_kg * acc) / a.weight_n
            if climb > c_avail:
                climb = c_avail if c_avail > 0.0 else 0.0
        sg = climb / v
        sg = -0.9 if sg < -0.9 else 0.9 if sg > 0.9 else sg
        gamma_d = math.asin(sg)
        sg_now = state.climb_rate_mps / v
        sg_now = -1.0 if sg_now < -1.0 else 1.0 if sg_now > 1.0 else sg_now
        gamma = math.asin(sg_now)
        cphi = _cos(phi)
        nz = _cos(gamma_d) / (cphi if cphi > 0.2 else 0.2)
        # Steady angle of attack for that load factor: wing lift + the elevator's + thrust's share.
        alpha = state.alpha_rad
        cl_need = (
            nz * a.weight_n - state.thrust_n * _sin(alpha)
        ) / qbar_s - a.cl_de * state.controls.elevator_rad
        alpha_n = (cl_need - a.cl0) / a.cl_alpha
        alpha_cap = 0.9 * a.stall_alpha_rad
        limited = alpha_n > alpha_cap
        alpha_n = -0.2 if alpha_n < -0.2 else alpha_cap if limited else alpha_n
        err = gamma_d - gamma
        gamma_c = gamma_d + g.k_gamma * err + self.gamma_integral_rad
        ca, sa = _cos(alpha_n), _sin(alpha_n) * cphi
        r = math.sqrt(ca * ca + sa * sa)
        s = math.sin(gamma_c) / r
        s = -1.0 if s < -1.0 else 1.0 if s > 1.0 else s
        theta_d = math.asin(s) + math.atan2(sa, ca)
        if theta_d < _MIN_PITCH_RAD:
            theta_d = _MIN_PITCH_RAD
            limited = limited or err < 0.0
        elif theta_d > _MAX_PITCH_RAD:
            theta_d = _MAX_PITCH_RAD
            limited = limited or err > 0.0
        # Conditional integration (anti-windup): frozen while the pitch order or alpha is at its
        # limit in the direction of the error; clamped in any case.
        if not limited and dt_s > 0.0 and _isfinite(dt_s):
            i = self.gamma_integral_rad + g.ki_gamma * err * dt_s
            m = g.max_gamma_integral_rad
            self.gamma_integral_rad = -m if i < -m else m if i > m else i
        return theta_d
