"""What the mmpc planner keeps of each vehicle between its updates: its held command and its plan.

All plans are made on the GCS, so every vehicle's plan is known to every other (Zhao's optional
plan broadcast, docs/methods/zhao2012_mpc_ch1-4.md section 5).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Plan:
    """One solved plan: the predicted states at the times `grid` and the inputs between them."""

    t_s: float  # when it was made (= grid[0])
    grid: np.ndarray  # (N+1,) times of the planned points
    x: np.ndarray  # (N+1, 2d) planned states [p; v], x[0] the measured state
    u: np.ndarray  # (N, d) planned commands (positions)
    down_m: float  # the commanded down coordinate (2-D planning)

    def covers(self, t_s: float) -> bool:
        """Is t_s within the plan (from its start to before its last point)?"""
        return self.t_s <= t_s < self.grid[-1]

    @property
    def positions(self) -> np.ndarray:
        """(N+1, d) planned positions."""
        return self.x[:, : self.x.shape[1] // 2]


@dataclass
class VehicleState:
    """One vehicle as the planner knows it between its updates."""

    held_ned_m: np.ndarray | None = None  # the command it flies until its next update
    last_plan: Plan | None = None  # its last solved plan (drawn on the dashboard)
    plan_in_force: bool = False  # False once a hold or a bad reference has dropped it
    sensed: set[str] = field(default_factory=set)  # obstacle ids it has sensed (still in the mission)
    fell_back: bool = False  # its last update was a fallback (it is not avoiding anyone)
    # the non-robust variant's vehicle once a solve failed: it holds this command for good
    stopped_ned_m: np.ndarray | None = None

    @property
    def plan(self) -> Plan | None:
        """The plan it flies (and the others predict it by), or None."""
        return self.last_plan if self.plan_in_force else None

    def adopt(self, plan: Plan) -> None:
        self.last_plan, self.plan_in_force = plan, True

    def drop_plan(self) -> None:
        self.plan_in_force = False
