"""The quadcopter of the in-process batch simulator (gcs/sim/batch.py, `type: quad`).

A SimulatedQuad of the vehicle's mission airframe, with the mission's wind, gusts, GPS and
sensors, flown by its onboard controller (the mission's `controller:`, at that controller's own
rate inside each physics tick) within the vehicle's flight limits: the pieces the quad SITL
flies, minus MAVLink. It starts on the ground at its spawn point (home). Same seeds as the SITL
processes (mission.seed * 1000 + index + 1).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gcs.mission.schema import Mission, Vehicle
from gcs.mission.vehicle_config import flight_limits, gps_spec, gusts, sensor_spec
from gcs.planners.base import VehicleObservation
from gcs.sim.vehicle import SimVehicle
from vehicles.control.registry import make_controller
from vehicles.control.setpoint import Setpoint
from vehicles.environment import build_wind
from vehicles.frames import euler_from_quat
from vehicles.quad_airframes import load_quad_airframe
from vehicles.quadcopter import level_state_on_ground
from vehicles.simulated_quad import SimulatedQuad


class SimQuadVehicle(SimVehicle):
    """One quad of a batch simulation: setpoints in its own local NED frame (home = spawn)."""

    def __init__(self, vehicle: Vehicle, mission: Mission, index: int) -> None:
        self.id = vehicle.id
        self.home_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)
        params = load_quad_airframe(vehicle.airframe).params
        self.quad = SimulatedQuad(
            params,
            level_state_on_ground((0.0, 0.0, 0.0), vehicle.spawn_yaw_rad),
            wind=build_wind(
                mission.environment.wind_ned_mps,
                mission.environment.turbulence,
                gusts(mission),
                mission.seed * 1000 + index + 1,  # the same seeds the SITL processes use
            ),
            gps=gps_spec(mission),
            seed=mission.seed * 1000 + index + 1,
            sensors=sensor_spec(mission),
        )
        self.sim = self.quad
        self.controller = make_controller(vehicle.controller, params, flight_limits(vehicle))
        self.controller.reset(vehicle.spawn_yaw_rad)
        self.setpoint = Setpoint()

    def take_off_to(self, altitude_m: float) -> None:
        """Climb to `altitude_m` above home and hover there, on the heading it stands at."""
        yaw = euler_from_quat(self.quad.state.attitude_q)[2]
        self.setpoint = Setpoint(position_ned_m=(0.0, 0.0, -altitude_m), yaw_rad=yaw)

    def tick(self, dt_s: float) -> None:
        self.quad.fly(self.controller, self.setpoint, dt_s)

    def observation(self) -> VehicleObservation:
        """As SimVehicle's, with what the controller reports over MAVLink (sitl/mavlink/telemetry.py
        CTRL_SAT, PCH_HEDGE, from the same ControlReport): the axes saturated and the mean PCH
        hedge since the last observation (reach_mpc's (6.17)-(6.18) read them)."""
        report = self.quad.control_report
        h0, h1, h2 = report.take_mean_hedge_radps2()
        norms = getattr(self.controller, "weight_norms", None)
        return dataclasses.replace(
            super().observation(),
            controller_saturated_axes=int(report.take_saturated_axes()),
            controller_hedge_radps2=(float(h0), float(h1), float(h2)),
            controller_nn_weight_norm=float(max(norms())) if norms is not None else math.nan,
        )
