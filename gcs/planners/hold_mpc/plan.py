"""What a hold_mpc update produces: the plan a vehicle flies and the report of the search.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §10.8 (what the planner streams and reports).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.planners.hold_mpc.model import GRAVITY_MPS2, NU, NX, POS

# One QP of an update: (phase, blocks, solve_ms, iterations, status); phase "fixed"
# (conventional), "start" (first scan), "shift" (H_prev - 1), "near" ({1, 2, 3}), "rescan".
SearchLogEntry = tuple[str, int, float, int, str]


@dataclass
class Plan:
    """One MPC solution: fine states x_0..x_T (x_0 = the state it started from) and inputs."""

    t0_s: float
    step_s: float
    states: np.ndarray  # (T+1, 12)
    inputs: np.ndarray  # (blocks, 4)
    block_steps: int
    horizon_blocks: int
    cost: float
    source: str = "mpc"  # "mpc" | "terminal_law" | "hold"
    qp: Any = None  # the HorizonQp that made it and its duals (the next update's warm start)
    duals: np.ndarray | None = None

    @property
    def end_s(self) -> float:
        return self.t0_s + (len(self.states) - 1) * self.step_s

    def acceleration_at(self, t_s: float, mass_kg: float) -> np.ndarray:
        """The model's acceleration (a_N = -g theta, a_E = g phi, a_D = -dT / m) at t_s."""
        x = self.state_at(t_s)
        k = int(math.floor((t_s - self.t0_s) / self.step_s)) // max(self.block_steps, 1)
        thrust = self.inputs[min(max(k, 0), len(self.inputs) - 1), 0] if len(self.inputs) else 0.0
        return np.array([-GRAVITY_MPS2 * x[7], GRAVITY_MPS2 * x[6], -thrust / mass_kg])

    def state_at(self, t_s: float) -> np.ndarray:
        """Linear interpolation between fine steps; the last state after the end."""
        s = (t_s - self.t0_s) / self.step_s
        if s <= 0.0:
            return self.states[0].copy()
        k = int(math.floor(s))
        if k >= len(self.states) - 1:
            return self.states[-1].copy()
        f = s - k
        return (1.0 - f) * self.states[k] + f * self.states[k + 1]


def hold_plan(t_s: float, step_s: float, position_ned_m: np.ndarray) -> Plan:
    """Hold the given position (the last fallback)."""
    x = np.zeros(NX)
    x[POS] = position_ned_m
    return Plan(t_s, step_s, x[None, :], np.zeros((1, NU)), 1, 0, float("nan"), "hold")


@dataclass
class SolveReport:
    ok: bool
    plan: Plan | None
    solve_ms: float
    solves: int
    candidates: list[int] = field(default_factory=list)
    full_search: bool = False
    status: str = ""
    log: list[SearchLogEntry] = field(default_factory=list)  # every QP of the update

    def merged_after(self, first: SolveReport) -> SolveReport:
        """This report with the time, solves and candidates of an earlier one of the same update."""
        self.solve_ms += first.solve_ms
        self.solves += first.solves
        self.candidates = first.candidates + self.candidates
        return self
