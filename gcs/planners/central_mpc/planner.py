"""Centralized formation MPC over the stacked fleet: the baseline Zhao 2012 decentralizes.

Spec: docs/methods/zhao2012_mpc_ch1-4.md §1.2 (centralized organisation: one problem over the
whole fleet, optimal but heavy), §3.1-3.8 (model, cost, constraints of ch. 4); how it got to
this shape on the real quads: that note's "Implementation notes: how central_mpc got here".
One QP per step for every vehicle at once:

  min  sum_{t=0}^{N-1} ( |x_t - x^e_t|^2_Q + |u_t - u^e_t|^2_R ) + |x_N - x^e_N|^2_P   (cost.py)
  s.t. x_{t+1} = diag(A_i) x_t + diag(B_i) u_t  (4.6), x_0 = the measured state    (model.py)
       per-axis velocity and acceleration box (4.5), v_N = v^e                  (constraints.py)
       |p_i,t - p_j,t|_inf >= d_safe_m, p_i,t outside every obstacle, convexified (constraints.py)

This module is the Planner adapter: each step it measures the fleet (reference.py), carries it
forward by the model delay, builds the candidate (the last plan shifted with the tracking law;
feasible by construction), writes cost and rows into the QP (layout.py, fleet_qp.py), adds the
deadlock breakers (deadlocks.py), solves (re-solving when a pair without rows came too close)
and flies u_0 as a position setpoint (yaw: the leader's heading), or a fallback (fallbacks.py).
The QP is solved in coordinates centred on the fleet (the model is translation invariant), so
OSQP's relative tolerances act on metres of formation, not on the distance from the origin.

Bad input: a vehicle with a non-finite observation is treated as missing
(extra["bad_observations"]); a missing vehicle is left out of the QP (no cost, no pair or
obstacle rows: the others do not avoid it) and gets its last command repeated (held), or none
if it never had one. A non-finite or malformed target fails the step (fallback) without
reaching OSQP. Bad settings raise ValueError (pydantic's, from the config).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.central_mpc.config import CentralMpcConfig
from gcs.planners.central_mpc.constraints import (
    free_pair_rows,
    pair_indices,
    pair_min_separation,
    pairs_violated,
    set_box_rows,
    set_initial_state,
    set_obstacle_rows,
    set_pair_bounds,
)
from gcs.planners.central_mpc.cost import (
    CostStructure,
    CostStructures,
    cost_values,
    linear_cost,
    terminal_weight,
)
from gcs.planners.central_mpc.deadlocks import add_detour_forces, add_pair_pushes
from gcs.planners.central_mpc.fallbacks import fallback
from gcs.planners.central_mpc.fleet_qp import FleetQp
from gcs.planners.central_mpc.layout import QpLayout, constraint_pattern, cost_matrix, cost_pattern
from gcs.planners.central_mpc.model import Plan, candidate_inputs, delay_compensated, fleet_model, rollout
from gcs.planners.central_mpc.reference import Equilibrium, formation_equilibrium, measured_state
from gcs.planners.qp import QpResult

MAX_RESOLVES = 2  # re-solves after activating relaxed pairs the plan brought close
PAIR_CHECK_TOLERANCE_M = 1e-3  # the post-solve pair check allows the solver's residual


def _finite_or_none(value: Any) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


@dataclass(frozen=True, eq=False)
class _Problem:
    """One step's QP data besides what FleetQp holds: the cost vector q, the candidate z_ref and
    its positions pos (N+1, M, d), the pairs both flown (active) and the pairs with rows (near,
    grown by the re-solves)."""

    q: np.ndarray
    z_ref: np.ndarray
    pos: np.ndarray
    active: np.ndarray
    near: np.ndarray


class CentralMpcPlanner(Planner):
    """One QP over the whole fleet each step; see the module docstring.

    The fleet's model is the onboard pid's position loop (gcs.planners.quad_model) with the
    mission's limits from the context: its fleet-wide tightest speed caps every vehicle's box,
    its tilt bounds the acceleration (PX4's 45 deg where the mission sets none).
    """

    Config = CentralMpcConfig
    FALLBACKS = ("previous_plan", "terminal_law", "hold")

    def __init__(self, context: PlannerContext, config: CentralMpcConfig) -> None:
        vehicle_ids = context.vehicle_ids
        if len(vehicle_ids) == 0 or len(set(vehicle_ids)) != len(vehicle_ids):
            raise ValueError("vehicle_ids must be a non-empty list of distinct ids")
        self.config = config
        self.vehicle_ids = list(vehicle_ids)
        self.rate_hz = float(config.rate_hz)
        self.last_info = PlannerStepInfo()
        m = len(vehicle_ids)
        index = {vid: k for k, vid in enumerate(self.vehicle_ids)}
        self.model = fleet_model(config, m, context.fleet_limits())
        self.layout = QpLayout.of(m, config.dims, config.horizon_steps, config.max_obstacles)
        self._pairs = pair_indices(self.layout)
        self.costs = CostStructures(
            self.model, index, config.target_weight, config.formation_weight, config.input_weight
        )
        self._cost_pattern = cost_pattern(self.layout)
        # initial cost values: the whole fleet as one group behind the virtual leader
        initial = self.costs.weights_for(((None, tuple(self.vehicle_ids)),), list(range(m)))
        p_initial = terminal_weight(self.model, initial, config.input_weight)[0]
        values = cost_values(self.layout, self._cost_pattern, initial, p_initial, config.input_weight)
        self.qp = FleetQp(
            self.layout,
            cost_matrix(self.layout, self._cost_pattern, values),
            constraint_pattern(self.layout, self.model, config.accel_rows, config.sample_time_s),
            config.time_limit_s if context.real_time else None,  # else: only max_iter stops it
        )
        self._structure: CostStructure | None = None
        self._plan: Plan | None = None  # the last good plan
        self._commands: dict[str, SetpointCommand] = {}  # last command per vehicle (held)
        self._x_last = np.zeros(self.model.nx)  # last valid observation per vehicle
        self._down_meas = np.full(m, np.nan)  # last measured down per vehicle (2-D fallbacks)
        self._down_cmd = np.full(m, np.nan)  # altitude (down) command per vehicle in 2-D

    # -----------------------------------------------------------------------------------------
    # one step

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        extra: dict = {}
        self.qp.reset_timer()
        measured = measured_state(self.vehicle_ids, observations, self._x_last, self.model.dims)
        for k, down in measured.down_m.items():
            self._down_meas[k] = down
        self._x_last = measured.x0.copy()
        x0 = delay_compensated(self.model, measured.x0, self._flying_commands())
        flown = measured.flown
        flown_set = set(flown)
        extra.update(
            missing=[vid for k, vid in enumerate(self.vehicle_ids) if k not in flown_set],
            bad_observations=measured.bad,
        )
        if not flown:
            self.last_info = PlannerStepInfo(0.0, extra)
            return self._held_commands(set())
        equilibrium = formation_equilibrium(
            self.model, self.vehicle_ids, reference, flown, self._x_last, self._down_meas
        )
        if equilibrium is None:
            extra["status"] = "bad reference"
            return self._fly_fallback(t_s, x0, flown, reference, extra, 0.0)
        structure = self._cost_structure(equilibrium, flown, extra)
        self._down_cmd = equilibrium.down_m
        return self._plan_and_fly(t_s, x0, flown, reference, equilibrium, structure, extra)

    def _cost_structure(self, equilibrium: Equilibrium, flown: list[int], extra: dict) -> CostStructure:
        """The cost of these groups and flown vehicles, written into P when it changed."""
        st = self.costs.structure_for(equilibrium.groups, flown)
        if self._structure is None or st.key != self._structure.key:
            values = cost_values(
                self.layout, self._cost_pattern, st.weights, st.p_terminal, self.config.input_weight
            )
            self.qp.update(Px=values[self._cost_pattern.csc_order])
            self._structure = st
            extra["cost_updated"] = True
        return st

    def _plan_and_fly(
        self,
        t_s: float,
        x0_abs: np.ndarray,
        flown: list[int],
        reference: FormationReference,
        equilibrium: Equilibrium,
        st: CostStructure,
        extra: dict,
    ) -> dict[str, SetpointCommand]:
        model, layout, qp = self.model, self.layout, self.qp
        m, d, n_h, ns = model.vehicles, model.dims, model.horizon, model.state_size
        # Solve in coordinates centred on the fleet (module docstring).
        origin = x0_abs.reshape(m, ns)[flown, :d].mean(axis=0)
        o_x = np.tile(np.concatenate([origin, np.zeros(d)]), m)
        o_u = np.tile(origin, m)
        x0, xe, ue = x0_abs - o_x, equilibrium.xe - o_x, equilibrium.ue - o_u
        problem = self._write_problem(t_s, x0, xe, ue, st, flown, reference, origin, extra)
        if not (np.all(np.isfinite(problem.q)) and np.all(qp.l <= qp.u)):
            extra["status"] = "bad problem data"
            return self._fly_fallback(t_s, x0_abs, flown, reference, extra, qp.update_ms, st, equilibrium)

        extra["relaxed_rows"] = qp.relax_to_reference(problem.z_ref)
        qp.update(q=problem.q, l=qp.l, u=qp.u)
        qp.warm_start(problem.z_ref)
        res, qp_ms = self._solve(problem, extra)
        solve_ms = qp_ms + qp.update_ms
        z = res.x
        if not res.ok or z is None:
            return self._fly_fallback(t_s, x0_abs, flown, reference, extra, solve_ms, st, equilibrium)

        xs = z[: layout.states_end].reshape(n_h + 1, model.nx) + o_x
        us = z[layout.states_end :].reshape(n_h, model.nu) + o_u
        self._plan = Plan(float(t_s), us.copy(), xs.copy())
        commands, predicted = self._commands_for(
            us[0].reshape(m, d), xs.reshape(n_h + 1, m, ns), flown, reference
        )
        self.last_info = PlannerStepInfo(solve_ms, extra, predicted_ned_m=predicted, fallbacks={})
        return self._held_commands(set(commands)) | commands

    def _write_problem(
        self,
        t_s: float,
        x0: np.ndarray,
        xe: np.ndarray,
        ue: np.ndarray,
        st: CostStructure,
        flown: list[int],
        reference: FormationReference,
        origin: np.ndarray,
        extra: dict,
    ) -> _Problem:
        """The candidate, and this step's cost vector and rows written into the QP (all in the
        centred coordinates; origin: the centre in NED)."""
        config, model, layout, qp = self.config, self.model, self.layout, self.qp
        m, d, n_h, ns = model.vehicles, model.dims, model.horizon, model.state_size
        v_ref = xe[n_h].reshape(m, ns)[:, d:]  # (M, d) reference velocity
        # the candidate: warm start and the reference path of the convexification
        u_guess = candidate_inputs(model, self._plan, t_s, x0, origin_u=np.tile(origin, m), v_ref=v_ref)
        x_guess = rollout(model, x0, u_guess)
        pos = x_guess.reshape(n_h + 1, m, ns)[:, :, :d]  # (N+1, M, d)

        q = linear_cost(layout, st, xe, ue, config.input_weight)
        set_initial_state(qp, x0)
        flown_mask = np.zeros(m, dtype=bool)
        flown_mask[flown] = True
        set_box_rows(qp, model, flown_mask, v_ref, config.terminal_rest)
        active = np.array([flown_mask[i] and flown_mask[j] for i, j in layout.pairs], dtype=bool)
        near = active & (pair_min_separation(pos, self._pairs) <= config.d_safe_m + config.pair_range)
        if self._plan is None:  # no plan yet: the hold reference says nothing of where they go
            near = active.copy()
        free_pair_rows(qp)
        sides = set_pair_bounds(qp, config, model.margin, pos, near)
        goals = xe[n_h].reshape(m, ns)[:, :d]
        obs_info, detours = set_obstacle_rows(
            qp, config, model, self.vehicle_ids, reference, pos, flown, goals, origin
        )
        extra.update(obs_info)
        add_detour_forces(q, layout, detours, goals, pos[-1], st)
        extra["pair_pushes"] = add_pair_pushes(q, layout, config, model.margin, sides, goals, pos[-1], st)
        z_ref = np.concatenate([x_guess.ravel(), u_guess.ravel()])
        return _Problem(q, z_ref, pos, active, near)

    def _solve(self, problem: _Problem, extra: dict) -> tuple[QpResult, float]:
        """Solve; while the plan brings a pair without rows inside d_safe, give it rows (sides
        from the pair-safe candidate pos, not from this plan) and re-solve, at most MAX_RESOLVES
        times. A plan that still leaves d_safe on some straight step (other than for a pair the
        candidate itself brings inside d_safe: recovery) is not flown. `near` (the pairs with
        rows) grows in place. Returns the result and the OSQP time (ms)."""
        z_ref, pos, active, near = problem.z_ref, problem.pos, problem.active, problem.near
        qp, d, n_h = self.qp, self.model.dims, self.model.horizon
        m, ns = self.model.vehicles, self.model.state_size
        d_check = self.config.d_safe_m - PAIR_CHECK_TOLERANCE_M
        qp_ms, resolves, iters = 0.0, 0, 0
        # pairs the candidate itself brings inside d_safe (tracking error): their rows are relaxed
        # to what the candidate keeps (recovery), so the plan is only checked to be no worse
        recovering = pairs_violated(pos, self._pairs, d_check)
        first = self._plan is None
        while True:
            res = qp.solve()
            qp_ms += res.solve_ms
            iters += res.iterations
            if not res.ok and first and "time limit" in res.status:
                # the first solve (every pair active, a cold factorisation) may take a second time
                # limit: the fleet hovers on its takeoff setpoints meanwhile (OSQP goes on from
                # where it stopped); seen over MAVLink on the loaded 2-core machine
                first = False
                continue
            z = res.x
            if not res.ok or z is None:
                break
            plan_pos = z[: self.layout.states_end].reshape(n_h + 1, m, ns)[:, :, :d]
            close = active & ~recovering & pairs_violated(plan_pos, self._pairs, d_check)
            newly = close & ~near
            if not newly.any() or resolves >= MAX_RESOLVES:
                extra["pair_violations"] = int(close.sum())
                if close.any():  # d_safe not kept on every step: not flown (fallback)
                    res = replace(res, ok=False, status="pair separation violated")
                break
            near |= newly
            set_pair_bounds(qp, self.config, self.model.margin, pos, newly)
            qp.relax_to_reference(z_ref)
            qp.update(l=qp.l, u=qp.u)
            qp.warm_start(z)
            resolves += 1
        extra["recovering_pairs"] = int((active & recovering).sum())
        extra.update(status=res.status, iterations=iters, resolves=resolves, active_pairs=int(near.sum()))
        return res, qp_ms

    # -----------------------------------------------------------------------------------------
    # commands

    def _fly_fallback(
        self,
        t_s: float,
        x0: np.ndarray,
        flown: list[int],
        reference: FormationReference,
        extra: dict,
        solve_ms: float,
        structure: CostStructure | None = None,
        equilibrium: Equilibrium | None = None,
    ) -> dict[str, SetpointCommand]:
        config = self.config
        fb = fallback(
            self.model, self._pairs, self.vehicle_ids, self._plan, t_s, x0, flown, reference,
            config.d_safe_m, config.max_obstacles, structure, equilibrium,
        )  # fmt: skip
        if self.model.dims == 2:
            for k in flown:  # a 2-D plan keeps the last altitude command, else the measured one
                if not math.isfinite(self._down_cmd[k]):
                    prev = self._commands.get(self.vehicle_ids[k])
                    held = None if prev is None else prev.position_ned_m
                    self._down_cmd[k] = held[2] if held is not None else self._down_meas[k]
        commands, predicted = self._commands_for(fb.inputs, fb.states, flown, reference)
        extra["fallback"] = True
        self.last_info = PlannerStepInfo(solve_ms, extra, predicted_ned_m=predicted, fallbacks=fb.kinds)
        return self._held_commands(set(commands)) | commands

    def _commands_for(
        self, inputs: np.ndarray, states: np.ndarray, flown: list[int], reference: FormationReference
    ) -> tuple[dict[str, SetpointCommand], dict[str, np.ndarray]]:
        """Each flown vehicle's command (its input (M, d) as a position setpoint, remembered as
        the command it flies) and its predicted positions (states (N+1, M, 2d), points 1..N)."""
        d, n_h = self.model.dims, self.model.horizon
        yaw = _finite_or_none(getattr(reference, "leader_yaw_rad", None))
        commands, predicted = {}, {}
        for k in flown:
            vid = self.vehicle_ids[k]
            commands[vid] = SetpointCommand(position_ned_m=self._to_ned(inputs[k], k), yaw_rad=yaw)
            predicted[vid] = np.array([self._to_ned(states[t, k, :d], k) for t in range(1, n_h + 1)])
        self._commands.update(commands)
        return commands, predicted

    def _to_ned(self, p: np.ndarray, k: int) -> np.ndarray:
        if self.model.dims == 3:
            return np.array(p, dtype=float)
        return np.array([p[0], p[1], self._down_cmd[k]])

    def _held_commands(self, exclude: set) -> dict[str, SetpointCommand]:
        return {vid: c for vid, c in self._commands.items() if vid not in exclude}

    def _flying_commands(self) -> dict[int, np.ndarray]:
        """Vehicle index -> the position command it flies now (the last one sent)."""
        flying = {}
        for k, vid in enumerate(self.vehicle_ids):
            cmd = self._commands.get(vid)
            if cmd is not None and cmd.position_ned_m is not None:
                flying[k] = np.asarray(cmd.position_ned_m, dtype=float)
        return flying
