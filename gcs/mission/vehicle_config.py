"""What a mission asks of each vehicle, in the vehicles' own terms: onboard limits, the PX4
parameters that set them, the GPS model. One place, used by the batch simulator, the
launcher and the runner."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gcs.mission.schema import AIRBORNE_START_S, Mission, Vehicle
from gcs.planners.base import Limits, PlannerContext, SetpointCommand, VehicleSpec
from vehicles.control.setpoint import FlightLimits
from vehicles.environment import DiscreteGust, GpsSpec
from vehicles.fixed_wing import FixedWingParams
from vehicles.quad_airframes import load_quad_airframe
from vehicles.quadcopter import QuadParams
from vehicles.sensors import BaroSpec, SensorSpec
from vehicles.simulated_plane import PLANE_AIRFRAMES, plane_envelope

__all__ = [
    "AIRBORNE_START_S", "airborne_fleet", "boots_in_flight", "flight_limits", "fly_on_command",
    "gps_spec", "gusts", "limit_params", "plane_params", "planner_context", "sensor_spec",
]  # fmt: skip


def flight_limits(vehicle: Vehicle) -> FlightLimits:
    """Onboard limits of one mission vehicle (PX4 defaults where the mission is silent)."""
    base = FlightLimits()
    lim = vehicle.limits

    def pick(value, default):
        return default if value is None else value

    return FlightLimits(
        max_speed_xy_mps=pick(lim.max_speed_mps, base.max_speed_xy_mps),
        max_climb_mps=base.max_climb_mps,
        max_descent_mps=base.max_descent_mps,
        max_tilt_rad=pick(lim.max_tilt_rad, base.max_tilt_rad),
        max_roll_pitch_rate_radps=pick(lim.max_tilt_rate_radps, base.max_roll_pitch_rate_radps),
        max_yaw_rate_radps=pick(lim.max_yaw_rate_radps, base.max_yaw_rate_radps),
    )


def limit_params(vehicle: Vehicle) -> dict[str, float]:
    """The parameters (the dialect's names and units) that put a vehicle's mission limits on board.
    A plane flies its own envelope (airspeeds, bank): the multicopter limits do not apply."""
    if vehicle.type == "plane":
        return {}
    if vehicle.dialect == "ardupilot":
        return ardupilot_limit_params(vehicle)
    return px4_limit_params(vehicle)


def ardupilot_limit_params(vehicle: Vehicle) -> dict[str, float]:
    lim = vehicle.limits
    out: dict[str, float] = {}
    if lim.max_speed_mps is not None:
        out["WPNAV_SPEED"] = lim.max_speed_mps * 100.0
    if lim.max_tilt_rad is not None:
        out["ANGLE_MAX"] = float(round(math.degrees(lim.max_tilt_rad) * 100.0))  # an INT16 in cdeg
    if lim.max_tilt_rate_radps is not None:
        out["ATC_RATE_R_MAX"] = math.degrees(lim.max_tilt_rate_radps)
        out["ATC_RATE_P_MAX"] = math.degrees(lim.max_tilt_rate_radps)
    if lim.max_yaw_rate_radps is not None:
        out["ATC_RATE_Y_MAX"] = math.degrees(lim.max_yaw_rate_radps)
    return out


def px4_limit_params(vehicle: Vehicle) -> dict[str, float]:
    lim = vehicle.limits
    out: dict[str, float] = {}
    if lim.max_speed_mps is not None:
        out["MPC_XY_VEL_MAX"] = lim.max_speed_mps
    if lim.max_tilt_rad is not None:
        out["MPC_TILTMAX_AIR"] = math.degrees(lim.max_tilt_rad)
    if lim.max_tilt_rate_radps is not None:
        out["MC_ROLLRATE_MAX"] = math.degrees(lim.max_tilt_rate_radps)
        out["MC_PITCHRATE_MAX"] = math.degrees(lim.max_tilt_rate_radps)
    if lim.max_yaw_rate_radps is not None:
        out["MC_YAWRATE_MAX"] = math.degrees(lim.max_yaw_rate_radps)
    return out


def plane_params(vehicle: Vehicle) -> FixedWingParams:
    """The flight envelope of a mission plane's model (`plane_model`): airspeeds, bank, climb."""
    return plane_envelope(vehicle.plane_model_name)


def boots_in_flight(mission: Mission, vehicle: Vehicle) -> bool:
    """A plane of a `plane_start: airborne` mission: it boots in the air, armed, flying on."""
    return vehicle.type == "plane" and mission.plane_start == "airborne"


def airborne_fleet(mission: Mission) -> bool:
    """Every vehicle boots in flight: the mission clock starts AIRBORNE_START_S after the boot,
    in the batch simulator and over MAVLink alike."""
    return all(boots_in_flight(mission, v) for v in mission.vehicles)


def fly_on_command(mission: Mission, vehicle: Vehicle, home_ned_m: np.ndarray) -> SetpointCommand:
    """What an airborne plane flies until the planner speaks (gcs/sim/plane.py): its spawn
    course at its model's cruise airspeed, holding the take-off altitude above its home, as a
    command in the shared frame (NaN components: axes not commanded)."""
    speed, course = plane_params(vehicle).cruise_airspeed_mps, vehicle.spawn_yaw_rad
    return SetpointCommand(
        position_ned_m=np.array([math.nan, math.nan, home_ned_m[2] - mission.takeoff_alt_m]),
        velocity_ned_mps=np.array([speed * math.cos(course), speed * math.sin(course), math.nan]),
    )


def gps_spec(mission: Mission) -> GpsSpec:
    noise = mission.environment.gps_noise
    if noise is None:
        return GpsSpec()
    return GpsSpec(noise.horizontal_sigma_m, noise.vertical_sigma_m, noise.velocity_sigma_mps, noise.rate_hz)


def sensor_spec(mission: Mission) -> SensorSpec:
    """The IMU / barometer / AHRS model the mission asks for (ideal when it is silent)."""
    noise = mission.environment.sensor_noise
    if noise is None:
        return SensorSpec()
    spec = SensorSpec.preset(noise.preset)
    if noise.baro_sigma_m is not None or noise.baro_drift_sigma_m is not None:
        base = spec.baro or BaroSpec()
        spec = dataclasses.replace(
            spec,
            baro=dataclasses.replace(
                base,
                noise_sigma_m=base.noise_sigma_m if noise.baro_sigma_m is None else noise.baro_sigma_m,
                drift_sigma_m=base.drift_sigma_m
                if noise.baro_drift_sigma_m is None
                else noise.baro_drift_sigma_m,
            ),
        )
    return spec


def gusts(mission: Mission) -> tuple[DiscreteGust, ...]:
    return tuple(
        DiscreteGust(g.peak_ned_mps, g.start_s, g.duration_s, g.period_s) for g in mission.environment.gusts
    )


def planner_context(mission: Mission, timeline=None, real_time: bool = False) -> PlannerContext:
    """What the planner is told of the mission's fleet (gcs.planners.base.PlannerContext): each
    vehicle's kind, the model of the airframe it flies (a quad's airframe file, a plane's
    model's envelope: FixedWingParams of low_order or of the 6-DOF Aerosonde), its limits as the
    mission sets them, its home; the obstacles; the timeline (gcs.mission.timeline.MissionTimeline)."""
    from gcs.mission.timeline import MissionTimeline

    timeline = timeline if timeline is not None else MissionTimeline(mission)
    specs = []
    for v in mission.vehicles:
        model: QuadParams | FixedWingParams
        if v.type == "quad":
            model = load_quad_airframe(v.airframe).params
        else:
            model = plane_params(v)
        lim = v.limits
        limits = Limits(lim.max_speed_mps, lim.max_tilt_rad, lim.max_yaw_rate_radps)
        airframe = v.airframe if v.type == "quad" else PLANE_AIRFRAMES[v.plane_model_name]
        specs.append(VehicleSpec(v.id, v.type, airframe, model, limits, np.array(v.spawn_ned_m, float)))
    return PlannerContext(tuple(specs), timeline.obstacles, timeline, real_time)
