"""The fixed-wing vehicle of the in-process batch simulator (gcs/sim/batch.py, `type: plane`).

`SimPlaneVehicle` (a gcs.sim.vehicle.SimVehicle, like the quad) is made of the pieces the plane
SITL flies (sitl/vehicle_process.py -> sitl/autopilot/plane_airframe.py): a SimulatedPlane
(vehicles/simulated_plane.py: the low-order plane of vehicles/fixed_wing.py, Zhao 2012's
first-order speed/heading autopilot, with the mission's wind, GPS and sensors) flown by
vehicles/plane_flight.py's PlaneFlight, which turns the setpoint into a FixedWingCommand through
FixedWingGuidance (vehicles/control/fixed_wing_guidance.py) exactly as the SITL's airframe does
in its FLY phase (the same code): a velocity-only setpoint is a ground course atan2(v_e, v_n) at
airspeed |v| (through the wind triangle), with climb = -v_d; a finite down position is an
altitude hold. Nothing of that logic is repeated here.

Start (project choice, the brief of issue 5): a plane cannot hover through the batch
simulator's take-off warm-up, so it starts AIRBORNE at the mission's take-off altitude above its
spawn point (vehicles.fixed_wing.state_in_flight: straight and level, thrust = drag) at the
cruise airspeed (FixedWingParams.cruise_airspeed_mps, PX4 FW_AIRSPD_TRIM 15 m/s) on its spawn
heading, as if the take-off had already been flown. Until the planner speaks its setpoint is
"fly on": its spawn course at cruise airspeed, holding that altitude (not a loiter: planes that
circle separate centres during the warm-up would break, or cross, the formation they start in).
The navigation (vehicles/onboard_navigation.py) boots in the air: its barometer reads altitude
above the boot point, which the filter converts back with the same boot height, so an airborne
boot is consistent (checked with GPS + typical sensor noise and wind: tests/test_pair_mpc.py).
Same seeds as the SITL processes (mission.seed * 1000 + index + 1). The low-order model only (the
6-DOF Aerosonde launches from a cradle and cruises at 39 m/s; the schema offers no choice yet).
"""

from __future__ import annotations

import math

import numpy as np

from gcs.mission.vehicle_config import gps_spec, gusts, sensor_spec
from gcs.sim.vehicle import SimVehicle
from vehicles.control.setpoint import Setpoint
from vehicles.environment import build_wind
from vehicles.fixed_wing import FixedWingParams, state_in_flight
from vehicles.plane_flight import PlaneFlight
from vehicles.simulated_plane import SimulatedPlane


def cruise_setpoint(heading_rad: float, speed_mps: float, alt_m: float) -> Setpoint:
    """Straight and level: course `heading_rad` at `speed_mps`, altitude hold at `alt_m` (up)."""
    return Setpoint(
        position_ned_m=(math.nan, math.nan, -alt_m),
        velocity_ned_mps=(speed_mps * math.cos(heading_rad), speed_mps * math.sin(heading_rad), math.nan),
    )


class SimPlaneVehicle(SimVehicle):
    """One plane of a batch simulation: setpoints in its own local NED frame (home = spawn).

    `vehicle` and `mission` need only the attributes used here (tests pass SimpleNamespaces):
    vehicle.id, spawn_ned_m, spawn_yaw_rad; mission.seed, takeoff_alt_m, environment.
    """

    def __init__(self, vehicle, mission, index: int, params: FixedWingParams | None = None) -> None:
        self.id = vehicle.id
        self.home_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)
        params = params or FixedWingParams()
        heading = float(vehicle.spawn_yaw_rad)
        alt = float(mission.takeoff_alt_m)
        if not (math.isfinite(heading) and math.isfinite(alt) and alt > 0):
            raise ValueError(f"{self.id}: spawn heading and take-off altitude must be finite, altitude > 0")
        env = mission.environment
        seed = mission.seed * 1000 + index + 1  # the same seeds the SITL processes use
        wind = build_wind(env.wind_ned_mps, env.turbulence, gusts(mission), seed)
        steady = tuple(float(w) for w in env.wind_ned_mps)
        state = state_in_flight((0.0, 0.0, -alt), heading, params.cruise_airspeed_mps, params, steady)
        gps, sensors = gps_spec(mission), sensor_spec(mission)
        self.plane = SimulatedPlane(params, state, wind, gps, seed, sensors=sensors)
        self.sim = self.plane
        self.flight = PlaneFlight(self.plane)
        self.flight.guidance.reset()
        self.setpoint = cruise_setpoint(heading, params.cruise_airspeed_mps, alt)

    def tick(self, dt_s: float) -> None:
        # What the SITL's airframe does in its FLY phase, armed (offboard / guided).
        self.plane.advance(self.flight.command(self.setpoint, dt_s), dt_s)
