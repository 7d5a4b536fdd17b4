"""One simulated quadcopter: rigid body + environment + GPS + navigation filter.

Joins the pure pieces into the object both the SITL process and the in-process batch simulator
step at the physics rate. It knows nothing of modes, MAVLink or sockets.
"""

from __future__ import annotations

from vehicles import quadcopter
from vehicles.environment import GpsFix, GpsSpec, SteadyWind
from vehicles.onboard_navigation import NavEstimate, OnboardNavigation
from vehicles.quadcopter import QuadParams, QuadState

PHYSICS_RATE_HZ = 400.0
__all__ = ["PHYSICS_RATE_HZ", "NavEstimate", "SimulatedQuad"]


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
        self.navigation = OnboardNavigation(gps or GpsSpec(), seed, initial_state)
        self.gps_spec = self.navigation.gps_spec
        self.t_s = 0.0

    @property
    def position_valid(self) -> bool:
        return self.navigation.has_fix(self.t_s)

    def latest_gps_fix(self) -> GpsFix:
        return self.navigation.latest_fix(self.state)

    def estimate(self) -> NavEstimate:
        return self.navigation.estimate(self.state)

    def advance(self, rotor_cmd_rpm, dt_s: float) -> None:
        old = self.state
        new = quadcopter.step(old, rotor_cmd_rpm, self.wind.at(self.t_s), dt_s, self.params)
        self.state = new
        self.t_s += dt_s
        self.navigation.step(old, new, self.t_s, dt_s)
