"""What a vehicle knows of its own state: GPS receiver, IMU, barometer, AHRS and the GPS/INS filter.

One piece for every airframe (SimulatedQuad, SimulatedPlane): the body model hands it each
physics step's old and new true state, and it answers what the vehicle believes.

Per step, with sensor noise on (vehicles/sensors.py): the IMU draws its white noise; the AHRS
error integrates the gyro error and relaxes toward its reference's error; the filter propagates
with the measured acceleration, which carries the accelerometer error and the attitude error's
share of the specific force (an estimated attitude off by e rotates the measured specific force
f = a - g by e: error e x f, ~0.17 m/s^2 per degree of tilt in hover; this is how attitude errors
reach the position estimate in a real INS). At 50 Hz (a slow tick) the biases and the AHRS
reference error move and the barometer is sampled; at the GPS rate a fix is fused.
The estimate: position / velocity from the filter, attitude = dq(e) * q_true, body rates = the
gyro measurement (truth + bias + noise; the AHRS does not estimate the bias).

With every sensor ideal (the default `SensorSpec()`) nothing of this runs: a noiseless GPS gives
the truth as the estimate, a noisy one the filter of earlier runs, bit for bit.

Cost per physics step (step + estimate, CPython 3.11, min of 7 x 50 000): everything ideal 0.7 us;
1 m / 3 m GPS with ideal sensors 1.95 us; the same with `SensorSpec.typical()` 4.4 us (+2.4 us).
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicles.environment import GpsFix, GpsReceiver, GpsSpec
from vehicles.estimator import NavigationFilter
from vehicles.sensors import GRAVITY_MPS2, AttitudeEstimator, Barometer, Imu, SensorSpec, rotate_by_error

SLOW_TICK_S = 0.02  # biases and the AHRS reference error move at 50 Hz (their times are >= seconds)


# Not frozen: built every physics step (or position-loop step), and a frozen dataclass costs 1.7 us
# to build against 0.35 us. Treat it as immutable all the same: every step returns a new one.
@dataclass(slots=True, init=False)  # the constructor written out: see quadcopter.QuadState
class NavEstimate:
    """What the vehicle believes of itself."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    attitude_q: tuple[float, float, float, float]
    body_rates_radps: tuple[float, float, float]

    def __init__(
        self,
        position_ned_m: tuple[float, float, float],
        velocity_ned_mps: tuple[float, float, float],
        attitude_q: tuple[float, float, float, float],
        body_rates_radps: tuple[float, float, float],
    ) -> None:
        self.position_ned_m = position_ned_m
        self.velocity_ned_mps = velocity_ned_mps
        self.attitude_q = attitude_q
        self.body_rates_radps = body_rates_radps


