"""One simulated fixed-wing plane: low-order plane model + environment + GPS + navigation filter.

The fixed-wing counterpart of vehicles/simulated_quad.py, with the same attribute names where
they mean the same thing (`params`, `state`, `t_s`, `wind`, `gps_spec`, `position_valid`,
`latest_gps_fix()`, `estimate()`, `advance()`), so the autopilot and telemetry layers read either.
The state (vehicles.fixed_wing.FixedWingState) carries `position_ned_m`, `velocity_ned_mps`,
`attitude_q`, `body_rates_radps`, `acceleration_ned_mps2` and `on_ground` like QuadState.
It knows nothing of modes, MAVLink or sockets; `advance` takes the speed/heading/climb
autopilot's command instead of rotor speeds.

Navigation exactly as SimulatedQuad: GPS fixes of the truth with white noise feed the GPS/INS
complementary filter (vehicles/estimator.py), propagated with the acceleration over each step;
attitude, rates and airspeed are taken as perfect. With a noiseless receiver the estimate is
the truth.
"""

from __future__ import annotations

import math

from vehicles import fixed_wing
from vehicles.environment import GpsFix, GpsReceiver, GpsSpec, SteadyWind
from vehicles.estimator import NavigationFilter
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams, FixedWingState
from vehicles.simulated_quad import PHYSICS_RATE_HZ, NavEstimate

__all__ = ["PHYSICS_RATE_HZ", "NavEstimate", "SimulatedPlane"]


class SimulatedPlane:
    def __init__(
        self,
        params: FixedWingParams,
        initial_state: FixedWingState,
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

    @property
    def airspeed_mps(self) -> float:
        return self.state.airspeed_mps

    @property
    def groundspeed_mps(self) -> float:
        vn, ve, _ = self.state.velocity_ned_mps
        return math.hypot(vn, ve)

    @property
    def throttle_fraction(self) -> float:
        """Thrust as a fraction of the maximum thrust (what VFR_HUD's throttle shows)."""
        return self.state.thrust_n / self.params.max_thrust_n

    @property
    def propulsion_power_w(self) -> float:
        """What the motor draws now (without the avionics)."""
        return fixed_wing.propulsion_power_w(self.state, self.params)

    @property
    def electrical_power_w(self) -> float:
        """Propulsion plus the avionics' constant `params.avionics_power_w`. A battery model that
        adds its own avionics draw should take `propulsion_power_w` instead."""
        return fixed_wing.electrical_power_w(self.state, self.params)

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

    def advance(self, command: FixedWingCommand, dt_s: float) -> None:
        self._estimate = None
        old = self.state
        new = fixed_wing.step(old, command, self.wind.at(self.t_s), dt_s, self.params)
        self.state = new
        self.t_s += dt_s
        if self._ideal_nav:
            return
        # What an IMU integrates, touchdown and lift-off included.
        acc = tuple((b - a) / dt_s for a, b in zip(old.velocity_ned_mps, new.velocity_ned_mps))
        self.nav.propagate(acc, dt_s)
        fix = self.gps.poll(self.t_s, new.position_ned_m, new.velocity_ned_mps)
        if fix is not None:
            self.nav.correct(fix, self.t_s - self._last_fix_s)
            self._last_fix_s = self.t_s
            self._last_fix = fix
