"""A plane in the air flying a Setpoint: what a setpoint means to a fixed-wing in flight.

The one copy of this reading, shared by the SITL's plane airframe (sitl/autopilot/plane_airframe.py,
its FLY phase) and the ground station's in-process batch simulator (gcs/sim/plane.py), so that
both fly a setpoint the same way and the GCS needs nothing from sitl/. PX4's fixed-wing offboard
rules (ArduPlane's GUIDED), since a plane can neither hover nor stop:
- position + velocity (a "fly to": the commander's mission legs, RTL, reposition): a course
  straight at the point at the speed of the velocity, climbing or sinking to its altitude
  (`pursuit_setpoint`);
- attitude orders (Setpoint.is_attitude_order: pitch, heading = yaw_rad, airspeed; Zhu 2017's
  formation orders, sent as SET_ATTITUDE_TARGET + speed/heading commands, sitl/autopilot/
  attitude_orders.py): straight to the flight control as a FixedWingCommand with the pitch order
  (`attitude_command`); a NaN pitch holds the altitude where the pitch orders stopped, a NaN heading
  flies on with wings level, a NaN airspeed holds the airspeed;
- anything else goes to FixedWingGuidance as it is (vehicles/control/fixed_wing_guidance.py:
  position only -> loiter about it; velocity only -> course, climb and airspeed; nothing -> hold).
`cruise_setpoint` is "fly on": a course at an airspeed, altitude held (an airborne plane's start
in both, and the SITL's POSCTL / CRUISE mode).
The guidance flies within the plane's current envelope (`sim.params`) on the current loiter
circle, and is rebuilt when either changes. Take-off, landing, the land detector and the
autopilot parameters stay with the SITL's airframe.
"""

from __future__ import annotations

import dataclasses
import math

from vehicles.control.fixed_wing_guidance import DEFAULT_GUIDANCE, FixedWingGuidance
from vehicles.control.setpoint import Setpoint
from vehicles.fixed_wing import FixedWingCommand, FixedWingParams
from vehicles.simulated_plane import SimulatedPlane


class PlaneFlight:
    """FixedWingGuidance over one SimulatedPlane: `command(setpoint, dt_s)` each tick in flight.

    loiter_radius_m: the loiter radius parameter (NAV_LOITER_RAD / WP_LOITER_RAD);
    leg_loiter_radius_m: a loiter item's own radius (0: the parameter's); loiter_clockwise: the
    direction (PX4's default clockwise; a negative radius parameter turns it).
    """

    def __init__(self, sim: SimulatedPlane) -> None:
        self.sim = sim
        self.guidance = FixedWingGuidance(sim.params)
        self.loiter_radius_m = DEFAULT_GUIDANCE.loiter_radius_m
        self.leg_loiter_radius_m = 0.0
        self.loiter_clockwise = True
        self._guidance_key: tuple[float, bool] | None = None

    def guidance_for(self, params: FixedWingParams) -> None:
        """Rebuild the guidance when its airframe or loiter circle changed (cheap when not)."""
        radius = self.leg_loiter_radius_m or self.loiter_radius_m
        key = (radius, self.loiter_clockwise)
        if params is self.guidance.params and key == self._guidance_key:
            return
        self._guidance_key = key
        config = dataclasses.replace(
            DEFAULT_GUIDANCE, loiter_radius_m=radius, loiter_clockwise=self.loiter_clockwise
        )
        self.guidance = FixedWingGuidance(params, config)

    def command(self, sp: Setpoint, dt_s: float) -> FixedWingCommand:
        """The speed/heading/climb command that flies `sp` (in the plane's own NED frame) now."""
        sim = self.sim
        self.guidance_for(sim.params)
        attitude = sp.is_attitude_order()
        if attitude and math.isfinite(sp.pitch_rad):
            return attitude_command(sp, 0.0)  # the guidance has nothing to add
        est = sim.estimate()
        flown = _ALTITUDE_HOLD if attitude else pursuit_setpoint(sp, est.position_ned_m)
        command = self.guidance.update(
            est.position_ned_m, est.velocity_ned_mps, sim.state.heading_rad, sim.airspeed_mps, flown, dt_s
        )
        if attitude:
            return attitude_command(sp, command.climb_rate_mps)
        return command


_ALTITUDE_HOLD = Setpoint()  # the guidance holds the altitude where this began (and loiters)


def attitude_command(sp: Setpoint, hold_climb_mps: float) -> FixedWingCommand:
    """Attitude orders as the flight control's command: pitch, heading and airspeed as given
    (NaN: hold); without a pitch order the climb rate that holds the altitude."""
    return FixedWingCommand(sp.airspeed_mps, sp.yaw_rad, hold_climb_mps, pitch_rad=sp.pitch_rad)


def pursuit_setpoint(sp: Setpoint, position_ned_m) -> Setpoint:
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


def cruise_setpoint(course_rad: float, speed_mps: float, alt_m: float) -> Setpoint:
    """Straight and level: ground course `course_rad` at `speed_mps`, altitude hold at `alt_m`
    (up, in the plane's own frame)."""
    return Setpoint(
        position_ned_m=(math.nan, math.nan, -alt_m),
        velocity_ned_mps=(speed_mps * math.cos(course_rad), speed_mps * math.sin(course_rad), math.nan),
    )
