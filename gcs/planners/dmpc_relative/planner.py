"""DMPC leader-follower formation from neighbour relative information (seed 001): the adapter.

Method note: docs/methods/dmpc_relative_sensing_2022.md. One QP per UAV per 0.1 s step
(agent.py over vehicle_qp.py, each built once for its vehicle's envelope, warm-started):
- the leader (mission `leader.vehicle`) is the only UAV given the reference: its mission
  trajectory over the horizon (references.leader_references);
- every follower gets its own state and, for each in-neighbour of the sensing graph
  (graph.py), the relative position and velocity it senses (here: the difference of the two
  vehicles' estimates, plus the optional seeded noise), nothing else: no neighbour plans, no
  reference, no other vehicle. Its reference is built from those measurements alone
  (references.follower_references, constant estimated acceleration over the horizon).
The first planned acceleration becomes a setpoint (commands.py): a quad gets velocity +
acceleration, a plane the velocity whose airspeed/course/climb commands give that
acceleration. last_info.extra[vehicle] holds each agent's cost, the previous cost and whether it
increased; extra["_counters"] the step's cost checks and increases (summed in the report).
"""

from __future__ import annotations

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.dmpc_relative.agent import Agent, AgentStep
from gcs.planners.dmpc_relative.commands import QuadCommander, plane_command
from gcs.planners.dmpc_relative.config import DmpcRelativeConfig
from gcs.planners.dmpc_relative.envelope import Envelope, plane_envelope, quad_envelope
from gcs.planners.dmpc_relative.graph import default_graph, graph_problems, in_neighbours
from gcs.planners.dmpc_relative.model import error_model
from gcs.planners.dmpc_relative.references import (
    NeighbourEstimator,
    RelativeMeasurement,
    add_noise,
    finite,
    follower_references,
    leader_references,
)
from gcs.planners.dmpc_relative.vehicle_qp import VehicleQp
from vehicles.fixed_wing import FixedWingParams


def sense(own: VehicleObservation, other: VehicleObservation, other_id: str) -> RelativeMeasurement | None:
    """What a follower's relative sensor gives of a neighbour (None: nothing finite to give)."""
    if not finite(own.position_ned_m, own.velocity_ned_mps, other.position_ned_m, other.velocity_ned_mps):
        return None
    return RelativeMeasurement(
        other_id,
        np.asarray(other.position_ned_m, float) - np.asarray(own.position_ned_m, float),
        np.asarray(other.velocity_ned_mps, float) - np.asarray(own.velocity_ned_mps, float),
    )


