"""Input-hold, variable-horizon robust MPC of Zhao 2012, chapter 5 (the `hold_mpc` planner): the
Planner adapter.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §1.7, §2, §3, §6.1-6.2, §9 claims 1-8, and §10
(the implementation). The top layer of the thesis's two-layer scheme: every T_MPC = N Td it
solves a QP per follower (gcs.planners.hold_mpc.core, on the hover model of the vehicle's own
airframe, within the mission's limits), re-initialized from the measured state (Theorem 3), and
streams the plan's state x_m (position + velocity, and its acceleration as the feed-forward of
the onboard position loop (5.37) unless `acceleration_feedforward` is off) at rate_hz to the
onboard bottom layer (`controller: rfl`). Each vehicle is an independent follower of the
(virtual) leader: no inter-vehicle constraints (the thesis flies one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gcs.obstacles import Prism, as_prism
from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.core import HoldMpc
from gcs.planners.hold_mpc.model import NX, POS, VEL
from gcs.planners.hold_mpc.plan import Plan, SearchLogEntry, hold_plan
from vehicles.quadcopter import QuadParams

# The planner never measures roll, pitch or their rates: at a re-plan they are carried over from
# the plan being flown, the tilt clipped to this fraction of its bound.
CARRIED_TILT_FRACTION = 0.9


def _vec3(v) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float).reshape(-1)
    return a if a.shape == (3,) and np.all(np.isfinite(a)) else None


@dataclass(frozen=True)
class _Leader:
    """The reference of one step: the leader's position (None when unusable) and velocity, its
    slot, the yaw to command, the obstacles that exist now (inflated prisms)."""

    position: np.ndarray | None
    velocity: np.ndarray
    slot: np.ndarray
    yaw_rad: float | None
    obstacles: tuple[Prism, ...]

    @classmethod
    def of(cls, reference: FormationReference) -> _Leader:
        velocity = _vec3(reference.leader_velocity_ned_mps)
        slot = _vec3(reference.leader_slot_ned_m)
        yaw = reference.leader_yaw_rad if math.isfinite(reference.leader_yaw_rad) else None
        obstacles = []
        for ob in reference.obstacles or ():
            shape = ob.shape.inflated(ob.margin_m) if ob.margin_m > 0 else ob.shape
            obstacles.append(as_prism(shape))
        return cls(
            _vec3(reference.leader_position_ned_m),
            np.zeros(3) if velocity is None else velocity,
            np.zeros(3) if slot is None else slot,
            yaw,
            tuple(obstacles),
        )


@dataclass
class _StepRecord:
    """What one step did, per vehicle, for PlannerStepInfo."""

    fallbacks: dict[str, str] = field(default_factory=dict)
    predicted: dict[str, np.ndarray] = field(default_factory=dict)
    horizon: dict[str, int] = field(default_factory=dict)
    cost: dict[str, float] = field(default_factory=dict)
    solves: dict[str, int] = field(default_factory=dict)
    search: dict[str, list[SearchLogEntry]] = field(default_factory=dict)
    updated: list[str] = field(default_factory=list)
    status: str | None = None  # of the last failed search
    solve_ms: float = 0.0
    counters: dict[str, int] = field(default_factory=dict)  # obstacle_method miqp's

    def info(self) -> PlannerStepInfo:
        """last_info.extra: horizon_blocks, cost, solves per vehicle, search (per vehicle every QP
        of the update as (phase, blocks, solve_ms, iterations, status)), updated (the vehicles
        re-planned this step), status (of a failed search), horizon (the same as horizon_blocks)."""
        extra: dict = {
            "horizon_blocks": dict(self.horizon),
            "cost": self.cost,
            "solves": self.solves,
            "search": self.search,
            "updated": self.updated,
        }
        if self.status is not None:
            extra["status"] = self.status
        extra["horizon"] = self.horizon
        if self.counters:
            extra["_counters"] = self.counters
        return PlannerStepInfo(
            solve_ms=self.solve_ms, extra=extra, predicted_ned_m=self.predicted, fallbacks=self.fallbacks
        )


class HoldMpcPlanner(Planner):
    """Each vehicle an independent follower of the virtual leader, planned for its own airframe
    and limits. Re-plans every N Td, streams x_m at rate_hz."""

    Config = HoldMpcConfig
    FALLBACKS = ("previous_plan", "terminal_law", "hold")

    def __init__(self, context: PlannerContext, config: HoldMpcConfig) -> None:
        ids = context.vehicle_ids
        if len(set(ids)) != len(ids) or not ids:
            raise ValueError("vehicle_ids must be non-empty and unique")
        self.context = context
        self.config = config
        self.vehicle_ids = list(ids)
        self.rate_hz = float(config.rate_hz)
        self.cores = {vid: self._core(context, vid) for vid in self.vehicle_ids}
        self.plans: dict[str, Plan | None] = dict.fromkeys(self.vehicle_ids)
        self.last_solve_s: dict[str, float | None] = dict.fromkeys(self.vehicle_ids)
        self.last_command: dict[str, SetpointCommand] = {}
        self.last_info = PlannerStepInfo()

    def _core(self, context: PlannerContext, vehicle_id: str) -> HoldMpc:
        spec = context.vehicle(vehicle_id)
        if not isinstance(spec.model, QuadParams):
            raise ValueError(f"hold_mpc flies quads: {vehicle_id} is a {spec.kind} ({spec.airframe})")
        core = HoldMpc(self.config, spec.model, spec.limits)
        core.real_time = context.real_time
        return core

    def prepare(self) -> None:
        """Build every horizon's QP, without obstacles and with up to as many as the mission has,
        before the flight (the runner calls it on the ground): set up in the middle of the 50 Hz
        stream they would stall it, at 10x long enough for a vehicle to declare its offboard
        stream lost. Without it they are built when first needed."""
        for core in self.cores.values():
            for n in range(len(self.context.obstacles) + 1):
                core.prebuild(n)

    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference: FormationReference
    ) -> dict[str, SetpointCommand]:
        leader = _Leader.of(reference)
        record = _StepRecord()
        commands: dict[str, SetpointCommand] = {}
        for vid in self.vehicle_ids:
            obs = observations.get(vid)
            if obs is None:
                if vid in self.last_command:
                    commands[vid] = self.last_command[vid]
                continue
            pos, vel = _vec3(obs.position_ned_m), _vec3(obs.velocity_ned_mps)
            slot = _vec3(reference.slots_ned_m.get(vid)) if vid in reference.slots_ned_m else None
            if self._due(vid, t_s):
                self.last_solve_s[vid] = t_s
                record.updated.append(vid)
                if pos is None or vel is None or leader.position is None or slot is None:
                    record.fallbacks[vid] = self._fallback(vid, t_s, pos)
                else:
                    self._replan(vid, t_s, pos, vel, slot - leader.slot, leader, record)
            cmd = self._command(vid, t_s, pos, leader.yaw_rad, record)
            if cmd is not None:
                commands[vid] = cmd
        self.last_info = record.info()
        return commands

    def _due(self, vid: str, t_s: float) -> bool:
        last = self.last_solve_s[vid]
        return last is None or t_s - last >= self.config.update_period_s - 1e-9 or t_s < last

    def _replan(
        self,
        vid: str,
        t_s: float,
        pos: np.ndarray,
        vel: np.ndarray,
        offset: np.ndarray,
        leader: _Leader,
        record: _StepRecord,
    ) -> None:
        """One MPC update; when it finds no plan: the previous plan's tail, the terminal law or
        hold, in that order."""
        core = self.cores[vid]
        plan = self.plans[vid]
        x0 = self._initial_state(core, plan, t_s, pos, vel)
        assert leader.position is not None
        rep = core.solve(x0, leader.position, leader.velocity, offset, t_s, leader.obstacles)
        record.solve_ms += rep.solve_ms
        record.solves[vid] = rep.solves
        for name, count in core.miqp_counters.items():
            record.counters[name] = record.counters.get(name, 0) + count
        core.miqp_counters.clear()
        record.search[vid] = rep.log
        if rep.ok and rep.plan is not None:
            self.plans[vid] = rep.plan
            record.cost[vid] = rep.plan.cost
            return
        record.status = rep.status
        if plan is not None and plan.end_s > t_s and plan.source == "mpc":
            record.fallbacks[vid] = "previous_plan"
            return
        halfspaces = tuple(o.halfspaces() for o in leader.obstacles)
        law = core.terminal_law_plan(x0, leader.position, leader.velocity, offset, t_s, halfspaces)
        if law is not None:
            self.plans[vid] = law
            record.fallbacks[vid] = "terminal_law"
        else:
            self._hold_plan(vid, t_s, pos)
            record.fallbacks[vid] = "hold"

    @staticmethod
    def _initial_state(
        core: HoldMpc, plan: Plan | None, t_s: float, pos: np.ndarray, vel: np.ndarray
    ) -> np.ndarray:
        """x0 of an update: the measured position and velocity; roll, pitch and their rates (never
        measured) from the plan being flown (zero before the first), the tilt clipped; psi = 0
        (the model is linearized at psi = 0; the bottom layer holds the commanded yaw)."""
        x0 = np.zeros(NX)
        if plan is not None:
            x0 = plan.state_at(t_s)
        x0[POS], x0[VEL], x0[8], x0[11] = pos, vel, 0.0, 0.0
        tilt = core.envelope.max_tilt_rad
        x0[6:8] = np.clip(x0[6:8], -CARRIED_TILT_FRACTION * tilt, CARRIED_TILT_FRACTION * tilt)
        return x0

    def _command(
        self, vid: str, t_s: float, pos: np.ndarray | None, yaw_rad: float | None, record: _StepRecord
    ) -> SetpointCommand | None:
        """The plan's state at t_s as the setpoint (the last command again when there is neither a
        plan nor a position to hold)."""
        plan = self.plans[vid]
        if plan is None:
            if pos is None:
                return self.last_command.get(vid)
            plan = self._hold_plan(vid, t_s, pos)
        x = plan.state_at(t_s)
        acc = (
            plan.acceleration_at(t_s, self.cores[vid].params.mass_kg)
            if self.config.acceleration_feedforward
            else None
        )
        cmd = SetpointCommand(
            position_ned_m=x[POS].copy(),
            velocity_ned_mps=x[VEL].copy(),
            acceleration_ned_mps2=acc,
            yaw_rad=yaw_rad,
        )
        self.last_command[vid] = cmd
        record.predicted[vid] = plan.states[:, POS].copy()
        record.horizon[vid] = plan.horizon_blocks
        return cmd

    def _fallback(self, vid: str, t_s: float, pos: np.ndarray | None) -> str:
        """A bad observation or reference at an update: the previous plan's tail, else hold."""
        plan = self.plans[vid]
        if plan is not None and plan.end_s > t_s:
            return "previous_plan"
        self.plans[vid] = None
        if pos is not None:
            self._hold_plan(vid, t_s, pos)
        return "hold"

    def _hold_plan(self, vid: str, t_s: float, pos: np.ndarray) -> Plan:
        plan = self.plans[vid] = hold_plan(t_s, self.config.model_step_s, pos)
        return plan
