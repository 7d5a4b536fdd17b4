"""The fixed-wing vehicle of the in-process batch simulator (gcs/sim/batch.py, `type: plane`).

`SimPlaneVehicle` (a gcs.sim.vehicle.SimVehicle, like the quad) is made of the pieces the plane
SITL flies (sitl/vehicle_process.py -> sitl/autopilot/plane_airframe.py): a SimulatedPlane of the
vehicle's `plane_model` (vehicles/simulated_plane.py, built by the same `new_plane` as the
SITL's: `low_order`, the plane of vehicles/fixed_wing.py, Zhao 2012's first-order speed/heading
autopilot; `6dof`, the rigid-body Aerosonde of vehicles/fixed_wing_6dof.py under its NDI), with
the mission's wind, GPS and sensors, flown by vehicles/plane_flight.py's PlaneFlight, which turns
the setpoint into a FixedWingCommand through FixedWingGuidance
(vehicles/control/fixed_wing_guidance.py) exactly as the SITL's airframe does in its FLY phase
(the same code): a velocity-only setpoint is a ground course atan2(v_e, v_n) at airspeed |v|
(through the wind triangle), with climb = -v_d; a finite down position is an altitude hold.
Nothing of that logic is repeated here.

Start (`plane_start: airborne`, the mission default; project choice, the brief of issue 5): a
plane cannot hover through a take-off warm-up, so it starts AIRBORNE at the mission's take-off
altitude above its spawn point (the model's state_in_flight: straight and level, trimmed) at its
model's cruise airspeed (low_order: FixedWingParams.cruise_airspeed_mps, PX4 FW_AIRSPD_TRIM 15
m/s; 6dof: the Aerosonde's 39 m/s) on its spawn heading, as if the take-off had already been
flown. Until the planner speaks its setpoint is "fly on" (vehicles.plane_flight.cruise_setpoint):
its spawn course at cruise airspeed, holding that altitude (not a loiter: planes that circle
separate centres during the warm-up would break, or cross, the formation they start in). Over
MAVLink the plane SITL boots the same way (`python -m sitl --airborne ALT_M`: armed, in POSCTL /
ArduPlane CRUISE, which flies exactly this setpoint). The navigation
(vehicles/onboard_navigation.py) boots in the air: its barometer reads altitude above the boot
point, which the filter converts back with the same boot height, so an airborne boot is
consistent (checked with GPS + typical sensor noise and wind: tests/test_pair_mpc.py). Same seeds
as the SITL processes (mission.seed * 1000 + index + 1). `plane_start: runway` (a take-off from
the ground over MAVLink) has no batch counterpart: gcs/sim/batch.py refuses it.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.mission.vehicle_config import gps_spec, gusts, sensor_spec
from gcs.sim.vehicle import SimVehicle
from vehicles.environment import build_wind
from vehicles.plane_flight import PlaneFlight, cruise_setpoint
from vehicles.simulated_plane import new_plane

__all__ = ["SimPlaneVehicle", "cruise_setpoint"]


class SimPlaneVehicle(SimVehicle):
    """One plane of a batch simulation: setpoints in its own local NED frame (home = spawn).

    `vehicle` and `mission` need only the attributes used here (tests pass SimpleNamespaces):
    vehicle.id, spawn_ned_m, spawn_yaw_rad (and plane_model, default low_order); mission.seed,
    takeoff_alt_m, environment.
    """

    def __init__(self, vehicle, mission, index: int) -> None:
        self.id = vehicle.id
        self.home_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)
        model = getattr(vehicle, "plane_model", None) or "low_order"
        heading = float(vehicle.spawn_yaw_rad)
        alt = float(mission.takeoff_alt_m)
        if not (math.isfinite(heading) and math.isfinite(alt) and alt > 0):
            raise ValueError(f"{self.id}: spawn heading and take-off altitude must be finite, altitude > 0")
        env = mission.environment
        seed = mission.seed * 1000 + index + 1  # the same seeds the SITL processes use
        wind = build_wind(env.wind_ned_mps, env.turbulence, gusts(mission), seed)
        wn, we, wd = (float(w) for w in env.wind_ned_mps)
        steady = (wn, we, wd)
        gps, sensors = gps_spec(mission), sensor_spec(mission)
        self.plane = new_plane(
            model, heading, wind, gps, seed, sensors, airborne_alt_m=alt, wind_ned_mps=steady
        )
        self.sim = self.plane
        self.flight = PlaneFlight(self.plane)
        self.flight.guidance.reset()
        self.setpoint = cruise_setpoint(heading, self.plane.params.cruise_airspeed_mps, alt)

    def tick(self, dt_s: float) -> None:
        # What the SITL's airframe does in its FLY phase, armed (offboard / guided).
        self.plane.advance(self.flight.command(self.setpoint, dt_s), dt_s)
