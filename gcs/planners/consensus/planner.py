"""Zhu 2017's consensus formation keeping of fixed-wing planes: the Planner adapter.

Method note: docs/methods/zhu2017_consensus.md. Every step, for each plane it hears:
1. its coordination variables (consensus.py): rho_iF and its rate, the slot turned by the
   path's course at the plane;
2. guidance (guidance.py, path.py on the mission route's pieces): its reference states
   theta_ref (13), psi_ref (15) and V_ref_i (17) on its offset path, read at rho_iF;
   formation keeping (consensus.py): the consensus acceleration (9) from the neighbours it hears
   in the directed graph, and its rates (10)-(12);
3. the formation control orders (14), (16), (17): each reference state plus the flight control's
   time constant times the formation-keeping rate, chi_c = chi_ref + T_chi chi'_d (method note section 2:
   the reference-state consensus of Ren & Beard with weight 1 / T_chi), limited to the envelope.
The orders go out as SetpointCommand(pitch_rad, yaw_rad = heading, airspeed_mps): attitude orders,
which the GCS sends as SET_ATTITUDE_TARGET + speed/heading commands (gcs/link/attitude_orders.py)
and the plane's NDI flies (vehicles/plane_flight.py). last_info.extra: per plane its segment,
cross-track and height errors and the paper's error measures (7)-(8).
"""

from __future__ import annotations

import math
import time

import numpy as np

from gcs.mission.route import RouteTrajectory
from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.consensus.config import ConsensusConfig
from gcs.planners.consensus.consensus import (
    consensus_acceleration,
    coordination_variables,
    flight_angles,
    formation_errors,
    rates_from_acceleration,
)
from gcs.planners.consensus.graph import adjacency
from gcs.planners.consensus.guidance import PathFollower, References
from vehicles.frames import wrap_angle_rad, yaw_rotation

MAX_STEP_S = 1.0  # a longer gap between steps (a stall) does not wind the integrators up


class ConsensusPlanner(Planner):
    """Zhu 2017: second-order consensus with path-guidance reference states (module docstring)."""

    Config = ConsensusConfig
    FALLBACKS = ()

    def __init__(self, context: PlannerContext, config: ConsensusConfig) -> None:
        route = getattr(context.timeline, "trajectory", None)
        if not isinstance(route, RouteTrajectory):
            raise ValueError("consensus needs the mission's predefined path: leader.trajectory {type: route}")
        self.config = config
        self.rate_hz = float(config.rate_hz)
        self.vehicle_ids = context.vehicle_ids
        edges = config.edge_list(self.vehicle_ids)
        self.weights = adjacency(self.vehicle_ids, edges, config.adjacency_weight_per_s2)
        self.edges = adjacency(self.vehicle_ids, edges, 1.0)
        self.followers = {vid: PathFollower(route.segments, config) for vid in self.vehicle_ids}
        self._last_t_s: float | None = None
        self.last_info = PlannerStepInfo()

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        started = time.perf_counter()
        c = self.config
        dt = 1.0 / self.rate_hz if self._last_t_s is None else min(max(t_s - self._last_t_s, 0.0), MAX_STEP_S)
        self._last_t_s = t_s
        n = len(self.vehicle_ids)
        # The slots in the formation frame (the reference turns them by its own yaw).
        unturn = yaw_rotation(-reference.leader_yaw_rad)
        heard = np.array([vid in observations for vid in self.vehicle_ids])
        rho, rho_rate = np.zeros((n, 3)), np.zeros((n, 3))
        speeds, courses, gammas = np.zeros(n), np.zeros(n), np.zeros(n)
        slots, refs = np.zeros((n, 3)), {}
        for i, vid in enumerate(self.vehicle_ids):
            obs = observations.get(vid)
            if obs is None or not _finite(obs):
                heard[i] = False
                continue
            slots[i] = unturn @ np.asarray(reference.slots_ned_m[vid], dtype=float)
            p, v = np.asarray(obs.position_ned_m, float), np.asarray(obs.velocity_ned_mps, float)
            speeds[i], courses[i], gammas[i] = flight_angles(v, obs.yaw_rad)
            follower = self.followers[vid]
            here = follower.here(p, v)  # the path's course turns the slot (the formation frame)
            turn_rate = c.reference_speed_mps * here.curvature_per_m
            rho[i], rho_rate[i] = coordination_variables(p, v, slots[i], here.course_rad, turn_rate)
            refs[vid] = follower.references(here, rho[i], rho_rate[i], float(slots[i, 1]), dt)
        commands: dict[str, SetpointCommand] = {}
        extra: dict[str, dict] = {}
        for i, vid in enumerate(self.vehicle_ids):
            if not heard[i]:
                continue
            ref = refs[vid]
            accel = consensus_acceleration(rho, rho_rate, i, self.weights, heard, c.gamma_s)
            v_rate, gamma_rate, course_rate = rates_from_acceleration(accel, speeds[i], courses[i], gammas[i])
            commands[vid] = self._orders(ref, v_rate, gamma_rate, course_rate)
            extra[vid] = {
                "segment": self.followers[vid].index,
                "cross_track_m": ref.point.cross_track_m,
                "height_error_m": -float(rho[i, 2]) - ref.point.altitude_m,
                "errors": formation_errors(
                    i, rho, speeds, courses, heard, self.edges,
                    ref.airspeed_mps, ref.heading_rad, c.error_weight_c,
                ),
            }  # fmt: skip
        self.last_info = PlannerStepInfo(solve_ms=(time.perf_counter() - started) * 1e3, extra=extra)
        return commands

    def _orders(
        self, ref: References, v_rate: float, gamma_rate: float, course_rate: float
    ) -> SetpointCommand:
        """(14), (16), (17): reference state + T x formation-keeping rate, within the envelope."""
        c = self.config
        airspeed = ref.airspeed_mps + c.speed_lead_s * v_rate
        pitch = ref.pitch_rad + c.pitch_lead_s * gamma_rate
        heading = ref.heading_rad + c.heading_lead_s * course_rate
        return SetpointCommand(
            yaw_rad=wrap_angle_rad(heading),
            pitch_rad=min(max(pitch, -c.max_pitch_rad), c.max_pitch_rad),
            airspeed_mps=min(max(airspeed, c.min_airspeed_mps), c.max_airspeed_mps),
        )


def _finite(obs: VehicleObservation) -> bool:
    return bool(
        np.all(np.isfinite(obs.position_ned_m))
        and np.all(np.isfinite(obs.velocity_ned_mps))
        and math.isfinite(obs.yaw_rad)
    )
