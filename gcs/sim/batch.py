"""In-process batch simulator: a mission's planner flying the vehicle models, no sockets.

The same pieces as the real system, minus MAVLink: each vehicle is a SimulatedQuad of its
mission airframe with its onboard controller (the mission's `controller:`) at that controller's
rate; the planner runs at its own rate on the vehicles' estimates in the shared frame and its
setpoints are held between steps, as the GCS streams them. Used by fast tests, Monte-Carlo
studies and benchmarks. Vehicles take off at their spawn points and hover before the mission
clock starts, as in the flight procedure (takeoff -> formation).
"""

from __future__ import annotations

import math

import numpy as np

from gcs.mission.schema import Mission, Vehicle
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import flight_limits, gps_spec, gusts, planner_context, sensor_spec
from gcs.planners import make_planner
from gcs.planners.base import SetpointCommand, VehicleObservation
from gcs.report import Trace, compute_metrics
from vehicles.control.registry import make_controller
from vehicles.control.setpoint import NAN3, Setpoint
from vehicles.environment import build_wind
from vehicles.frames import euler_from_quat
from vehicles.quad_airframes import load_quad_airframe
from vehicles.quadcopter import level_state_on_ground
from vehicles.simulated_quad import PHYSICS_RATE_HZ, SimulatedQuad

HOVER_SETTLE_S = 8.0
CLIMB_MPS = 1.0  # a conservative climb rate for the take-off warm-up


def to_setpoint(cmd: SetpointCommand, offset_ned_m: np.ndarray) -> Setpoint:
    """A planner command in the shared frame -> a Setpoint in the vehicle's own frame."""

    def vec(v, shift=None):
        if v is None:
            return NAN3
        a = np.asarray(v, dtype=float) - (shift if shift is not None else 0.0)
        return (float(a[0]), float(a[1]), float(a[2]))

    return Setpoint(
        position_ned_m=vec(cmd.position_ned_m, offset_ned_m),
        velocity_ned_mps=vec(cmd.velocity_ned_mps),
        acceleration_ned_mps2=vec(cmd.acceleration_ned_mps2),
        yaw_rad=math.nan if cmd.yaw_rad is None else float(cmd.yaw_rad),
        yaw_rate_radps=math.nan if cmd.yaw_rate_radps is None else float(cmd.yaw_rate_radps),
    )


class _SimVehicle:
    def __init__(self, vehicle: Vehicle, mission: Mission, index: int) -> None:
        self.id = vehicle.id
        self.offset_ned_m = np.array(vehicle.spawn_ned_m, dtype=float)  # home in the shared frame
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
        self.controller = make_controller(vehicle.controller, params, flight_limits(vehicle))
        self.controller.reset(vehicle.spawn_yaw_rad)
        self.setpoint = Setpoint()

    def tick(self, dt_s: float) -> None:
        self.quad.fly(self.controller, self.setpoint, dt_s)

    def observation(self) -> VehicleObservation:
        e = self.quad.estimate()
        return VehicleObservation(
            np.array(e.position_ned_m) + self.offset_ned_m,
            np.array(e.velocity_ned_mps),
            euler_from_quat(e.attitude_q)[2],
        )

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.quad.state
        return np.array(s.position_ned_m) + self.offset_ned_m, np.array(s.velocity_ned_mps)


def _make_vehicle(vehicle: Vehicle, mission: Mission, index: int):
    if vehicle.type == "plane":
        from gcs.batch_plane import SimPlaneVehicle  # the fixed-wing twin of _SimVehicle

        return SimPlaneVehicle(vehicle, mission, index)
    return _SimVehicle(vehicle, mission, index)


def simulate(
    mission: Mission, duration_s: float | None = None, record_hz: float = 10.0
) -> tuple[Trace, dict]:
    """Fly the mission in-process; returns the trace and its metrics (report.compute_metrics)."""
    timeline = MissionTimeline(mission)
    ids = mission.vehicle_ids
    vehicles = [_make_vehicle(v, mission, k) for k, v in enumerate(mission.vehicles)]
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    planner.prepare()
    dt = 1.0 / PHYSICS_RATE_HZ
    gps = gps_spec(mission)

    # Takeoff and hover at the spawn points (what the GCS does before "start formation"); planes
    # start airborne (gcs/batch_plane.py) and are left on their own guidance meanwhile.
    for v in vehicles:
        if isinstance(v, _SimVehicle):
            yaw = euler_from_quat(v.quad.state.attitude_q)[2]
            v.setpoint = Setpoint(position_ned_m=(0.0, 0.0, -mission.takeoff_alt_m), yaw_rad=yaw)
    warmup_s = gps.fix_delay_s + mission.takeoff_alt_m / CLIMB_MPS + HOVER_SETTLE_S
    for _ in range(int(round(warmup_s / dt))):
        for v in vehicles:
            v.tick(dt)

    duration = mission.duration_s if duration_s is None else duration_s
    ticks_per_plan = max(1, int(round(PHYSICS_RATE_HZ / planner.rate_hz)))
    ticks_per_record = max(1, int(round(PHYSICS_RATE_HZ / record_hz)))
    trace = Trace(ids)
    n_ticks = int(round(duration / dt))
    for k in range(n_ticks + 1):
        t = k * dt
        if k % ticks_per_record == 0:
            truth = [v.truth() for v in vehicles]
            trace.add(t, np.stack([p for p, _ in truth]), np.stack([u for _, u in truth]))
        if k == n_ticks:
            break
        if k % ticks_per_plan == 0:
            obs = {v.id: v.observation() for v in vehicles}
            commands = planner.step(t, obs, timeline.reference(t))
            trace.add_planner_step(planner.last_info)
            for v in vehicles:
                if v.id in commands:
                    v.setpoint = to_setpoint(commands[v.id], v.offset_ned_m)
        for v in vehicles:
            v.tick(dt)
    return trace, compute_metrics(trace, mission)
