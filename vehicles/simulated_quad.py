"""One simulated quadcopter: rigid body + environment + GPS + navigation filter.

Joins the pure pieces into the object both the SITL process and the in-process batch simulator
step at the physics rate. It knows nothing of modes, MAVLink or sockets.
"""

from __future__ import annotations

from dataclasses import dataclass

from vehicles import quadcopter
from vehicles.environment import GpsFix, GpsReceiver, GpsSpec, SteadyWind
from vehicles.estimator import NavigationFilter
from vehicles.quadcopter import QuadParams, QuadState

PHYSICS_RATE_HZ = 400.0


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """What the vehicle believes of itself (attitude and rates are taken as perfect)."""

    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    attitude_q: tuple[float, float, float, float]
    body_rates_radps: tuple[float, float, float]


class SimulatedQuad:
    def __init__(
        self,
        params: QuadParams,
        initial_state: QuadState,
        wind: SteadyWind | None = None,
        gps: GpsSpec | None = None,
        seed: int = 0,
    ) -> None:
        self.params = params
        self.state = initial_state
        self.wind = wind or SteadyWind()
        self.gps_spec = gps or GpsSpec()
        self.gps = GpsReceiver(self.gps_spec, seed)
        self.nav = NavigationFilter(initial_state.position_ned_m, initial_state.velocity_ned_mps)
        self.t_s = 0.0
        self._last_fix_s = 0.0
        self._last_fix: GpsFix | None = None
        self._ideal_nav = self.gps_spec.noiseless
        self._estimate: NavEstimate | None = None

    @property
    def position_valid(self) -> bool:
        return self.gps.has_fix(self.t_s)

    def latest_gps_fix(self) -> GpsFix:
        """The receiver's last raw fix (a perfect receiver reports the truth)."""
        if self._last_fix is None:
            s = self.state
            return GpsFix(s.position_ned_m, s.velocity_ned_mps)
        return self._last_fix

    def estimate(self) -> NavEstimate:
        """The estimate after the last step (built once per step: callers ask several times)."""
        est = self._estimate
        if est is None:
            s = self.state
            if self._ideal_nav:
                est = NavEstimate(s.position_ned_m, s.velocity_ned_mps, s.attitude_q, s.body_rates_radps)
            else:
                est = NavEstimate(
                    self.nav.position_ned_m, self.nav.velocity_ned_mps, s.attitude_q, s.body_rates_radps
                )
            self._estimate = est
        return est

    def advance(self, rotor_cmd_rpm, dt_s: float) -> None:
        self._estimate = None
        old = self.state
        new = quadcopter.step(old, rotor_cmd_rpm, self.wind.at(self.t_s), dt_s, self.params)
        self.state = new
        self.t_s += dt_s
        if self._ideal_nav:
            return
        # What an IMU integrates, contact impulses included.
        acc = tuple((b - a) / dt_s for a, b in zip(old.velocity_ned_mps, new.velocity_ned_mps))
        self.nav.propagate(acc, dt_s)
        fix = self.gps.poll(self.t_s, new.position_ned_m, new.velocity_ned_mps)
        if fix is not None:
            self.nav.correct(fix, self.t_s - self._last_fix_s)
            self._last_fix_s = self.t_s
            self._last_fix = fix
