"""What a vehicle knows of its own state: a GPS receiver and the GPS/INS filter behind it.

One piece for every airframe (SimulatedQuad, SimulatedPlane): the body model hands it each
physics step's old and new true state, and it answers what the vehicle believes.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicles.environment import GpsFix, GpsReceiver, GpsSpec
from vehicles.estimator import NavigationFilter


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """What the vehicle believes of itself (attitude and rates are taken as perfect)."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    attitude_q: tuple[float, float, float, float]
    body_rates_radps: tuple[float, float, float]


class OnboardNavigation:
    def __init__(self, spec: GpsSpec, seed: int, initial_state) -> None:
        self.gps_spec = spec
        self.gps = GpsReceiver(spec, seed)
        self.nav = NavigationFilter(initial_state.position_ned_m, initial_state.velocity_ned_mps)
        self._ideal = spec.noiseless  # a perfect receiver: the truth is the estimate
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
            else:
                nav = self.nav
                est = NavEstimate(
                    nav.position_ned_m, nav.velocity_ned_mps, state.attitude_q, state.body_rates_radps
                )
            self._estimate = est
        return est

    def step(self, old, new, t_s: float, dt_s: float) -> None:
        """After one physics step from `old` to `new` (true states) ending at `t_s`."""
        self._estimate = None
        if self._ideal:
            return
        # What an IMU integrates, contact impulses included.
        acc = tuple((b - a) / dt_s for a, b in zip(old.velocity_ned_mps, new.velocity_ned_mps))
        self.nav.propagate(acc, dt_s)
        fix = self.gps.poll(t_s, new.position_ned_m, new.velocity_ned_mps)
        if fix is not None:
            self.nav.correct(fix, t_s - self._last_fix_s)
            self._last_fix_s = t_s
            self._last_fix = fix
