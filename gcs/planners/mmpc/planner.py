"""Multiplexed robust decentralized MPC (MMPC/RDMPC) of Zhao 2012, chapter 4: the Planner adapter.

Every vehicle has its own RDMPC (4.13)-(4.18), one OSQP problem (qp_layout.py) built once and
warm-started every solve. `step` is called every slot_s; each slot re-solves only the vehicle
the schedule names (Zhao's multiplexing, (4.7); Case 5: (1,2,1,3)), or, when `synchronous`
(Scheme 1), every vehicle from one snapshot every sample_time_s. Every other vehicle keeps its
held command (the position setpoint u_0 of its last solve), so the quad flies exactly the
position loop the model describes. A failed solve falls back (fallbacks.py), never raises.
The pieces: model.py (model, roles, stability), snapshot.py (what a slot sees), constraints.py
(rows), fallbacks.py. Spec and the project's choices, with how they were arrived at:
docs/methods/zhao2012_mpc_ch1-4.md section 3 and "Implementation notes: how mmpc got here".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Group,
    Limits,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.constraints import (
    ObstacleGeometry,
    ObstacleRows,
    fill_obstacle_rows,
    fill_range_rows,
    fill_separation_rows,
    fill_step_rows,
    group_sightings,
    initial_state_outside,
    known_shapes,
    sense_obstacles,
)
from gcs.planners.mmpc.fallbacks import choose_fallback, vehicles_near
from gcs.planners.mmpc.miqp_solve import solve_with_binaries
from gcs.planners.mmpc.model import (
    LEADER_ROLE,
    PredictionModel,
    build_roles,
    disturbance_bound,
    fleet_stability,
)
from gcs.planners.mmpc.qp_layout import VehicleQp
from gcs.planners.mmpc.snapshot import (
    NO_NEIGHBOURS,
    Snapshot,
    VehicleSolve,
    cost_neighbours,
    predicted_trajectory,
    reference_path,
    straight_path,
)
from gcs.planners.mmpc.state import Plan, VehicleState
from gcs.planners.qp import QpResult

# Dead reckoning of a stale (repeated) estimate is trusted this long (project choice: 1 s at 5 m/s
# with the position loop's ~3 m/s^2 is ~1.5 m of error at worst; longer, the held prediction is no
# better, and the runner drops a vehicle silent for 3 s).
STALE_MAX_S = 1.0


@dataclass
class SolveStats:
    solves: int = 0
    failed: int = 0


def vehicle_speed_limit(config: MmpcConfig, limits: Limits) -> float:
    """A vehicle's speed box: the config's, or the mission's limit where that is tighter."""
    if limits.max_speed_mps is not None and limits.max_speed_mps < config.max_speed_mps:
        return float(limits.max_speed_mps)
    return config.max_speed_mps


