"""One simulated fixed-wing plane: plane model + environment + GPS + navigation filter.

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

Two plane models, chosen with `model=` (both take the same FixedWingCommand, so the guidance and
the autopilot above do not know which flies):
- LowOrderPlaneModel (default): vehicles/fixed_wing.py, Zhao 2012's first-order speed/heading
  plane with its limits (a pitch order becomes the climb rate of its flight path: pitch_as_climb).
- SixDofPlaneModel: the rigid-body Aerosonde of vehicles/fixed_wing_6dof.py flown by the NDI of
  vehicles/control/fixed_wing_ndi.py (Zhu 2017). The NDI runs at 100 Hz (every 4th 400 Hz physics
  step, controls held in between, like an autopilot's control loop over a faster plant): the
  rate loop's 20 rad/s bandwidth sees a 10 ms hold as 0.1 rad of phase, and it keeps one plane's
  model + control under the per-tick budget of benchmarks (benchmarks/bench_models.py).
  `params` is then the airframe's envelope as FixedWingParams (fixed_wing_airframe.performance_params).

`new_plane(model, ...)` builds either, on the ground at home (the low-order plane on its runway,
the Aerosonde on its launcher) or airborne: `airborne_alt_m` above home, straight and level at
the model's cruise airspeed on its heading (each model's `state_in_flight`). The one constructor
of the SITL's plane (sitl/autopilot/plane_airframe.py) and the batch simulator's
(gcs/sim/plane.py), so an airborne boot is the same in both.
"""

from __future__ import annotations

import functools
import math

from vehicles import fixed_wing, fixed_wing_6dof, fixed_wing_airframe
from vehicles.control.fixed_wing_ndi import DEFAULT_GAINS, FixedWingNdi, NdiGains
from vehicles.environment import GpsFix, GpsSpec, SteadyWind, WindModel
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams, FixedWingState
from vehicles.onboard_navigation import NavEstimate, OnboardNavigation
from vehicles.sensors import SensorSpec
from vehicles.simulated_quad import PHYSICS_RATE_HZ

__all__ = [
    "PHYSICS_RATE_HZ", "PLANE_AIRFRAMES", "PLANE_MODELS", "LowOrderPlaneModel", "NavEstimate",
    "SimulatedPlane", "SixDofPlaneModel", "new_plane", "plane_envelope",
]  # fmt: skip

PLANE_MODELS = ("low_order", "6dof")
PLANE_AIRFRAMES = {"low_order": "low_order", "6dof": "aerosonde"}  # the airframe each model flies


class LowOrderPlaneModel:
    """vehicles/fixed_wing.py: the command drives the point-mass model directly."""

    kind = "low_order"

    def step(self, state, command: FixedWingCommand, wind_ned_mps, dt_s: float, params: FixedWingParams):
        if math.isfinite(command.pitch_rad):
            command = pitch_as_climb(state, command)
        return fixed_wing.step(state, command, wind_ned_mps, dt_s, params)

    def throttle_fraction(self, state, params: FixedWingParams) -> float:
        return state.thrust_n / params.max_thrust_n


def pitch_as_climb(state: FixedWingState, command: FixedWingCommand) -> FixedWingCommand:
    """A pitch order on the low-order model, which has no pitch dynamics: the climb rate of the
    flight path it gives, V sin(theta_c - alpha), with the model's own angle of attack (its pitch
    is flight path + alpha, vehicles/fixed_wing.py)."""
    v = state.airspeed_mps
    gamma = math.asin(max(-1.0, min(1.0, state.climb_rate_mps / v))) if v > 1.0 else 0.0
    alpha = state.pitch_rad - gamma
    climb = v * math.sin(command.pitch_rad - alpha)
    return FixedWingCommand(
        command.airspeed_mps, command.heading_rad, climb, command.throttle_idle, command.on_ground_takeoff
    )


class SixDofPlaneModel:
    """The 6-DOF airframe and its NDI flight control: command -> NDI (every `control_every`
    physics steps) -> surfaces and throttle -> rigid body."""

    kind = "6dof"

    def __init__(
        self,
        airframe: fixed_wing_6dof.SixDofParams | None = None,
        gains: NdiGains = DEFAULT_GAINS,
        control_every: int = 4,
    ) -> None:
        if not (isinstance(control_every, int) and control_every >= 1):
            raise ValueError(f"control_every must be an int >= 1, got {control_every!r}")
        self.airframe = airframe or fixed_wing_6dof.DEFAULT_PARAMS
        self.ndi = FixedWingNdi(self.airframe, gains)
        self.control_every = control_every
        self.controls = fixed_wing_6dof.NEUTRAL
        self._tick = 0

    def step(self, state, command: FixedWingCommand, wind_ned_mps, dt_s: float, params: FixedWingParams):
        if self._tick == 0:
            self.controls = self.ndi.update(state, command, params, dt_s * self.control_every)
        self._tick = (self._tick + 1) % self.control_every
        return fixed_wing_6dof.step(state, self.controls, wind_ned_mps, dt_s, self.airframe)

    def throttle_fraction(self, state, params: FixedWingParams) -> float:
        return state.controls.throttle


