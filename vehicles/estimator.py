"""Navigation estimate of position and velocity: a GPS/INS (+ barometer) complementary filter.

Between fixes the estimate is propagated with the measured acceleration (the IMU's, see
vehicles/sensors.py; an ideal IMU gives the true acceleration); each fix pulls position and
velocity toward the GPS with first-order time constants, which is what an autopilot's EKF
amounts to in steady state. With a noiseless receiver and ideal sensors the estimate equals the
truth exactly (same integration rule as the physics), so noise-free runs plan on the true state.

Time constants: 3 s for position and 1 s for velocity (project choice, of the order of the
steady-state gains of PX4's EKF2 GPS fusion). With 1 m / 3 m white GPS noise at 5 Hz this leaves
about 0.18 m / 0.55 m of position error, correlated over a few seconds.

With a barometer (`use_baro=True`) the vertical channel is the barometer's, as in PX4 (EKF2_HGT_REF
baro) and ArduPilot: each baro sample pulls the down position and velocity toward the
barometric altitude with a critically damped second-order complementary filter (gains 2 / tau
and 1 / tau^2, tau = 1 s, project choice: the 0.2 m white baro noise leaves ~0.03 m). The GPS
height, far noisier (3 m), is weighted lower: it only estimates the barometer's slow drift (its
offset from GPS height), low-passed with a 30 s time constant (project choice: 3 m at 5 Hz
leaves ~0.17 m of offset noise; a 1 m / 600 s drift is tracked within ~0.2 m). GPS velocity is
still fused on all three axes.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicles.environment import GpsFix


@dataclass(frozen=True, slots=True)
class FilterGains:
    position_time_constant_s: float = 3.0
    velocity_time_constant_s: float = 1.0
    baro_time_constant_s: float = 1.0
    baro_offset_time_constant_s: float = 30.0


class NavigationFilter:
    def __init__(
        self, position_ned_m, velocity_ned_mps, gains: FilterGains | None = None, use_baro: bool = False
    ) -> None:
        self.gains = gains or FilterGains()
        self.use_baro = use_baro
        pn, pe, pd = position_ned_m
        vn, ve, vd = velocity_ned_mps
        self.position_ned_m: tuple[float, float, float] = (float(pn), float(pe), float(pd))
        self.velocity_ned_mps: tuple[float, float, float] = (float(vn), float(ve), float(vd))
        # Barometric altitude minus true altitude, as estimated from GPS (0: zeroed at boot).
        self.baro_offset_m = 0.0
        self._ground_down_m = self.position_ned_m[2]  # down at boot, where the baro reads 0 + offset

    def propagate(self, acceleration_ned_mps2, dt_s: float) -> None:
        vn, ve, vd = self.velocity_ned_mps
        an, ae, ad = acceleration_ned_mps2
        nvn, nve, nvd = vn + an * dt_s, ve + ae * dt_s, vd + ad * dt_s
        pn, pe, pd = self.position_ned_m
        h = 0.5 * dt_s
        self.position_ned_m = (pn + (vn + nvn) * h, pe + (ve + nve) * h, pd + (vd + nvd) * h)
        self.velocity_ned_mps = (nvn, nve, nvd)

    def correct(self, fix: GpsFix, dt_since_last_fix_s: float) -> None:
        kp = min(1.0, dt_since_last_fix_s / self.gains.position_time_constant_s)
        kv = min(1.0, dt_since_last_fix_s / self.gains.velocity_time_constant_s)
        if self.use_baro:
            pn, pe, pd = self.position_ned_m
            fn, fe, fd = fix.position_ned_m
            # The estimated down position follows the baro; its gap to GPS down is the baro's drift.
            ko = min(1.0, dt_since_last_fix_s / self.gains.baro_offset_time_constant_s)
            self.baro_offset_m += ko * (fd - pd)
            self.position_ned_m = (pn + kp * (fn - pn), pe + kp * (fe - pe), pd)
        else:
            (pn, pe, pd), (fn, fe, fd) = self.position_ned_m, fix.position_ned_m
            self.position_ned_m = (pn + kp * (fn - pn), pe + kp * (fe - pe), pd + kp * (fd - pd))
        (vn, ve, vd), (gn, ge, gd) = self.velocity_ned_mps, fix.velocity_ned_mps
        self.velocity_ned_mps = (vn + kv * (gn - vn), ve + kv * (ge - ve), vd + kv * (gd - vd))

    def correct_baro(self, baro_altitude_m: float, dt_since_last_s: float) -> None:
        """A barometer sample: altitude above the boot point (m, up), drift included."""
        tau = self.gains.baro_time_constant_s
        k = min(0.5, dt_since_last_s / tau)
        pn, pe, pd = self.position_ned_m
        vn, ve, vd = self.velocity_ned_mps
        measured_down = self._ground_down_m - (baro_altitude_m - self.baro_offset_m)
        r = measured_down - pd
        self.position_ned_m = (pn, pe, pd + 2.0 * k * r)
        self.velocity_ned_mps = (vn, ve, vd + k * r / tau)

    def reset(self, position_ned_m, velocity_ned_mps) -> None:
        pn, pe, pd = position_ned_m
        vn, ve, vd = velocity_ned_mps
        self.position_ned_m = (float(pn), float(pe), float(pd))
        self.velocity_ned_mps = (float(vn), float(ve), float(vd))