class MmpcPlanner(Planner):
    """Zhao 2012 ch. 4 multiplexed robust decentralized MPC (see the module docstring)."""

    Config = MmpcConfig
    FALLBACKS = ("previous_plan", "terminal_law", "hold")

    def __init__(self, context: PlannerContext, config: MmpcConfig) -> None:
        ids = context.vehicle_ids
        if not ids or len(set(ids)) != len(ids):
            raise ValueError("vehicle_ids must be non-empty and unique")
        self.config = config
        self.ids = list(ids)
        self.rate_hz = config.rate_hz
        self.schedule = tuple(config.schedule) if config.schedule else tuple(self.ids)
        unknown = set(self.schedule) - set(self.ids)
        if unknown:
            raise ValueError(f"schedule names unknown vehicles {sorted(unknown)}")
        if not config.synchronous and set(self.schedule) != set(self.ids):
            raise ValueError("every vehicle must appear in the schedule (else it never updates)")
        self.cycle_slots = round(config.sample_time_s / config.slot_s)
        self.n, self.dims = config.horizon_steps, config.dims
        self.model = PredictionModel(config)
        self.max_speed_mps = {i: vehicle_speed_limit(config, context.vehicle(i).limits) for i in self.ids}
        self.w_bound = disturbance_bound(config)
        self.roles, robust_rho = build_roles(self.model, self.w_bound)
        if np.any(self.roles[LEADER_ROLE].margin_v >= min(self.max_speed_mps.values())):
            raise ValueError("the disturbance reach set exceeds the speed limit: nothing left to plan with")
        self.stability = fleet_stability(config, self.ids, self.schedule, robust_rho)
        lead = self.roles[LEADER_ROLE]
        self.qps = {
            i: VehicleQp(
                self.model.a,
                self.model.b,
                self.n,
                config.max_obstacles,
                config.max_avoid,
                config.neighbours,
                lead,
                config.input_weight,
            )  # fmt: skip
            for i in self.ids
        }
        self.state = {i: VehicleState() for i in self.ids}
        self.t0: float | None = None
        self.last_slot: int | None = None
        self._last_cycle: int | None = None
        self.last_info = PlannerStepInfo()
        self.stats = SolveStats()
        self.obstacle_geometry = ObstacleGeometry()
        self._mission_obstacles = context.obstacles
        self.real_time = context.real_time  # MIQP: a wall-time limit only when racing the clock
        self._seen: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}  # id -> (p, v, time first seen)

    def prepare(self) -> None:
        """The inflated geometry of every mission obstacle (pop-ups too), before the flight."""
        for ob in self._mission_obstacles:
            self.obstacle_geometry.of(ob)

    # -- the step ---------------------------------------------------------------------------------
    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference: FormationReference
    ) -> dict[str, SetpointCommand]:
        obs = {
            i: o
            for i, o in observations.items()
            if i in self.state
            and np.all(np.isfinite(o.position_ned_m))
            and np.all(np.isfinite(o.velocity_ned_mps))
        }
        if self.t0 is None:
            self.t0 = float(t_s)
        stale = self._dead_reckon(float(t_s), obs)
        for i, o in obs.items():
            if self.state[i].held_ned_m is None:
                self.state[i].held_ned_m = np.asarray(o.position_ned_m, dtype=float).copy()
        slot = round((float(t_s) - self.t0) / self.config.slot_s) if math.isfinite(t_s) else self.last_slot
        solvers = self._solvers(slot, obs)
        info = PlannerStepInfo()
        info.extra = {"slot": slot, "solved": list(solvers), "status": {}}
        if stale:
            info.extra["stale_s"] = stale
        if solvers and slot is not None:  # (solvers only at a new slot)
            snapshot = Snapshot.take(reference, obs, self.ids, self.dims)
            new_held = {}
            for i in solvers:
                new_held[i] = self._update_vehicle(i, float(t_s), slot, obs[i], snapshot, info)
                self.state[i].fell_back = i in info.fallbacks
            for i, h in new_held.items():  # synchronous: all from the same snapshot, applied together
                self.state[i].held_ned_m = h
        info.extra["stability"] = self.stability
        info.predicted_ned_m = self._drawn_plans()
        self.last_info = info
        return {
            i: SetpointCommand(position_ned_m=st.held_ned_m.copy())
            for i, st in self.state.items()
            if st.held_ned_m is not None
        }

    def _solvers(self, slot: int | None, obs: dict[str, VehicleObservation]) -> list[str]:
        """Who re-solves at this slot (none if the slot has not changed)."""
        if slot is None or slot == self.last_slot:
            return []
        self.last_slot = slot
        if self.config.synchronous:  # once per cycle (a late call that skipped its first slot still counts)
            cycle = slot // self.cycle_slots
            solvers = [i for i in self.ids if i in obs] if cycle != self._last_cycle else []
            self._last_cycle = cycle
            return solvers
        v = self.schedule[slot % len(self.schedule)]
        return [v] if v in obs else []

    def _drawn_plans(self) -> dict[str, np.ndarray]:
        """Every vehicle's last plan, (N+1, 3) in NED (the dashboard draws them)."""
        out = {}
        for i, st in self.state.items():
            plan = st.last_plan
            if plan is not None:
                pos = np.zeros((len(plan.x), 3))
                pos[:, : self.dims] = plan.positions
                if self.dims == 2:
                    pos[:, 2] = plan.down_m
                out[i] = pos
        return out

    def _dead_reckon(self, t_s: float, obs: dict[str, VehicleObservation]) -> dict[str, float]:
        """Stale estimates: an observation identical to the one seen before (position and
        velocity: a fresh estimate is never bit-identical) is the same old sample of a stalled
        telemetry stream; replace it in `obs` by its dead-reckoned position p + v age (age since
        first seen, capped at STALE_MAX_S). Returns id -> age."""
        stale = {}
        for i, o in list(obs.items()):
            p = np.asarray(o.position_ned_m, dtype=float)
            v = np.asarray(o.velocity_ned_mps, dtype=float)
            seen = self._seen.get(i)
            if seen is not None and np.array_equal(seen[0], p) and np.array_equal(seen[1], v):
                age = t_s - seen[2]
                if age > 0.0:
                    stale[i] = age
                    obs[i] = replace(o, position_ned_m=p + v * min(age, STALE_MAX_S))
            else:
                self._seen[i] = (p.copy(), v.copy(), t_s)
        return stale

    # -- one vehicle's update ---------------------------------------------------------------------
    def _update_vehicle(
        self, i: str, t_s: float, slot: int, o: VehicleObservation, snapshot: Snapshot, info: PlannerStepInfo
    ) -> np.ndarray:
        """The command vehicle i holds from this slot on: its solve's u_0, else a fallback's."""
        st = self.state[i]
        group = snapshot.group_of.get(i)
        if group is None:  # in no group: keep flying the held command
            info.fallbacks[i] = "hold"
            info.extra["status"][i] = "no group"
            assert st.held_ned_m is not None, "an observed vehicle always has a held command"
            return st.held_ned_m
        if st.stopped_ned_m is not None:  # the nominal controller stopped at an infeasible solve
            info.fallbacks[i], info.extra["status"][i] = "hold", "stopped (non-robust: infeasible earlier)"
            return st.stopped_ned_m
        solve = self._frame(i, t_s, slot, o, snapshot, group)
        if solve is None:  # a NaN target or slot: documented safe behaviour, hold where it is
            info.fallbacks[i] = "hold"
            info.extra["status"][i] = "non-finite reference"
            st.drop_plan()
            return np.asarray(o.position_ned_m, dtype=float).copy()
        qp = self.qps[i]
        known_to_group = group_sightings(self.config, group, self.state)
        rows = self._load_rows(qp, solve, snapshot, known_to_group)
        info.extra.setdefault("h_star", {})[i] = rows.h_star
        res = self._solve(qp, solve, rows, info)
        self.stats.solves += 1
        if res.ok:
            return self._adopt(solve, qp, res, info)
        self.stats.failed += 1
        known = known_shapes(snapshot.obstacles, self.obstacle_geometry, st.sensed, known_to_group)
        near = vehicles_near(self.config, solve, snapshot)
        fallback = choose_fallback(self.config, self.model, solve, st.plan, known, rows.known_faces, near)
        info.fallbacks[i] = fallback.kind
        if fallback.kind == "hold":
            st.drop_plan()
        command = self._command(fallback.command, solve.down_m)
        st.stopped_ned_m = None if self.config.robust else command  # Case 3 b): the nominal stops
        return command

    def _frame(
        self, i: str, t_s: float, slot: int, o: VehicleObservation, snapshot: Snapshot, group: Group
    ) -> VehicleSolve | None:
        """Vehicle i's solve at this slot: its time grid, state, role and the reference it tracks
        (None when the reference is not finite)."""
        cfg, n, d, nx = self.config, self.n, self.dims, self.model.nx
        gap_slots = self._gap(i, slot)
        hold_s = gap_slots * cfg.slot_s
        grid = t_s + np.concatenate([[0.0], hold_s + cfg.sample_time_s * np.arange(n)])

        def predict(j: str) -> np.ndarray:  # another vehicle on this vehicle's time grid, from the snapshot
            key = (j, gap_slots)
            if key not in snapshot.predictions:
                snapshot.predictions[key] = predicted_trajectory(
                    self.state[j], self.model, grid, snapshot.states[j]
                )
            return snapshot.predictions[key]

        p0_ned = np.asarray(o.position_ned_m, dtype=float)
        x0 = np.concatenate([p0_ned[:d], np.asarray(o.velocity_ned_mps, float)[:d]])
        target = np.asarray(group.target_ned_m, dtype=float)
        lead_slot = snapshot.slot(group.leader_id) if group.leader_id is not None else snapshot.leader_slot
        slot_i = snapshot.slot(i)
        anchor = target + (slot_i - lead_slot) if group.leader_id != i else target.copy()
        down_m = float(anchor[2])
        nbrs = cost_neighbours(snapshot, group, cfg.neighbours, cfg.d_com_m, d).get(i, NO_NEIGHBOURS)
        if nbrs.ids:  # wingman: x_ref = the mean of its neighbours' predictions, offset by L_ij
            role_key = len(nbrs.ids)
            refs = []
            for j in nbrs.ids:
                lij = np.zeros(nx)
                lij[:d] = (slot_i - snapshot.slot(j))[:d]
                refs.append(predict(j) + lij)
            x_ref = np.mean(refs, axis=0)
        else:  # leader (or a member of a group the virtual leader leads): its anchor
            role_key = LEADER_ROLE
            x_ref = np.zeros((n + 1, nx))
            x_ref[:, :d] = anchor[:d]
        if not (np.all(np.isfinite(x_ref)) and math.isfinite(down_m)):
            return None
        u_e = x_ref[1:, :d]
        role = self.roles[role_key]
        path = reference_path(self.state[i].plan, self.model, grid, x0, x_ref, u_e, role)
        return VehicleSolve(
            vehicle_id=i, t_s=t_s, gap_slots=gap_slots, grid=grid, p0_ned=p0_ned, x0=x0, group=group,
            slot=slot_i, down_m=down_m, neighbours=nbrs, role_key=role_key, role=role, x_ref=x_ref,
            u_e=u_e, path=path, max_speed_mps=self.max_speed_mps[i], w_bound=self.w_bound, predict=predict,
        )  # fmt: skip

    def _gap(self, i: str, slot: int) -> int:
        """Slots until vehicle i's next update after `slot`."""
        if self.config.synchronous:
            return self.cycle_slots
        m = len(self.schedule)
        for g in range(1, m + 1):
            if self.schedule[(slot + g) % m] == i:
                return g
        return m

    def _load_rows(
        self, qp: VehicleQp, solve: VehicleSolve, snapshot: Snapshot, known_to_group: Callable[[str], bool]
    ) -> ObstacleRows:
        """Cost, dynamics, speed box, obstacle, separation, range and step rows of the solve."""
        cfg = self.config
        qp.set_role(solve.role_key, solve.role, cfg.input_weight)
        qp.set_cost(solve.role, cfg.input_weight, solve.x_ref, solve.u_e)
        qp.reset_rows()
        a0, b0 = self.model.over_slots(solve.gap_slots)
        qp.set_first_step(a0, b0, solve.x0)
        qp.set_speed_box(solve.max_speed_mps - solve.role.margin_v[1:])
        st = self.state[solve.vehicle_id]
        rows = sense_obstacles(
            cfg, solve, snapshot.obstacles, self.obstacle_geometry, st.sensed, known_to_group
        )
        fill_obstacle_rows(qp, cfg, solve, rows, solve.path)
        fill_separation_rows(qp, cfg, solve, snapshot, self.state)
        fill_range_rows(qp, cfg, solve)
        fill_step_rows(qp, solve, rows.h_star)
        qp.load()
        return rows

    def _solve(
        self, qp: VehicleQp, solve: VehicleSolve, rows: ObstacleRows, info: PlannerStepInfo
    ) -> QpResult:
        """The QP, unless the measured state is outside X; with the obstacle faces picked again
        from the straight line to the reference's end when those from the previous plan
        contradict each other (a second guess at Zhao's binaries: as a second candidate on
        every solve it never won, over 3 steps the previous plan's faces are the cheaper ones)."""
        i, cfg = solve.vehicle_id, self.config
        if initial_state_outside(cfg, solve, rows.known_faces):
            res = QpResult(False, None, "initial state outside X (4.16, t=0)", 0.0, 0, math.nan)
        else:
            res = qp.solve()
            info.solve_ms += res.solve_ms
            if not res.ok and rows.active and not cfg.sample_point_obstacles:
                goal = solve.x_ref[self.n, : self.dims]
                fill_obstacle_rows(
                    qp,
                    cfg,
                    solve,
                    rows,
                    straight_path(solve.x0[: self.dims], goal, solve.grid, solve.max_speed_mps),
                )
                qp.load(cost=False)
                rescue = qp.solve()
                info.solve_ms += rescue.solve_ms
                if rescue.ok:
                    res = rescue
                    info.extra.setdefault("rescued", []).append(i)
            if cfg.obstacle_method == "miqp" and rows.active:
                counters = info.extra.setdefault("_counters", {})
                res = solve_with_binaries(qp, cfg, solve, rows, res, self.real_time, counters)
                info.solve_ms += res.solve_ms
        info.extra["status"][i] = res.status
        return res

    def _adopt(self, solve: VehicleSolve, qp: VehicleQp, res: QpResult, info: PlannerStepInfo) -> np.ndarray:
        """Keep the solved plan and fly its first input."""
        assert res.x is not None, "a solved QP has a solution"
        u_plan, xs, slack = qp.split(res.x)
        if slack.size and float(np.max(slack)) > 1e-4:
            info.extra.setdefault("separation_slack_m", {})[solve.vehicle_id] = float(np.max(slack))
        plan = Plan(solve.t_s, solve.grid, np.vstack([solve.x0, xs]), u_plan, solve.down_m)
        self.state[solve.vehicle_id].adopt(plan)
        return self._command(u_plan[0], solve.down_m)

    def _command(self, u_plan: np.ndarray, down_m: float) -> np.ndarray:
        """A planned position (d,) as the NED command (2-D: at the commanded down)."""
        if self.dims == 2:
            return np.array([u_plan[0], u_plan[1], down_m])
        return np.asarray(u_plan, dtype=float).copy()