class SimulatedPlane:
    def __init__(
        self,
        params: FixedWingParams,
        initial_state: FixedWingState | fixed_wing_6dof.SixDofState,
        wind: WindModel | None = None,
        gps: GpsSpec | None = None,
        seed: int = 0,
        model: LowOrderPlaneModel | SixDofPlaneModel | None = None,
        sensors: SensorSpec | None = None,
    ) -> None:
        self.params = params
        self.model = model or LowOrderPlaneModel()
        self.state = initial_state
        self.wind = wind or SteadyWind()
        self.navigation = OnboardNavigation(gps or GpsSpec(), seed, initial_state, sensors)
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
        """The throttle (what VFR_HUD shows): thrust over the maximum thrust on the low-order
        model, the throttle command on the 6-DOF."""
        return self.model.throttle_fraction(self.state, self.params)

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
        # The wind at the start of the step, told the height and airspeed (turbulence models scale with them).
        wind = self.wind.at(self.t_s, -old.position_ned_m[2], old.airspeed_mps)
        new = self.model.step(old, command, wind, dt_s, self.params)
        self.state = new
        self.t_s += dt_s
        self.navigation.step(old, new, self.t_s, dt_s)


@functools.lru_cache(maxsize=1)
def _aerosonde() -> fixed_wing_6dof.SixDofParams:
    """The 6-DOF airframe's data file, read once (vehicles/airframes/aerosonde.yaml)."""
    return fixed_wing_airframe.load_airframe()


def plane_envelope(model: str = "low_order") -> FixedWingParams:
    """The flight envelope (airspeeds, bank, climb; FixedWingParams) of a plane model, as its
    guidance flies it: the low-order trainer's defaults, or the Aerosonde's performance."""
    if model == "low_order":
        return FixedWingParams()
    if model == "6dof":
        return fixed_wing_airframe.performance_params(_aerosonde())
    raise ValueError(f"unknown plane model {model!r}: one of {', '.join(PLANE_MODELS)}")


def new_plane(
    model: str,
    heading_rad: float,
    wind: WindModel,
    gps: GpsSpec,
    seed: int,
    sensors: SensorSpec | None = None,
    airborne_alt_m: float | None = None,
    wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> SimulatedPlane:
    """A plane of `model` (one of PLANE_MODELS) at home, pointing along `heading_rad`: at rest on
    the ground (None) or `airborne_alt_m` above home in straight and level flight at its cruise
    airspeed, its ground velocity that plus the steady `wind_ned_mps`."""
    if airborne_alt_m is not None and not (math.isfinite(airborne_alt_m) and airborne_alt_m > 0):
        raise ValueError(f"an airborne plane needs a finite altitude above home > 0, got {airborne_alt_m!r}")
    if model == "low_order":
        params = FixedWingParams()
        state: FixedWingState | fixed_wing_6dof.SixDofState
        if airborne_alt_m is None:
            state = fixed_wing.state_on_ground((0.0, 0.0, 0.0), heading_rad)
        else:
            state = fixed_wing.state_in_flight(
                (0.0, 0.0, -airborne_alt_m), heading_rad, params.cruise_airspeed_mps, params, wind_ned_mps
            )
        return SimulatedPlane(params, state, wind, gps, seed, sensors=sensors)
    if model == "6dof":
        airframe = _aerosonde()
        perf = fixed_wing_airframe.performance_params(airframe)
        if airborne_alt_m is None:
            state = fixed_wing_6dof.state_on_launcher((0.0, 0.0, 0.0), heading_rad, airframe)
        else:
            state = fixed_wing_6dof.state_in_flight(
                (0.0, 0.0, -airborne_alt_m), heading_rad, perf.cruise_airspeed_mps, airframe, wind_ned_mps
            )
        return SimulatedPlane(perf, state, wind, gps, seed, model=SixDofPlaneModel(airframe), sensors=sensors)
    raise ValueError(f"unknown plane model {model!r}: one of {', '.join(PLANE_MODELS)}")