class OnboardNavigation:
    def __init__(self, spec: GpsSpec, seed: int, initial_state, sensors: SensorSpec | None = None) -> None:
        self.gps_spec = spec
        self.sensors = sensors or SensorSpec()
        self.gps = GpsReceiver(spec, seed)
        s = self.sensors
        self._ideal = spec.noiseless and s.noiseless  # perfect sensors: the truth is the estimate
        # Ideal IMU and AHRS: the filter propagates on the true acceleration (the filter of earlier runs).
        self._ideal_imu = s.imu.noiseless and s.ahrs.noiseless
        self.nav = NavigationFilter(
            initial_state.position_ned_m, initial_state.velocity_ned_mps, use_baro=s.baro is not None
        )
        self._ground_down_m = float(initial_state.position_ned_m[2])
        # Built only when they are used (each owns seeded random streams).
        self.imu = None if self._ideal_imu else Imu(s.imu, seed)
        self.ahrs = None if self._ideal_imu else AttitudeEstimator(s.ahrs, seed)
        self.baro = Barometer(s.baro, seed) if s.baro is not None and not self._ideal else None
        self._last_baro_s = 0.0
        self._next_slow_s = SLOW_TICK_S
        self._last_slow_s = 0.0
        self._gyro_error = (0.0, 0.0, 0.0)
        self._attitude_error = (0.0, 0.0, 0.0) if self.ahrs is None else self.ahrs.error_ned_rad
        self._last_fix_s = 0.0
        self._last_fix: GpsFix | None = None
        self._estimate: NavEstimate | None = None

    def has_fix(self, t_s: float) -> bool:
        return self.gps.has_fix(t_s)

    def latest_fix(self, state) -> GpsFix:
        """The receiver's last raw fix (a perfect receiver reports the truth)."""
        if self._last_fix is None:
            return GpsFix(state.position_ned_m, state.velocity_ned_mps)
        return self._last_fix

    def estimate(self, state) -> NavEstimate:
        """The estimate after the last step (built once per step: callers ask several times)."""
        est = self._estimate
        if est is None:
            if self._ideal:
                est = NavEstimate(
                    state.position_ned_m, state.velocity_ned_mps, state.attitude_q, state.body_rates_radps
                )
            elif self._ideal_imu:
                nav = self.nav
                est = NavEstimate(
                    nav.position_ned_m, nav.velocity_ned_mps, state.attitude_q, state.body_rates_radps
                )
            else:
                nav = self.nav
                wx, wy, wz = state.body_rates_radps
                gx, gy, gz = self._gyro_error
                est = NavEstimate(
                    nav.position_ned_m,
                    nav.velocity_ned_mps,
                    rotate_by_error(self._attitude_error, state.attitude_q),
                    (wx + gx, wy + gy, wz + gz),
                )
            self._estimate = est
        return est

    def step(self, old, new, t_s: float, dt_s: float) -> None:
        """After one physics step from `old` to `new` (true states) ending at `t_s`."""
        self._estimate = None
        if self._ideal:
            return
        # What an IMU integrates, contact impulses included.
        ov, nv = old.velocity_ned_mps, new.velocity_ned_mps
        if self._ideal_imu:
            self.nav.propagate(tuple((b - a) / dt_s for a, b in zip(ov, nv)), dt_s)
        else:
            self.nav.propagate(self._measured_acceleration(ov, nv, t_s, dt_s), dt_s)
        baro = self.baro
        if baro is not None:
            alt = baro.poll(t_s, self._ground_down_m - new.position_ned_m[2])
            if alt is not None:
                self.nav.correct_baro(alt, t_s - self._last_baro_s)
                self._last_baro_s = t_s
        fix = self.gps.poll(t_s, new.position_ned_m, new.velocity_ned_mps)
        if fix is not None:
            self.nav.correct(fix, t_s - self._last_fix_s)
            self._last_fix_s = t_s
            self._last_fix = fix

    def _measured_acceleration(self, ov, nv, t_s: float, dt_s: float):
        imu, ahrs = self.imu, self.ahrs
        assert imu is not None and ahrs is not None  # only called with a noisy IMU
        if t_s + 1e-9 >= self._next_slow_s:
            dt_slow = round(t_s - self._last_slow_s, 6)
            self._last_slow_s = t_s
            while self._next_slow_s <= t_s + 1e-9:
                self._next_slow_s += SLOW_TICK_S
            imu.update_biases(dt_slow)
            ahrs.update_reference(dt_slow)
        gx, gy, gz, ban, bae, bad = imu.sample(dt_s)
        self._gyro_error = (gx, gy, gz)
        ex, ey, ez = self._attitude_error = ahrs.step(gx, gy, gz, dt_s)
        inv = 1.0 / dt_s
        an, ae, ad = (nv[0] - ov[0]) * inv, (nv[1] - ov[1]) * inv, (nv[2] - ov[2]) * inv
        fd = ad - GRAVITY_MPS2  # specific force, NED (fn = an, fe = ae)
        return (
            an + ban + ey * fd - ez * ae,
            ae + bae + ez * an - ex * fd,
            ad + bad + ex * ae - ey * an,
        )
