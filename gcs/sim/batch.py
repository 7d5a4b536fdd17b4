"""In-process batch simulator: a mission's planner flying the vehicle models, no sockets.

The same pieces as the real system, minus MAVLink: each vehicle is its SITL's vehicle model
(gcs/sim/quad.py: a SimulatedQuad of its mission airframe with its onboard controller, the
mission's `controller:`, at that controller's rate; gcs/sim/plane.py: a SimulatedPlane on the
SITL's fixed-wing guidance); the planner runs at its own rate on the vehicles' estimates in the
shared frame and its setpoints are held between steps, as the GCS streams them. Used by fast
tests, Monte-Carlo studies and benchmarks: `simulate(mission)`. Quads take off at their spawn
points and hover before the mission clock starts, as in the flight procedure (takeoff ->
formation); planes start airborne (`plane_start: airborne`, gcs/sim/plane.py). A fleet of planes
only starts its mission clock AIRBORNE_START_S (10 s) after they boot, as the GCS does over
MAVLink (gcs/runner.py), so both start the formation from the same state; with quads in the
fleet the quads' take-off sets the warm-up and the planes fly on meanwhile.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gcs.mission.schema import Mission, Vehicle
from gcs.mission.timeline import MissionTimeline
from gcs.mission.vehicle_config import AIRBORNE_START_S, airborne_fleet, gps_spec, planner_context
from gcs.planners import make_planner
from gcs.planners.base import FormationReference, PlannerStepInfo, SetpointCommand
from gcs.report import Trace, compute_metrics
from gcs.sim.plane import SimPlaneVehicle
from gcs.sim.quad import SimQuadVehicle
from gcs.sim.vehicle import SimVehicle
from vehicles.simulated_quad import PHYSICS_RATE_HZ

HOVER_SETTLE_S = 8.0
CLIMB_MPS = 1.0  # a conservative climb rate for the take-off warm-up


def make_vehicle(vehicle: Vehicle, mission: Mission, index: int) -> SimVehicle:
    """The simulated vehicle of the mission's `vehicles[index]`, by its type."""
    if vehicle.type == "plane":
        return SimPlaneVehicle(vehicle, mission, index)
    return SimQuadVehicle(vehicle, mission, index)


StepHook = Callable[[float, dict[str, SetpointCommand], FormationReference, PlannerStepInfo], None]


def warmup_s(mission: Mission) -> float:
    """Simulated time from the vehicles' boot to the mission clock's t = 0: quads take off and
    hover; a fleet of planes only flies on for AIRBORNE_START_S, as over MAVLink."""
    if airborne_fleet(mission):
        return AIRBORNE_START_S
    return gps_spec(mission).fix_delay_s + mission.takeoff_alt_m / CLIMB_MPS + HOVER_SETTLE_S


def simulate(
    mission: Mission,
    duration_s: float | None = None,
    record_hz: float = 10.0,
    on_step: StepHook | None = None,
) -> tuple[Trace, dict]:
    """Fly the mission in-process; returns the trace and its metrics (report.compute_metrics).
    on_step(t_s, commands, reference, info) sees every planner step: its setpoints, the reference
    it planned on, its PlannerStepInfo (a command log: gcs/sim/law_comparison.py)."""
    if mission.plane_start != "airborne" and any(v.type == "plane" for v in mission.vehicles):
        raise ValueError(
            f"plane_start: {mission.plane_start} is flown over MAVLink only (gcs run): the batch simulator "
            "starts planes airborne (plane_start: airborne)"
        )
    timeline = MissionTimeline(mission)
    ids = mission.vehicle_ids
    vehicles = [make_vehicle(v, mission, k) for k, v in enumerate(mission.vehicles)]
    planner = make_planner(planner_context(mission, timeline), mission.planner)
    planner.prepare()
    dt = 1.0 / PHYSICS_RATE_HZ

    # Takeoff and hover at the spawn points (what the GCS does before "start formation"); planes
    # start airborne (gcs/sim/plane.py) and are left on their own guidance meanwhile.
    for v in vehicles:
        if isinstance(v, SimQuadVehicle):
            v.take_off_to(mission.takeoff_alt_m)
    for _ in range(int(round(warmup_s(mission) / dt))):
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
            reference = timeline.reference(t)
            commands = planner.step(t, obs, reference)
            trace.add_planner_step(planner.last_info)
            if on_step is not None:
                on_step(t, commands, reference, planner.last_info)
            for v in vehicles:
                if v.id in commands:
                    v.send(commands[v.id])
        for v in vehicles:
            v.tick(dt)
    return trace, compute_metrics(trace, mission)
