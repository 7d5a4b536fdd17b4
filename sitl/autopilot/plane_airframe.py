"""A fixed-wing vehicle for the commander: SimulatedPlane + FixedWingGuidance + land detector.

How the commander's setpoints read on a plane (PX4's fixed-wing offboard rules, ArduPlane's
GUIDED), since a plane can neither hover nor stop (the FLY phase's reading is
vehicles/plane_flight.py, shared with the GCS's batch simulator):
- position only (HOLD, loiter items, a client's position setpoint): loiter around the point at
  the loiter radius (NAV_LOITER_RAD / WP_LOITER_RAD; a loiter item's param3 overrides it);
- position + velocity (the commander's "fly to" legs: missions, RTL, reposition): fly straight
  at the point at the speed of the velocity, climbing or sinking to its altitude;
- velocity only (a client's velocity setpoint): course, climb and airspeed;
- TAKEOFF phase: ground roll on the heading the plane stands at, climb-out to the altitude;
- POSCTL (PX4's fixed-wing position mode; ArduPlane's CRUISE), no sticks: straight on at the
  cruise airspeed on the course it had, holding its altitude (`course_hold`); a plane booted in
  the air (`python -m sitl --airborne ALT_M`) starts so, armed, on its boot heading;
- LAND phase: glide slope to the touchdown point along the heading at the start of the landing
  (a plane not lined up first loiters down onto the final), flare, roll-out.
Two plane models (`PlaneAirframe.create(..., model=...)`, `plane_model` says which):
- "low_order" (default): Zhao 2012 ch. 3's speed/heading point mass (vehicles/fixed_wing.py), a
  2 kg trainer at PX4's default airspeeds, taking off from a runway;
- "6dof": the rigid-body Aerosonde (vehicles/fixed_wing_6dof.py, data in
  vehicles/airframes/aerosonde.yaml) flown by NDI (vehicles/control/fixed_wing_ndi.py, Zhu 2017):
  cruise 39 m/s, top speed 47 m/s; it is launched from a car-top cradle in the TAKEOFF phase
  (released at 25 m/s, then the same climb-out) and belly-lands in the LAND phase (the same
  glide slope and flare, then a skid to rest).
The guidance is the same for both; it flies within `sim.params`, the model's envelope.

Envelope parameters on the 6-DOF (FW_AIRSPD_*, FW_R_LIM, FW_T_CLMB_MAX/SINK_MAX and the ArduPlane
equivalents): their defaults are for the 15 m/s trainer (and their ranges stop at 40 m/s), so on
the Aerosonde they can only narrow what the airframe flies: an airspeed parameter is used when it
lies inside the airframe's [min, max] airspeed (a value outside, such as the default 15 m/s
cruise, gives way to the airframe's figure), and the bank, climb and sink limits are the smaller
of the parameter and the airframe's.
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
from vehicles.environment import GpsSpec, WindModel
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams, propulsion_power_w
from vehicles.plane_flight import PlaneFlight, cruise_setpoint
from vehicles.sensors import SensorSpec
from vehicles.simulated_plane import PLANE_MODELS, SimulatedPlane, new_plane

STOPPED_MPS = 1.0  # ground speed under which a plane on the ground counts as landed
IDLE = FixedWingCommand(airspeed_mps=0.0, throttle_idle=True)
__all__ = ["PLANE_MODELS", "PlaneAirframe"]


class PlaneAirframe:
    vehicle = "plane"
    mav_type = MAV_TYPE_FIXED_WING
    # Battery voltage / full charge, set by the commander every tick as for a multicopter. Not
    # used: neither plane model's thrust depends on the pack voltage (the quad's does).
    supply_voltage_ratio = 1.0

    def __init__(self, sim: SimulatedPlane) -> None:
        self.sim = sim
        self.base_params = sim.params
        self.flight = PlaneFlight(sim)  # the FLY phase: setpoint -> guidance -> command
        self.landed = True
        self._runway_heading_rad = math.nan
        self._approach_heading_rad = math.nan
        self._phase = Phase.IDLE

    @property
    def guidance(self) -> FixedWingGuidance:
        return self.flight.guidance

    @property
    def leg_loiter_radius_m(self) -> float:
        """A loiter item's own radius (0: the parameter's); the commander sets it per leg."""
        return self.flight.leg_loiter_radius_m

    @leg_loiter_radius_m.setter
    def leg_loiter_radius_m(self, radius_m: float) -> None:
        self.flight.leg_loiter_radius_m = radius_m

    @property
    def plane_model(self) -> str:
        return self.sim.model.kind

    @classmethod
    def create(
        cls,
        heading_rad: float,
        wind: WindModel,
        gps: GpsSpec,
        seed: int,
        model: str = "low_order",
        sensors: SensorSpec | None = None,
        airborne_alt_m: float | None = None,
        wind_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> PlaneAirframe:
        """A plane at home pointing along `heading_rad`; `model` is one of PLANE_MODELS. At rest
        on the ground, or (`airborne_alt_m`) that high above home, straight and level at the
        model's cruise airspeed (vehicles.simulated_plane.new_plane, as the batch simulator's)."""
        sim = new_plane(model, heading_rad, wind, gps, seed, sensors, airborne_alt_m, wind_ned_mps)
        airframe = cls(sim)
        airframe.landed = airborne_alt_m is None
        return airframe

    def apply(self, settings: AutopilotSettings) -> None:
        ps = settings.plane
        if ps is None:
            return
        base = self.base_params
        if self.plane_model == "low_order":
            lo = max(ps.airspeed_min_mps, base.stall_airspeed_mps * 1.1)
            params = dataclasses.replace(
                base,
                min_airspeed_mps=lo,
                cruise_airspeed_mps=min(max(ps.airspeed_cruise_mps, lo), ps.airspeed_max_mps),
                max_airspeed_mps=max(ps.airspeed_max_mps, lo),
                max_bank_rad=ps.bank_max_rad,
                max_climb_mps=ps.climb_max_mps,
                max_sink_mps=ps.sink_max_mps,
            )
        else:
            params = _narrowed_envelope(base, ps)
        self.sim.params = params
        self.flight.loiter_radius_m = abs(ps.loiter_radius_m) or DEFAULT_GUIDANCE.loiter_radius_m
        self.flight.loiter_clockwise = ps.loiter_radius_m >= 0
        self.flight.guidance_for(params)

    def course_hold(self, course_rad: float | None = None) -> Setpoint:
        """POSCTL (PX4's fixed-wing position mode, ArduPlane's CRUISE) without sticks: straight
        on, at the cruise airspeed the plane flies (its envelope's trim), holding the altitude it
        has now; the course is `course_rad`, or the ground track it flies now."""
        est = self.sim.estimate()
        if course_rad is None:
            vn, ve, _ = est.velocity_ned_mps
            course_rad = math.atan2(ve, vn) if math.hypot(vn, ve) > 1.0 else self.sim.state.heading_rad
        return cruise_setpoint(course_rad, self.sim.params.cruise_airspeed_mps, -est.position_ned_m[2])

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
        """What the propulsion takes from the battery (the battery adds the avionics). The
        Aerosonde's engine burns fuel (not modelled): its battery feeds the avionics only."""
        if self.plane_model == "6dof":
            return 0.0
        return propulsion_power_w(self.sim.state, self.sim.params)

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
            command = self.flight.command(sp, dt_s)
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


def _narrowed_envelope(base: FixedWingParams, ps) -> FixedWingParams:
    """The 6-DOF airframe's envelope, narrowed by the parameters it can fly (module docstring)."""
    lo, hi = base.min_airspeed_mps, base.max_airspeed_mps
    v_min = ps.airspeed_min_mps if lo <= ps.airspeed_min_mps < hi else lo
    v_max = ps.airspeed_max_mps if v_min < ps.airspeed_max_mps <= hi else hi
    cruise = ps.airspeed_cruise_mps
    if not v_min <= cruise <= v_max:
        cruise = min(max(base.cruise_airspeed_mps, v_min), v_max)
    return dataclasses.replace(
        base,
        min_airspeed_mps=v_min,
        cruise_airspeed_mps=cruise,
        max_airspeed_mps=v_max,
        max_bank_rad=min(ps.bank_max_rad, base.max_bank_rad),
        max_climb_mps=min(ps.climb_max_mps, base.max_climb_mps),
        max_sink_mps=min(ps.sink_max_mps, base.max_sink_mps),
    )