class DmpcRelativePlanner(Planner):
    """Leader + followers, one DMPC agent each (module docstring)."""

    Config = DmpcRelativeConfig
    FALLBACKS = ("previous_plan", "terminal_law", "hold")

    def __init__(self, context: PlannerContext, config: DmpcRelativeConfig) -> None:
        if not context.vehicles:
            raise ValueError("dmpc_relative needs at least one vehicle")
        self.config = config
        self.rate_hz = float(config.rate_hz)
        self.dt_s = config.sample_time_s
        self.vehicle_ids = context.vehicle_ids
        timeline = context.timeline
        leader = getattr(timeline, "leader_vehicle", None)
        self.leader_id: str = leader if leader in self.vehicle_ids else self.vehicle_ids[0]
        self.trajectory = getattr(timeline, "trajectory", None)
        edges: list[tuple[str, str]] = (
            [(a, b) for a, b in config.sensing_graph]
            if config.sensing_graph is not None
            else default_graph(self.vehicle_ids, self.leader_id)
        )
        problems = graph_problems(edges, self.vehicle_ids, self.leader_id)
        if problems:
            raise ValueError("dmpc_relative sensing_graph: " + "; ".join(m for _, m in problems))
        self.edges = edges
        self.neighbours = in_neighbours(edges, self.vehicle_ids)
        self.model = error_model(
            self.dt_s,
            config.position_weight,
            config.velocity_weight,
            config.input_weight,
            config.terminal_k1,
            config.terminal_k2,
        )
        self.envelopes: dict[str, Envelope] = {}
        self.agents: dict[str, Agent] = {}
        for spec in context.vehicles:
            env = self._envelope(spec)
            self.envelopes[spec.id] = env
            qp = VehicleQp(self.model, config.horizon_steps, env, config.bound_recovery_mps2)
            self.agents[spec.id] = Agent(spec.id, self.model, qp, config.cost_check_rel_tol)
        self.quad_commanders = {vid: QuadCommander() for vid in self.vehicle_ids}
        self.estimators = {
            vid: {j: NeighbourEstimator(config.acceleration_filter_s) for j in self.neighbours[vid]}
            for vid in self.vehicle_ids
        }
        seed = config.noise_seed
        if seed is None:
            seed = int(getattr(getattr(timeline, "mission", None), "seed", 0) or 0)
        self.rng = np.random.default_rng(seed)
        self.last_info = PlannerStepInfo()

    def _envelope(self, spec) -> Envelope:
        c = self.config
        if spec.kind == "plane":
            params = spec.model if isinstance(spec.model, FixedWingParams) else FixedWingParams()
            return plane_envelope(
                params, c.max_input_mps2, c.max_velocity_mps, c.max_input_change_mps2,
                c.plane_min_speed_margin_mps,
            )  # fmt: skip
        lim = spec.limits
        return quad_envelope(
            c.max_input_mps2, c.max_velocity_mps, c.max_input_change_mps2, lim.max_tilt_rad, lim.max_speed_mps
        )

    # ------------------------------------------------------------------------------------------
    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        commands: dict[str, SetpointCommand] = {}
        info = PlannerStepInfo()
        measurements = self._sense(observations)
        checks_before = sum(a.cost_checks for a in self.agents.values())
        increases_before = sum(a.cost_increases for a in self.agents.values())
        for vid in self.vehicle_ids:
            obs = observations.get(vid)
            if obs is None:
                for est in self.estimators[vid].values():
                    est.reset()
                continue
            own = np.concatenate([obs.position_ned_m, obs.velocity_ned_mps])
            x0 = own if finite(own) else None
            if vid == self.leader_id:
                refs = self._leader_refs(t_s, reference)
            else:
                refs = self._follower_refs(t_s, vid, x0, measurements.get(vid, {}), reference)
            result = self.agents[vid].step(x0, float(obs.yaw_rad), *(refs if refs else (None, None)))
            commands[vid] = self._command(vid, obs, result)
            self._log(vid, result, info)
        info.extra["_counters"] = {
            "cost_checks": sum(a.cost_checks for a in self.agents.values()) - checks_before,
            "cost_increases": sum(a.cost_increases for a in self.agents.values()) - increases_before,
        }
        self.last_info = info
        return commands

    def _sense(
        self, observations: dict[str, VehicleObservation]
    ) -> dict[str, dict[str, RelativeMeasurement]]:
        """Every follower's relative measurements of its in-neighbours, noise drawn in a fixed
        order (followers in mission order, neighbours in edge order) from the seeded rng."""
        c = self.config
        out: dict[str, dict[str, RelativeMeasurement]] = {}
        for vid in self.vehicle_ids:
            own = observations.get(vid)
            got: dict[str, RelativeMeasurement] = {}
            for j in self.neighbours[vid]:
                other = observations.get(j)
                meas = sense(own, other, j) if own is not None and other is not None else None
                if meas is not None:
                    sigma_m, sigma_mps = c.relative_position_noise_m, c.relative_velocity_noise_mps
                    got[j] = add_noise(meas, self.rng, sigma_m, sigma_mps)
            out[vid] = got
        return out

    def _leader_refs(self, t_s: float, reference: FormationReference):
        refs = leader_references(t_s, self.config.horizon_steps, self.dt_s, reference, self.trajectory)
        return refs if finite(*refs) else None

    def _follower_refs(
        self,
        t_s: float,
        vid: str,
        x0: np.ndarray | None,
        measurements: dict[str, RelativeMeasurement],
        reference: FormationReference,
    ):
        """From this follower's own state and its relative measurements only (and the desired
        offsets of the formation): nothing of the reference line or of other vehicles."""
        if x0 is None:
            return None
        slots = reference.slots_ned_m
        estimates = []
        for j, est in self.estimators[vid].items():
            meas = measurements.get(j)
            if meas is None:
                est.reset()  # a gap: its next acceleration estimate starts afresh
                continue
            if vid not in slots or j not in slots:
                continue
            offset = np.asarray(slots[vid], float) - np.asarray(slots[j], float)
            estimates.append((est.update(t_s, x0[:3], x0[3:], meas), offset))
        if not estimates:
            return None
        refs = follower_references(estimates, self.config.horizon_steps, self.dt_s)
        return refs if finite(*refs) else None

    def _command(self, vid: str, obs: VehicleObservation, result: AgentStep) -> SetpointCommand:
        v = np.asarray(obs.velocity_ned_mps, float)
        if not finite(v):
            v = np.zeros(3)
        env = self.envelopes[vid]
        if env.plane is not None:
            return plane_command(v, float(obs.yaw_rad), result.input_mps2, env.plane, self.dt_s)
        return self.quad_commanders[vid].command(v, result.input_mps2, self.dt_s)

    def _log(self, vid: str, result: AgentStep, info: PlannerStepInfo) -> None:
        info.solve_ms += result.solve_ms
        info.extra[vid] = result.info
        if result.fallback is not None:
            info.fallbacks[vid] = result.fallback
        if result.predicted is not None:
            info.predicted_ned_m[vid] = result.predicted
