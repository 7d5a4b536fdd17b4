"""A fixed-wing vehicle for the commander: SimulatedPlane + FixedWingGuidance + land detector.

How the commander's setpoints read on a plane (PX4's fixed-wing offboard rules, ArduPlane's
GUIDED), since a plane can neither hover nor stop:
- position only (HOLD, loiter items, a client's position setpoint): loiter around the point at
  the loiter radius (NAV_LOITER_RAD / WP_LOITER_RAD; a loiter item's param3 overrides it);
- position + velocity (the commander's "fly to" legs: missions, RTL, reposition): fly straight
  at the point at the speed of the velocity, climbing or sinking to its altitude;
- velocity only (a client's velocity setpoint): course, climb and airspeed;
- TAKEOFF phase: ground roll on the heading the plane stands at, climb-out to the altitude;
- LAND phase: glide slope to the touchdown point along the heading at the start of the landing
  (a plane not lined up first loiters down onto the final), flare, roll-out.
The model is the low-order one of Zhao 2012 ch. 3 (vehicles/fixed_wing.py); the full 6-DOF
plane is a separate piece of work.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

from mavproto.modes import MAV_TYPE_FIXED_WING
from sitl.autopilot.airframes import Phase
from sitl.autopilot.settings import AutopilotSettings
from vehicles.control.fixed_wing_guidance import (
    DEFAULT_GUIDANCE,
    FixedWingGuidance,
    landing_command,
    takeoff_command,
)
from vehicles.control.setpoint import Setpoint
from vehicles.environment import GpsSpec, SteadyWind
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams, propulsion_power_w, state_on_ground
from vehicles.simulated_plane import SimulatedPlane

STOPPED_MPS = 1.0  # ground speed under which a plane on the ground counts as landed
IDLE = FixedWingCommand(airspeed_mps=0.0, throttle_idle=True)


class PlaneAirframe:
    vehicle = "plane"
    mav_type = MAV_TYPE_FIXED_WING

    def __init__(self, sim: SimulatedPlane) -> None:
        self.sim = sim
        self.base_params = sim.params
        self.guidance = FixedWingGuidance(sim.params)
        self.landed = True
        self.loiter_radius_m = DEFAULT_GUIDANCE.loiter_radius_m
        self.leg_loiter_radius_m = 0.0  # a loiter item's own radius (0: the parameter's)
        self._runway_heading_rad = math.nan
        self._approach_heading_rad = math.nan
        self._phase = Phase.IDLE
        self._clockwise = True
        self._guidance_key = None

    @classmethod
    def create(cls, heading_rad: float, wind: SteadyWind, gps: GpsSpec, seed: int) -> PlaneAirframe:
        params = FixedWingParams()
        return cls(SimulatedPlane(params, state_on_ground((0.0, 0.0, 0.0), heading_rad), wind, gps, seed))

    def apply(self, settings: AutopilotSettings) -> None:
        ps = settings.plane
        if ps is None:
            return
        lo = max(ps.airspeed_min_mps, self.base_params.stall_airspeed_mps * 1.1)
        params = dataclasses.replace(
            self.base_params,
            min_airspeed_mps=lo,
            cruise_airspeed_mps=min(max(ps.airspeed_cruise_mps, lo), ps.airspeed_max_mps),
            max_airspeed_mps=max(ps.airspeed_max_mps, lo),
            max_bank_rad=ps.bank_max_rad,
            max_climb_mps=ps.climb_max_mps,
            max_sink_mps=ps.sink_max_mps,
        )
        self.sim.params = params
        self.loiter_radius_m = abs(ps.loiter_radius_m) or DEFAULT_GUIDANCE.loiter_radius_m
        self._clockwise = ps.loiter_radius_m >= 0
        self._guidance_for(params)

    def _guidance_for(self, params: FixedWingParams) -> None:
        """Rebuild the guidance when its airframe or loiter circle changed (cheap when not)."""
        radius = self.leg_loiter_radius_m or self.loiter_radius_m
        key = (radius, self._clockwise)
        if params is self.guidance.params and key == self._guidance_key:
            return
        self._guidance_key = key
        config = dataclasses.replace(
            DEFAULT_GUIDANCE, loiter_radius_m=radius, loiter_clockwise=self._clockwise
        )
        self.guidance = FixedWingGuidance(params, config)

    def reset(self, yaw_rad: float) -> None:
        self.guidance.reset()

    def hold_yaw(self, yaw_rad: float) -> None:
        pass  # a plane's heading follows its path

    @property
    def airspeed_mps(self) -> float:
        return self.sim.airspeed_mps

    @property
    def throttle_fraction(self) -> float:
        return self.sim.throttle_fraction

    def electrical_power_w(self) -> float:
        return propulsion_power_w(self.sim.state, self.sim.params)  # the battery adds the avionics

    def _estimated_state(self):
        s = self.sim.state
        est = self.sim.estimate()
        return SimpleNamespace(
            position_ned_m=est.position_ned_m, heading_rad=s.heading_rad, on_ground=s.on_ground
        )

    def step(self, sp: Setpoint | None, phase: Phase, armed: bool, dt_s: float) -> None:
        sim = self.sim
        if phase is not Phase.TAKEOFF:
            self._runway_heading_rad = math.nan
        if phase is not Phase.LAND:
            self._approach_heading_rad = math.nan
        if sp is None or not armed:
            command = IDLE
        elif phase is Phase.TAKEOFF:
            if math.isnan(self._runway_heading_rad):
                self._runway_heading_rad = sim.state.heading_rad
            climb_out_alt = -sp.position_ned_m[2]
            command = takeoff_command(
                self._estimated_state(), climb_out_alt, self._runway_heading_rad, sim.params
            )
        elif phase is Phase.LAND:
            if math.isnan(self._approach_heading_rad):
                self._approach_heading_rad = sim.state.heading_rad
            n, e, _ = sp.position_ned_m
            touchdown = (n, e, 0.0)
            command = landing_command(
                self._estimated_state(), touchdown, self._approach_heading_rad, sim.params
            )
        else:
            self._guidance_for(sim.params)
            est = sim.estimate()
            command = self.guidance.update(
                est.position_ned_m,
                est.velocity_ned_mps,
                sim.state.heading_rad,
                sim.airspeed_mps,
                _pursuit(sp, est.position_ned_m),
                dt_s,
            )
        sim.advance(command, dt_s)

    def update_landed(self, armed: bool, controlling: bool, dt_s: float) -> str:
        s = self.sim.state
        if self.landed:
            if not s.on_ground:
                self.landed = False
                return "liftoff"
            return ""
        if s.on_ground and self.sim.groundspeed_mps < STOPPED_MPS:
            self.landed = True
            return "touchdown"
        return ""


def _pursuit(sp: Setpoint, position_ned_m) -> Setpoint:
    """A fly-to setpoint (position + velocity) becomes a course straight at the point."""
    px, py, pz = sp.position_ned_m
    vx, vy, _ = sp.velocity_ned_mps
    if not (math.isfinite(px) and math.isfinite(vx) and math.isfinite(vy)):
        return sp
    speed = math.hypot(vx, vy)
    dn, de = px - position_ned_m[0], py - position_ned_m[1]
    dist = math.hypot(dn, de)
    if dist < 1e-6 or speed < 0.5:
        return Setpoint(position_ned_m=sp.position_ned_m)
    return Setpoint(
        position_ned_m=(math.nan, math.nan, pz),
        velocity_ned_mps=(speed * dn / dist, speed * de / dist, math.nan),
    )
