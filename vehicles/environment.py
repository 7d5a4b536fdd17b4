"""What the world does to a vehicle: wind, and the GPS receiver's noise and fix.

Pure models, seeded: a run with the same seed draws the same noise sequence on the same
simulated time grid, whatever the wall-clock speed.
"""

from __future__ import annotations

import random
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SteadyWind:
    """Uniform, constant wind: the velocity of the air in NED (m/s), i.e. where it blows TO."""

    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def at(self, t_s: float) -> tuple[float, float, float]:
        return self.velocity_ned_mps


@dataclass(frozen=True, slots=True)
class GpsSpec:
    """A GPS receiver: white position and velocity noise per fix, fix rate and time to first fix.

    The sigmas are 1-sigma per axis (each horizontal axis, and vertical). Low-cost receivers of
    the Liao 2014 flight test: 1 m horizontal, 3 m vertical; velocity from Doppler is far better
    (0.1 m/s). Zero sigmas make a perfect receiver that still needs `fix_delay_s` to get a fix.
    """

    horizontal_sigma_m: float = 0.0
    vertical_sigma_m: float = 0.0
    velocity_sigma_mps: float = 0.0
    rate_hz: float = 5.0
    fix_delay_s: float = 3.0

    @property
    def noiseless(self) -> bool:
        return (
            self.horizontal_sigma_m == 0.0 and self.vertical_sigma_m == 0.0 and self.velocity_sigma_mps == 0.0
        )


@dataclass(frozen=True, slots=True)
class GpsFix:
    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]


class GpsReceiver:
    """Samples fixes of the true state at the receiver rate, on simulated time."""

    def __init__(self, spec: GpsSpec, seed: int) -> None:
        self.spec = spec
        self._rng = random.Random(seed)
        self._period_s = 1.0 / spec.rate_hz
        self._next_fix_s = spec.fix_delay_s

    def has_fix(self, t_s: float) -> bool:
        return t_s >= self.spec.fix_delay_s

    def poll(self, t_s: float, position_ned_m, velocity_ned_mps) -> GpsFix | None:
        """A new fix if one is due at t_s, else None."""
        if t_s + 1e-9 < self._next_fix_s:
            return None
        while self._next_fix_s <= t_s + 1e-9:
            self._next_fix_s += self._period_s
        s = self.spec
        g = self._rng.gauss
        pos = (
            position_ned_m[0] + g(0.0, s.horizontal_sigma_m),
            position_ned_m[1] + g(0.0, s.horizontal_sigma_m),
            position_ned_m[2] + g(0.0, s.vertical_sigma_m),
        )
        vel = (
            velocity_ned_mps[0] + g(0.0, s.velocity_sigma_mps),
            velocity_ned_mps[1] + g(0.0, s.velocity_sigma_mps),
            velocity_ned_mps[2] + g(0.0, s.velocity_sigma_mps),
        )
        return GpsFix(pos, vel)
