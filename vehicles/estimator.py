"""Navigation estimate of position and velocity: a GPS/INS complementary filter.

Between fixes the estimate is propagated with the measured acceleration (an ideal IMU for now);
each fix pulls position and velocity toward the GPS with first-order time constants, which is
what an autopilot's EKF amounts to in steady state. With a noiseless receiver the estimate
equals the truth exactly (same integration rule as the physics), so noise-free runs plan on
the true state.

Time constants: 3 s for position and 1 s for velocity (project choice, of the order of the
steady-state gains of PX4's EKF2 GPS fusion). With 1 m / 3 m white GPS noise at 5 Hz this leaves
about 0.18 m / 0.55 m of position error, correlated over a few seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicles.environment import GpsFix


@dataclass(frozen=True, slots=True)
class FilterGains:
    position_time_constant_s: float = 3.0
    velocity_time_constant_s: float = 1.0


class NavigationFilter:
    def __init__(self, position_ned_m, velocity_ned_mps, gains: FilterGains | None = None) -> None:
        self.gains = gains or FilterGains()
        self.position_ned_m = tuple(float(v) for v in position_ned_m)
        self.velocity_ned_mps = tuple(float(v) for v in velocity_ned_mps)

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
        self.position_ned_m = tuple(e + kp * (m - e) for e, m in zip(self.position_ned_m, fix.position_ned_m))
        self.velocity_ned_mps = tuple(
            e + kv * (m - e) for e, m in zip(self.velocity_ned_mps, fix.velocity_ned_mps)
        )

    def reset(self, position_ned_m, velocity_ned_mps) -> None:
        self.position_ned_m = tuple(float(v) for v in position_ned_m)
        self.velocity_ned_mps = tuple(float(v) for v in velocity_ned_mps)
