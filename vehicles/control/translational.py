"""Position loop shared by the model-based multicopter controllers (rfl, nn_adaptive, smc).

Law: Zhao 2012 thesis eq. 5.37 (spec zhao2012_mpc_ch5-7.md section 4.2), per NED axis
    a = a_r + k_d (v_r - v) + k_p (p_r - p),
then the exact inversion of the translational dynamics (eq. 5.36, NED and atan2:
`euler_dynamics.thrust_and_tilt`) for collective thrust, roll and pitch. The inversion uses the
measured heading ("psi treated as known", section 4.2), so the thrust points where the position
loop wants it even while a yaw step is under way; the yaw target goes to the attitude loop.

The PD is written in its equivalent velocity form
    a = a_r + k_d (v_target - v),   v_target = v_r + (k_p / k_d) (p_r - p),
which is the same law while v_target is inside the flight limits, and lets the limits act on
the velocity the loop heads for: a setpoint 100 m away is flown at the speed limit, not with a
100 m * k_p acceleration demand (project choice; the thesis's MPC never sends such a setpoint,
its state constraints keep |v_xy| <= 2 m/s, |v_z| <= 1.2 m/s, Table 5.1).

Setpoint semantics per axis (the same as the cascaded PID, vehicles/control/pid.py):
- position (velocity NaN): v_r = 0;  position + velocity: both;  velocity only: v_target = v_r;
- acceleration: always a feed-forward a_r when finite; acceleration only: a = a_r (no feedback);
- nothing commanded on an axis (not `Setpoint.is_trackable`): the axis brakes to rest,
  v_target = 0 (documented safe behaviour; the autopilot never sends such setpoints).
- yaw: a finite yaw_rad is tracked; else a finite yaw_rate_radps is integrated into the yaw
  target, led at most `yaw_lead_limit_rad` ahead of the heading (so a rate the vehicle cannot
  follow does not wind up) and sent as a rate feed-forward; else the heading is held.
`last_velocity_sp` is v_target after limiting (NaN on acceleration-only axes); the land
detector reads its down component.

Limits (FlightLimits), in this order (vertical priority, as PX4 and the PID):
1. horizontal |v_target| <= max_speed_xy_mps (norm, direction kept), vertical v_target in
   [-max_climb_mps, max_descent_mps];
2. the horizontal feedback k_d (v_target - v) (+ drag feed-forward) is capped at
   `max_feedback_accel_xy_mps2` = 5 m/s^2 (PX4's MPC_ACC_HOR_MAX default; project choice): a
   far setpoint is approached at ~30 deg of tilt instead of the tilt limit. The reference's own
   a_r is not capped (a helix needs its 3 m/s^2 centripetal acceleration);
3. vertical thrust component in [min_thrust_fraction * weight, max_thrust_fraction * 4 T_max];
   the upper fraction (0.9, project choice) leaves 10 % of the rotors' range for the attitude
   torques, the lower one (0.12 of the weight, as the PID's MPC_THR_MIN) keeps the rotors loaded
   and the thrust axis meaningful in a fast descent;
4. horizontal force <= vertical force * tan(max_tilt_rad) and <= what the thrust limit leaves.
Measured with rfl (tests/test_rfl.py): a 50 m step at the Table 5.1 limit of 2 m/s cruises at
2.0 m/s and peaks at 2.2 m/s while levelling off (the attitude lag), with 0.43 rad peak tilt.

Drag feed-forward (project choice; the thesis model has no drag, eq. 5.1): the plant's in-plane
and vertical drag coefficients at hover (QuadParams.drag_xy/z) are added as (c / m) v_target, so
a cruise at the speed limit has no steady velocity error. With zero drag the law is exactly
eq. 5.37.

Attitude-rate feed-forward: `roll_rate_ff_radps`, `pitch_rate_ff_radps` are the finite-differenced
(thesis: "zero or finite-differenced onboard", spec section 4.2 [I]) roll and pitch of the
reference's feed-forward alone (a_r + drag of v_r, through eq. 5.36), low-passed with 0.02 s and
kept inside the rate limit. Differencing the whole target would put a derivative of the position
feedback around the attitude lag; the feed-forward part has no feedback in it. On the helix it
cuts the tracking error from 0.12 m to 0.02 m (the tilt vector turns at 1 rad/s and an attitude
loop with a 6.4 rad/s pole lags it by ~0.2 rad without it).

Gains (the thesis gives none, spec "Gaps"): k_p = (4, 4, 9) 1/s^2, k_d = (4, 4, 6) 1/s.
Horizontal: omega_n = 2 rad/s, zeta = 1. The horizontal acceleration is made by tilting, so the
attitude loop sits inside it; with the Hummingbird's 0.05 s motor lag the thesis attitude gains
(K_P = 100, K_D = 20) have their slowest closed-loop pole at 6.4 rad/s (rfl.py docstring), and
2 rad/s keeps a factor ~3 bandwidth separation. Critical damping because the attitude lag eats
phase. Measured alternatives: (3, 3) overshoots that 2 m/s cruise by 7 % instead of 11 % but
leaves 35 % more position error in a 1 m/s gust (0.06 against 0.044 m RMS); (6.25, 5) overshoots
it by 14 %.
Vertical: only the motor lag (20 rad/s) is inside it, so omega_n = 3 rad/s, zeta = 1.

Cost: ~5 us per position step (CPython 3.11; was ~8 us), i.e. ~0.5 us per 1 kHz attitude call at
100 Hz: the axes written out on local floats, `thrust_and_tilt` inline with the heading's sine
and cosine shared by both inversions, tan(max tilt) cached per FlightLimits; the arithmetic is
the per-axis law above in the same order (bit-identical targets on 12k random setpoints).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.control.euler_dynamics import GRAVITY_MPS2
from vehicles.control.setpoint import FlightLimits, Setpoint, heading_target
from vehicles.quadcopter import QuadParams

_isfinite = math.isfinite
_sin, _cos, _asin, _atan2, _sqrt, _hypot = math.sin, math.cos, math.asin, math.atan2, math.sqrt, math.hypot
_NAN = math.nan


@dataclass(frozen=True)
class TranslationalGains:
    """Per-axis (north, east, down) PD gains of eq. 5.37 and the thrust range the loop uses."""

    k_p: tuple[float, float, float] = (4.0, 4.0, 9.0)  # 1/s^2: omega_n^2 (2, 2, 3 rad/s)
    k_d: tuple[float, float, float] = (4.0, 4.0, 6.0)  # 1/s: 2 zeta omega_n, zeta = 1
    min_thrust_fraction: float = 0.12  # of the weight (PID's MPC_THR_MIN)
    max_thrust_fraction: float = 0.9  # of 4 x rotor max thrust: headroom for attitude torques
    yaw_lead_limit_rad: float = 0.5  # an integrated yaw-rate setpoint leads the heading at most this
    tilt_rate_filter_s: float = 0.02  # low-pass on the finite-differenced roll/pitch targets
    max_feedback_accel_xy_mps2: float = 5.0  # norm of k_d (v_target - v) in the horizontal [MPC_ACC_HOR_MAX]
    drag_feedforward: bool = True

    def __post_init__(self) -> None:
        if len(self.k_p) != 3 or len(self.k_d) != 3:
            raise ValueError("k_p and k_d need one value per NED axis")
        for v in (*self.k_p, *self.k_d):
            if not (_isfinite(v) and v > 0.0):
                raise ValueError(f"translational gains must be finite and > 0, got {self.k_p}, {self.k_d}")
        if not 0.0 <= self.min_thrust_fraction < 1.0:
            raise ValueError("min_thrust_fraction must be in [0, 1)")
        if not 0.0 < self.max_thrust_fraction <= 1.0:
            raise ValueError("max_thrust_fraction must be in (0, 1]")
        if not (self.max_feedback_accel_xy_mps2 > 0.0 and self.tilt_rate_filter_s >= 0.0):
            raise ValueError("max_feedback_accel_xy_mps2 must be > 0 and tilt_rate_filter_s >= 0")
        if not self.yaw_lead_limit_rad > 0.0:
            raise ValueError("yaw_lead_limit_rad must be > 0")


# Not frozen: built every physics step (or position-loop step), and a frozen dataclass costs 1.7 us
# to build against 0.35 us. Treat it as immutable all the same: every step returns a new one.
@dataclass(slots=True)
class AttitudeTarget:
    """What the position loop asks of the attitude loop."""

    thrust_n: float  # collective thrust, eq. 5.36
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_ff_radps: float
    acceleration_ned_mps2: tuple[float, float, float]  # the (limited) acceleration this realizes
    # Roll/pitch rate feed-forward: the filtered derivative of the feed-forward tilt (docstring).
    roll_rate_ff_radps: float = 0.0
    pitch_rate_ff_radps: float = 0.0

    def attitude_loop_fields(self) -> tuple[float, float, float, float, float, float, float]:
        """(roll, pitch, yaw, roll rate ff, pitch rate ff, yaw rate ff, down acceleration): what the
        model-based attitude loops (rfl, nn_adaptive) read, packed once per position-loop step so
        their 1 kHz update unpacks one tuple instead of reading seven attributes."""
        return (
            self.roll_rad,
            self.pitch_rad,
            self.yaw_rad,
            self.roll_rate_ff_radps,
            self.pitch_rate_ff_radps,
            self.yaw_rate_ff_radps,
            self.acceleration_ned_mps2[2],
        )


def tilt_compensated_thrust_n(
    acc_down_mps2: float, roll_rad: float, pitch_rad: float, mass_kg: float
) -> float:
    """Thrust that gives the vertical acceleration `acc_down_mps2` at the *measured* roll and pitch.

    The Z row of eq. 5.1 solved for T (exact feedback linearization of the vertical channel): it
    equals eq. 5.36's T once the attitude has reached its target, and keeps the height while it
    has not. cos(roll) cos(pitch) is floored at 0.5 (60 deg) so a tumbling vehicle is not sent
    to full thrust sideways.
    """
    c = math.cos(roll_rad) * math.cos(pitch_rad)
    c = 0.5 if c < 0.5 else c
    t = mass_kg * (GRAVITY_MPS2 - acc_down_mps2) / c
    return t if t > 0.0 else 0.0


class TranslationalLoop:
    """Eq. 5.37 + eq. 5.36 with flight limits. Holds only the heading target."""

    def __init__(self, params: QuadParams, limits: FlightLimits | None = None,
                 gains: TranslationalGains | None = None) -> None:  # fmt: skip
        self.params = params
        self.limits = limits or FlightLimits()
        self.gains = gains or TranslationalGains()
        g = self.gains
        self._kd = g.k_d
        self._ratio = tuple(p / d for p, d in zip(g.k_p, g.k_d))  # k_p / k_d, 1/s
        m = params.mass_kg
        if g.drag_feedforward:
            self._drag = (
                params.drag_xy_n_per_mps / m,
                params.drag_xy_n_per_mps / m,
                params.drag_z_n_per_mps / m,
            )
        else:
            self._drag = (0.0, 0.0, 0.0)
        self._fb_max = g.max_feedback_accel_xy_mps2
        self._f_min = g.min_thrust_fraction * params.weight_n
        self._f_max = g.max_thrust_fraction * 4.0 * params.rotor_max_thrust_n
        if self._f_max <= self._f_min:
            raise ValueError("the rotors cannot lift this vehicle within the thrust fractions")
        self._f_max_sq = self._f_max**2
        self._lim_cached: FlightLimits | None = None  # the FlightLimits _tan_tilt was computed for
        self._tan_tilt = 0.0
        self.reset(0.0)

    def reset(self, yaw_rad: float) -> None:
        """Hold `yaw_rad` and forget the last target (arming, mode change)."""
        self._yaw_sp = float(yaw_rad)
        self.last_velocity_sp = (math.nan, math.nan, math.nan)
        w = self.params.weight_n
        self.last_target = AttitudeTarget(w, 0.0, 0.0, self._yaw_sp, 0.0, (0.0, 0.0, 0.0))
        self._tilt_prev: tuple[float, float] | None = None
        self._tilt_rate = (0.0, 0.0)

    def hold_yaw(self, yaw_rad: float) -> None:
        self._yaw_sp = float(yaw_rad)

    def update(
        self, position_ned_m, velocity_ned_mps, yaw_rad: float, sp: Setpoint, dt_s: float
    ) -> AttitudeTarget:
        """One position-loop step. A non-finite measured state keeps the previous target.

        Written out per axis on local floats (it runs at 100 Hz inside every 1 kHz controller);
        the arithmetic is the per-axis law of the module docstring, in the same order.
        """
        pn, pe, pd = position_ned_m
        vn, ve, vd = velocity_ned_mps
        if not (
            _isfinite(pn + pe + pd + vn + ve + vd + yaw_rad) and _isfinite(dt_s) and dt_s > 0.0
        ):  # a NaN estimate must not reach the rotors
            return self.last_target
        lim = self.limits
        if lim is not self._lim_cached:  # limits are assignable: recompute what depends on them
            self._lim_cached = lim
            self._tan_tilt = math.tan(lim.max_tilt_rad)
        kd0, kd1, kd2 = self._kd
        r0, r1, r2 = self._ratio
        sp_p0, sp_p1, sp_p2 = sp.position_ned_m
        sp_v0, sp_v1, sp_v2 = sp.velocity_ned_mps
        sp_a0, sp_a1, sp_a2 = sp.acceleration_ned_mps2
        fin_v0, fin_v1, fin_v2 = _isfinite(sp_v0), _isfinite(sp_v1), _isfinite(sp_v2)
        fin_a0, fin_a1, fin_a2 = _isfinite(sp_a0), _isfinite(sp_a1), _isfinite(sp_a2)

        # Velocity the loop heads for (NaN: acceleration only, no feedback on that axis; nothing
        # commanded: brake, 0).
        if _isfinite(sp_p0):
            vt0 = (sp_v0 if fin_v0 else 0.0) + r0 * (sp_p0 - pn)
        else:
            vt0 = sp_v0 if fin_v0 else _NAN if fin_a0 else 0.0
        if _isfinite(sp_p1):
            vt1 = (sp_v1 if fin_v1 else 0.0) + r1 * (sp_p1 - pe)
        else:
            vt1 = sp_v1 if fin_v1 else _NAN if fin_a1 else 0.0
        if _isfinite(sp_p2):
            vt2 = (sp_v2 if fin_v2 else 0.0) + r2 * (sp_p2 - pd)
        else:
            vt2 = sp_v2 if fin_v2 else _NAN if fin_a2 else 0.0
        fin_t0, fin_t1, fin_t2 = _isfinite(vt0), _isfinite(vt1), _isfinite(vt2)
        vmax = lim.max_speed_xy_mps
        if fin_t0 and fin_t1:
            speed = _hypot(vt0, vt1)
            if speed > vmax:
                k = vmax / speed
                vt0 *= k
                vt1 *= k
        else:
            if fin_t0:
                vt0 = -vmax if vt0 < -vmax else vmax if vt0 > vmax else vt0
            if fin_t1:
                vt1 = -vmax if vt1 < -vmax else vmax if vt1 > vmax else vt1
        if fin_t2:
            v_up, v_down = lim.max_climb_mps, lim.max_descent_mps
            vt2 = -v_up if vt2 < -v_up else v_down if v_down < vt2 else vt2

        drag0, drag1, drag2 = self._drag
        fb0 = drag0 * vt0 + kd0 * (vt0 - vn) if fin_t0 else 0.0
        fb1 = drag1 * vt1 + kd1 * (vt1 - ve) if fin_t1 else 0.0
        fb2 = drag2 * vt2 + kd2 * (vt2 - vd) if fin_t2 else 0.0
        # The horizontal feedback alone is capped (the feed-forward a_r is not): a far setpoint is
        # approached at a moderate tilt, and the attitude lag then overshoots the speed less.
        fb_max = self._fb_max
        fb_xy = _hypot(fb0, fb1)
        if fb_xy > fb_max:
            k = fb_max / fb_xy
            fb0 *= k
            fb1 *= k
        a0 = sp_a0 if fin_a0 else 0.0
        a1 = sp_a1 if fin_a1 else 0.0
        a2 = sp_a2 if fin_a2 else 0.0
        # Past a speed limit the feed-forward must not push further out (as the PID): the capped
        # feedback would lose against a large one and the vehicle would overspeed.
        h_speed = _hypot(vn, ve)
        if h_speed > vmax and (fin_t0 or fin_t1):
            along = (a0 * vn + a1 * ve) / h_speed
            if along > 0.0:
                a0 -= along * vn / h_speed
                a1 -= along * ve / h_speed
        if fin_t2 and ((vd < -lim.max_climb_mps and a2 < 0.0) or (vd > lim.max_descent_mps and a2 > 0.0)):
            a2 = 0.0
        acc0 = a0 + fb0
        acc1 = a1 + fb1
        acc2 = a2 + fb2

        # Thrust limits, vertical first, then tilt and what the thrust limit leaves sideways.
        m = self.params.mass_kg
        f_min, f_max = self._f_min, self._f_max
        f_up = m * (GRAVITY_MPS2 - acc2)
        f_up = f_min if f_up < f_min else f_max if f_up > f_max else f_up
        room = self._f_max_sq - f_up * f_up
        fh_max = f_up * self._tan_tilt
        fh_side = _sqrt(0.0 if 0.0 > room else room)
        if fh_side < fh_max:
            fh_max = fh_side
        fh = m * _hypot(acc0, acc1)
        if fh > fh_max:
            k = fh_max / fh
            acc0 *= k
            acc1 *= k
        acc2 = GRAVITY_MPS2 - f_up / m
        self.last_velocity_sp = (vt0, vt1, vt2)

        self._yaw_sp, yaw_rate_ff = heading_target(
            sp, self._yaw_sp, yaw_rad, dt_s, lim.max_yaw_rate_radps, self.gains.yaw_lead_limit_rad
        )

        # Roll and pitch about the *measured* heading (the thesis treats psi as known, section
        # 4.2): while the vehicle turns toward the yaw target the thrust still points the right way.
        # euler_dynamics.thrust_and_tilt, inline, sharing sin/cos of the heading with the
        # feed-forward tilt below.
        sy, cy = _sin(yaw_rad), _cos(yaw_rad)
        fn = -m * acc0
        fe = -m * acc1
        fd = m * (GRAVITY_MPS2 - acc2)
        thrust = _sqrt(fn * fn + fe * fe + fd * fd)
        if thrust < 1e-9:
            thrust = roll = pitch = 0.0
        else:
            x = (fn * sy - fe * cy) / thrust
            x = 1.0 if x > 1.0 else -1.0 if x < -1.0 else x
            roll, pitch = _asin(x), _atan2(fn * cy + fe * sy, fd)
        # Target rates for the attitude loop's eta_dot_r (spec section 4.2 [I]: finite-differenced
        # onboard), low-passed and kept inside the rate limit. Differenced is the tilt of the
        # feed-forward alone (a_r plus the drag of v_r), not of the whole target: a derivative of
        # the feedback part would close a second, faster loop around the attitude lag.
        fn = -m * ((sp_a0 if fin_a0 else 0.0) + (drag0 * sp_v0 if fin_v0 else 0.0))
        fe = -m * ((sp_a1 if fin_a1 else 0.0) + (drag1 * sp_v1 if fin_v1 else 0.0))
        fd = m * (GRAVITY_MPS2 - ((sp_a2 if fin_a2 else 0.0) + (drag2 * sp_v2 if fin_v2 else 0.0)))
        t_ff = _sqrt(fn * fn + fe * fe + fd * fd)
        if t_ff < 1e-9:
            roll_ff = pitch_ff = 0.0
        else:
            x = (fn * sy - fe * cy) / t_ff
            x = 1.0 if x > 1.0 else -1.0 if x < -1.0 else x
            roll_ff, pitch_ff = _asin(x), _atan2(fn * cy + fe * sy, fd)
        if self._tilt_prev is None:
            self._tilt_prev = (roll_ff, pitch_ff)
        k = dt_s / (self.gains.tilt_rate_filter_s + dt_s)
        rmax = lim.max_roll_pitch_rate_radps
        roll_prev, pitch_prev = self._tilt_prev
        dr0, dp0 = self._tilt_rate
        dr = dr0 + ((roll_ff - roll_prev) / dt_s - dr0) * k
        dp = dp0 + ((pitch_ff - pitch_prev) / dt_s - dp0) * k
        dr = -rmax if dr < -rmax else rmax if dr > rmax else dr
        dp = -rmax if dp < -rmax else rmax if dp > rmax else dp
        self._tilt_prev = (roll_ff, pitch_ff)
        self._tilt_rate = (dr, dp)
        target = AttitudeTarget(thrust, roll, pitch, self._yaw_sp, yaw_rate_ff, (acc0, acc1, acc2), dr, dp)
        self.last_target = target
        return target
