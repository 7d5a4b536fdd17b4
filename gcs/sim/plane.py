"""The fixed-wing vehicle of the in-process batch simulator (gcs/batch_sim.py, `type: plane`).

`SimPlaneVehicle` has the interface of batch_sim's `_SimVehicle` (id, offset_ned_m, setpoint;
tick(dt_s), observation(), truth()) and is made of the pieces the plane SITL flies
(sitl/vehicle_process.py -> sitl/autopilot/plane_airframe.py): a SimulatedPlane
(vehicles/simulated_plane.py: the low-order plane of vehicles/fixed_wing.py, Zhao 2012's
first-order speed/heading autopilot, with the mission's wind, GPS and sensors) inside a
PlaneAirframe, whose `step` turns the setpoint into a FixedWingCommand through
FixedWingGuidance (vehicles/control/fixed_wing_guidance.py) exactly as the SITL does in its FLY
phase: a velocity-only setpoint is a ground course atan2(v_e, v_n) at airspeed |v| (through the
wind triangle), with climb = -v_d; a finite down position is an altitude hold. Nothing of that
logic is repeated here.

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
from gcs.planners.base import VehicleObservation
from sitl.autopilot.airframes import Phase
from sitl.autopilot.plane_airframe import PlaneAirframe
from vehicles.control.setpoint import Setpoint
from vehicles.environment import build_wind
from vehicles.fixed_wing import FixedWingParams, state_in_flight
from vehicles.frames import euler_from_quat
from vehicles.simulated_plane import SimulatedPlane


def cruise_setpoint(heading_rad: float, speed_mps: float, alt_m: float) -> Setpoint:
    """Straight and level: course `heading_rad` at `speed_mps`, altitude hold at `alt_m` (up)."""
    return Setpoint(
        position_ned_m=(math.nan, math.nan, -alt_m),
        velocity_ned_mps=(speed_mps * math.cos(heading_rad), speed_mps * math.sin(heading_rad), math.nan),
    )


class SimPlaneVehicle:
    """One plane of a batch simulation: setpoints in its own local NED frame (home = spawn)."""

    def __init__(self, vehicle, mission, index: int, params: FixedWingParams | None = None) -> None:
        self.id = vehicle.id
        self.offset_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)  # home in the shared frame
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
        sim = SimulatedPlane(params, state, wind, gps_spec(mission), seed, sensors=sensor_spec(mission))
        self.airframe = PlaneAirframe(sim)
        self.airframe.landed = False
        self.airframe.reset(heading)
        self.setpoint = cruise_setpoint(heading, params.cruise_airspeed_mps, alt)

    @property
    def plane(self) -> SimulatedPlane:
        return self.airframe.sim

    def tick(self, dt_s: float) -> None:
        # The SITL's FLY phase, armed (offboard / guided): guidance + plane model.
        self.airframe.step(self.setpoint, Phase.FLY, True, dt_s)

    def observation(self) -> VehicleObservation:
        e = self.plane.estimate()
        return VehicleObservation(
            np.array(e.position_ned_m) + self.offset_ned_m,
            np.array(e.velocity_ned_mps),
            euler_from_quat(e.attitude_q)[2],
        )

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.plane.state
        return np.array(s.position_ned_m) + self.offset_ned_m, np.array(s.velocity_ned_mps)
