"""One UAV's receding-horizon controller: its QP, its memory, its cost check and its fallbacks.

Method note: docs/methods/dmpc_relative_sensing_2022.md sections 3.2 (Steps 2-4: solve, apply the
first input, repeat) and 4 (the cost as a Lyapunov function). The same for the leader and the
followers: what differs is only what the references are built from (references.py), and that
is done before the agent is called, so an agent never sees anything but its own state and its
references.
- Warm start: the previous plan shifted by one step with one step of the terminal law
  appended, in error coordinates (nu kept, the new references added back): the candidate of
  the stability proof. Its cost at the new state is recorded as `candidate_cost`.
- Cost check (claim 9): each optimum J*(k) is compared with J*(k-1) of the step before; an
  increase beyond abs_tol + rel_tol J*(k-1) is counted.
- Fallbacks when the QP fails (or nothing to track): "previous_plan" (its next input, up to N
  steps), "terminal_law" (nu = K X, clipped to the limits), "hold" (no acceleration).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from gcs.planners.dmpc_relative.model import ErrorModel
from gcs.planners.dmpc_relative.vehicle_qp import VehicleQp, plan_cost, rollout

COST_ABS_TOL = 1e-6


@dataclass(slots=True)
class AgentStep:
    """What one step of one agent gives: the input to fly and what to report."""

    input_mps2: np.ndarray
    fallback: str | None
    solve_ms: float = 0.0
    predicted: np.ndarray | None = None  # (N, 3) positions x_1..x_N of the plan flown
    info: dict = field(default_factory=dict)


class Agent:
    """The DMPC of one UAV (module docstring)."""

    def __init__(self, vehicle_id: str, model: ErrorModel, qp: VehicleQp, cost_rel_tol: float) -> None:
        self.id = vehicle_id
        self.model, self.qp = model, qp
        self.cost_rel_tol = float(cost_rel_tol)
        self.u_prev = np.zeros(3)
        self._plan_inputs: np.ndarray | None = None  # u_0..u_{N-1} of the last good plan
        self._plan_nu: np.ndarray | None = None  # u - a_ref of that plan
        self._plan_states: np.ndarray | None = None
        self._plan_age = 0  # steps since that plan was made
        self._plan_duals: np.ndarray | None = None  # its QP multipliers
        self._last_cost: float | None = None  # J* of the previous step (None: no solve then)
        self.cost_checks = 0
        self.cost_increases = 0

    def step(self, x0: np.ndarray | None, yaw_rad: float, refs, ref_accels) -> AgentStep:
        """One sample: x0 its own state [p; v] (None: unknown), refs (N + 1, 6) and ref_accels
        (N, 3) what it tracks (None: nothing known to track)."""
        t0 = time.perf_counter()
        if x0 is None or refs is None:
            return self._fallback(x0, refs, ref_accels, "no state" if x0 is None else "no reference")
        warm, candidate_cost = self._candidate(x0, refs, ref_accels)
        duals = None
        if warm is not None and self._plan_duals is not None:
            duals = self.qp.shift_duals(self._plan_duals)
        sol = self.qp.solve(x0, refs, ref_accels, self.u_prev, yaw_rad, warm, duals)
        if not sol.ok or sol.inputs is None or sol.states is None:
            out = self._fallback(x0, refs, ref_accels, sol.status)
            out.solve_ms = sol.solve_ms
            return out
        info: dict = {
            "status": sol.status,
            "iterations": sol.iterations,
            "solve_ms": sol.solve_ms,
            "cost": sol.cost,
            "candidate_cost": candidate_cost,
            "input_mps2": sol.inputs[0].tolist(),
        }
        if self._last_cost is not None:
            increase = sol.cost > self._last_cost + COST_ABS_TOL + self.cost_rel_tol * self._last_cost
            self.cost_checks += 1
            self.cost_increases += int(increase)
            info["cost_previous"] = self._last_cost
            info["cost_increase"] = bool(increase)
        self._last_cost = sol.cost
        self._plan_inputs, self._plan_states, self._plan_age = sol.inputs, sol.states, 0
        self._plan_nu = sol.inputs - ref_accels
        self._plan_duals = sol.duals
        self.u_prev = sol.inputs[0].copy()
        info["agent_ms"] = (time.perf_counter() - t0) * 1e3  # the whole step: bounds, rows, solve, check
        return AgentStep(sol.inputs[0].copy(), None, sol.solve_ms, sol.states[1:, :3].copy(), info)

    def _candidate(self, x0, refs, ref_accels) -> tuple[np.ndarray | None, float]:
        """The shifted previous plan + one terminal-law step (error coordinates) as a warm start,
        and its cost from x0 (NaN: no previous plan)."""
        if self._plan_nu is None or self._plan_age != 0:
            return None, math.nan
        n = len(self._plan_nu)
        nu = np.vstack([self._plan_nu[1:], np.zeros((1, 3))])
        inputs = nu + ref_accels
        states = rollout(self.model, x0, inputs[:-1])
        inputs[-1] = ref_accels[-1] + self.model.k @ (states[n - 1] - refs[n - 1])
        states = np.vstack([states, self.model.a @ states[-1] + self.model.b @ inputs[-1]])
        return self.qp.pack(states, inputs), plan_cost(self.model, states, inputs, refs, ref_accels)

    def _fallback(self, x0, refs, ref_accels, status: str) -> AgentStep:
        self._last_cost = None  # no optimum this step: the next one starts a new chain of checks
        self._plan_age += 1
        env = self.qp.env
        info = {"status": status}
        if self._plan_inputs is not None and self._plan_age < len(self._plan_inputs):
            u, kind = self._plan_inputs[self._plan_age].copy(), "previous_plan"
        elif x0 is not None and refs is not None:
            u = ref_accels[0] + self.model.k @ (np.asarray(x0, float) - refs[0])
            kind = "terminal_law"
        else:
            u, kind = np.zeros(3), "hold"
        du = env.max_input_change_mps2
        u = np.clip(u, self.u_prev - du, self.u_prev + du)
        u = np.clip(u, env.input_low_mps2, env.input_high_mps2)
        self.u_prev = u.copy()
        return AgentStep(u, kind, 0.0, None, info)
