"""One simulated quadcopter: rigid body + environment + GPS + navigation filter.

Joins the pure pieces into the object both the SITL process and the in-process batch simulator
step at the physics rate. It knows nothing of modes, MAVLink or sockets.
"""

from __future__ import annotations

import math

from vehicles import quadcopter
from vehicles.control.pid import ControlOutput
from vehicles.environment import GpsFix, GpsSpec, SteadyWind, WindModel
from vehicles.onboard_navigation import NavEstimate, OnboardNavigation
from vehicles.quadcopter import QuadParams, QuadState
from vehicles.sensors import SensorSpec

PHYSICS_RATE_HZ = 400.0
__all__ = ["PHYSICS_RATE_HZ", "NavEstimate", "SimulatedQuad"]


class ControlReport:
    """What the controller did since each telemetry report: the saturated axes (OR of
    ControlOutput.saturated_axes) and the mean pseudo-control hedge, for a GCS planner. Each is
    taken (and restarted) by its own message."""

    __slots__ = ("_saturated_axes", "_hedge_sum", "_count")

    def __init__(self) -> None:
        self._saturated_axes = 0
        self._hedge_sum = [0.0, 0.0, 0.0]
        self._count = 0

    def add(self, out) -> None:
        self._count += 1
        if out.saturated_axes:
            self._saturated_axes |= out.saturated_axes
        h = out.hedge_radps2
        if h[0] or h[1] or h[2]:
            s = self._hedge_sum
            s[0] += h[0]
            s[1] += h[1]
            s[2] += h[2]

    def take_saturated_axes(self) -> int:
        bits, self._saturated_axes = self._saturated_axes, 0
        return bits

    def take_mean_hedge_radps2(self) -> tuple[float, float, float]:
        n = max(self._count, 1)
        s = self._hedge_sum
        mean = (s[0] / n, s[1] / n, s[2] / n)
        self._hedge_sum = [0.0, 0.0, 0.0]
        self._count = 0
        return mean


class SimulatedQuad:
    def __init__(
        self,
        params: QuadParams,
        initial_state: QuadState,
        wind: WindModel | None = None,
        gps: GpsSpec | None = None,
        seed: int = 0,
        sensors: SensorSpec | None = None,
    ) -> None:
        self.params = params
        self.state = initial_state
        self.wind = wind or SteadyWind()
        self.navigation = OnboardNavigation(gps or GpsSpec(), seed, initial_state, sensors)
        self.gps_spec = self.navigation.gps_spec
        self.t_s = 0.0
        self.supply_voltage_ratio = 1.0  # battery voltage / full charge (see quadcopter.step)
        self.last_control: ControlOutput | None = None
        self.control_report = ControlReport()
        self._control_phase_s = 0.0

    @property
    def wind(self) -> WindModel:
        return self._wind

    @wind.setter
    def wind(self, model: WindModel) -> None:
        self._wind = model
        # A steady wind is constant: no need to ask it each step.
        self._steady_wind = isinstance(model, SteadyWind)
        # The air's velocity over the last step.
        self._wind_ned_mps = model.velocity_ned_mps if isinstance(model, SteadyWind) else (0.0, 0.0, 0.0)

    @property
    def wind_ned_mps(self) -> tuple[float, float, float]:
        """The air's velocity the body felt over the last step (steady + turbulence + gusts)."""
        return self._wind_ned_mps

    @property
    def position_valid(self) -> bool:
        return self.navigation.has_fix(self.t_s)

    def latest_gps_fix(self) -> GpsFix:
        return self.navigation.latest_fix(self.state)

    def estimate(self) -> NavEstimate:
        return self.navigation.estimate(self.state)

    def fly(self, controller, sp, dt_s: float):
        """Advance dt_s with `controller` closing the loop at its own inner-loop rate.

        A controller's `inner_rate_hz` need not divide the physics rate: the thesis runs its
        attitude loop at 1 kHz over a 400 Hz physics tick. The step is split at the controller's
        sample instants, so the controller is called every 1 / inner_rate_hz exactly, on the
        estimate at that instant, and the rotor commands are held in between (zero-order hold).
        Returns the last ControlOutput (None before the first call).
        """
        period = 1.0 / controller.inner_rate_hz
        if self._control_phase_s == 0.0 and abs(period - dt_s) < 1e-12:
            # The controller runs at the physics rate (pid): one call, one step.
            est = self.estimate()
            out = controller.update(
                est.position_ned_m, est.velocity_ned_mps, est.attitude_q, est.body_rates_radps, sp, period
            )
            self.last_control = out
            self.control_report.add(out)
            self.advance(out.rotor_cmd_rpm, dt_s)
            return out
        remaining = dt_s
        while remaining > 1e-12:
            if self._control_phase_s <= 1e-12:
                est = self.estimate()
                out = controller.update(
                    est.position_ned_m, est.velocity_ned_mps, est.attitude_q, est.body_rates_radps, sp, period
                )
                self.last_control = out
                self.control_report.add(out)
            h = min(remaining, period - self._control_phase_s)
            last = self.last_control
            assert last is not None  # the first pass through the loop called the controller
            self.advance(last.rotor_cmd_rpm, h)
            self._control_phase_s += h
            if self._control_phase_s >= period - 1e-12:
                self._control_phase_s = 0.0
            remaining -= h
        return self.last_control

    def restart_control(self) -> None:
        """The next `fly` calls the controller at once (after arming, or a controller change)."""
        self._control_phase_s = 0.0

    def advance(self, rotor_cmd_rpm, dt_s: float) -> None:
        old = self.state
        if self._steady_wind:
            wind = self._wind_ned_mps
        else:
            # Turbulence depends on height and airspeed (Dryden scale lengths, advection speed).
            v, w = old.velocity_ned_mps, self._wind_ned_mps
            air = math.sqrt((v[0] - w[0]) ** 2 + (v[1] - w[1]) ** 2 + (v[2] - w[2]) ** 2)
            wind = self._wind_ned_mps = self._wind.at(self.t_s, -old.position_ned_m[2], air)
        new = quadcopter.step(old, rotor_cmd_rpm, wind, dt_s, self.params, self.supply_voltage_ratio)
        self.state = new
        self.t_s += dt_s
        self.navigation.step(old, new, self.t_s, dt_s)
