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
from vehicles.environment import GpsFix, GpsSpec, SteadyWind
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams, FixedWingState
from vehicles.onboard_navigation import NavEstimate, OnboardNavigation
from vehicles.simulated_quad import PHYSICS_RATE_HZ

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
        self.navigation = OnboardNavigation(gps or GpsSpec(), seed, initial_state)
        self.gps_spec = self.navigation.gps_spec
        self.t_s = 0.0

    @property
    def position_valid(self) -> bool:
        return self.navigation.has_fix(self.t_s)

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
        return self.navigation.latest_fix(self.state)

    def estimate(self) -> NavEstimate:
        return self.navigation.estimate(self.state)

    def advance(self, command: FixedWingCommand, dt_s: float) -> None:
        old = self.state
        new = fixed_wing.step(old, command, self.wind.at(self.t_s), dt_s, self.params)
        self.state = new
        self.t_s += dt_s
        self.navigation.step(old, new, self.t_s, dt_s)
