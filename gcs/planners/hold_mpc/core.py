"""The optimization core of hold_mpc: one follower's MPC update from its full 12-state x0.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2 (the problem), §10 (how it is solved). Built
for one airframe (its QuadParams) and the mission's limits; it keeps one HorizonQp per (horizon,
obstacle count), set up once, and warm-starts each from the plan being flown. The horizon choice
is gcs.planners.hold_mpc.search; the fallback laws are gcs.planners.hold_mpc.fallback.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np

from gcs.obstacles import Prism, Shape, as_prism
from gcs.planners.base import Limits
from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.constraints import Envelope, TightenedConstraints
from gcs.planners.hold_mpc.fallback import held_terminal_law_start, terminal_law_plan, terminal_law_steps
from gcs.planners.hold_mpc.horizon_qp import HorizonQp
from gcs.planners.hold_mpc.miqp_solve import solve_with_binaries
from gcs.planners.hold_mpc.model import NU, NX, Q_DIAG, R_DIAG, HoldModel
from gcs.planners.hold_mpc.plan import Plan, SearchLogEntry, SolveReport
from gcs.planners.hold_mpc.references import (
    Halfspaces,
    obstacle_rows,
    reference_path,
    safe_references,
    slot_references,
)
from gcs.planners.hold_mpc.search import FULL_ITER, HorizonSearch, shortest_possible_horizon
from vehicles.quadcopter import QuadParams


@dataclass(frozen=True)
class _Update:
    """What one MPC update plans from: the state, the leader's prediction, the slot offset, the
    obstacles (their prisms and halfspaces)."""

    x0: np.ndarray
    leader_pos: np.ndarray
    leader_vel: np.ndarray
    offset: np.ndarray
    t0_s: float
    prisms: tuple[Prism, ...]
    obstacles: tuple[Halfspaces, ...]


class HoldMpc:
    """One follower on the linear model of its airframe; full 12-state x0 given (for tests on the
    linear model, and under HoldMpcPlanner, which fills the attitude states in)."""

    def __init__(self, config: HoldMpcConfig, params: QuadParams, limits: Limits | None = None) -> None:
        self.config = config
        self.params = params
        self.envelope = Envelope.of(config, params, limits)
        self.model = HoldModel.build(params, config.model_step_s, config.block_steps)
        self.limits = TightenedConstraints(config, self.envelope, self.model)
        self._qps: dict[tuple[int, int], HorizonQp] = {}
        self.search = HorizonSearch(config.max_horizon_blocks)
        self.last_plan: Plan | None = None
        self._log: list[SearchLogEntry] = []
        self.real_time = False  # set by the planner: the MIQP's wall-time limit only when racing the clock
        self.miqp_counters: dict[str, int] = {}  # obstacle_method miqp: what the planner reports

    # The model and the constraints, as the tests and the linear loops use them.
    @property
    def a(self) -> np.ndarray:
        return self.model.a

    @property
    def b(self) -> np.ndarray:
        return self.model.b

    @property
    def e(self) -> np.ndarray:
        return self.model.e

    @property
    def k_tight(self) -> np.ndarray:
        return self.model.k_tight

    @property
    def state_rows(self) -> np.ndarray:
        return self.limits.state_rows

    @property
    def input_limits(self) -> np.ndarray:
        return self.limits.input_limits

    def state_margin(self, j: int) -> np.ndarray:
        return self.limits.state_margin(j)

    # problems --------------------------------------------------------------------------------
    def problem(self, blocks: int, n_obstacles: int) -> HorizonQp:
        key = (blocks, n_obstacles)
        qp = self._qps.get(key)
        if qp is None:
            qp = HorizonQp(self.model, self.limits, self.config, blocks, n_obstacles)
            self._qps[key] = qp
        return qp

    def prebuild(self, n_obstacles: int = 0) -> None:
        """Build (set up) the QP of every horizon the search can ask for, for n_obstacles
        obstacles, so that no MPC update pays an OSQP setup (about 5-20 ms per horizon)."""
        c = self.config
        horizons = [c.max_steps] if c.conventional else range(1, c.max_horizon_blocks + 1)
        for h in horizons:
            self.problem(h, n_obstacles)

    def cost(self, states: np.ndarray, inputs: np.ndarray, refs: np.ndarray, blocks: int) -> float:
        """J of (5.7) with the time term (variable horizon) or the terminal cost (conventional)."""
        c = self.config
        err = states - refs
        stage = float(np.sum(err[:-1] ** 2 * Q_DIAG)) + c.block_steps * float(np.sum(inputs**2 * R_DIAG))
        if c.conventional:
            return stage + float(err[-1] @ self.model.p_terminal @ err[-1])
        return c.time_weight * blocks + stage

    def references(self, t_steps: int, leader_pos, leader_vel, offset, obstacles=()) -> np.ndarray:
        """x_l + D at every fine step (T+1, 12), pushed out of the obstacles (halfspaces)."""
        c = self.config
        refs = slot_references(t_steps, c.model_step_s, leader_pos, leader_vel, offset)
        return safe_references(refs, obstacles, c.target_position_m, c.model_step_s)

    # the update ------------------------------------------------------------------------------
    def solve(
        self,
        x0,
        leader_pos,
        leader_vel,
        offset,
        t0_s: float = 0.0,
        obstacles: Sequence[Shape] = (),
    ) -> SolveReport:
        """One MPC update from the full model state x0 (12,). obstacles: gcs.obstacles Prism or
        Cylinder shapes, already inflated by their margins."""
        c = self.config
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            return SolveReport(False, None, 0.0, 0, status="bad state")
        leader_pos = np.asarray(leader_pos, float)
        leader_vel = np.asarray(leader_vel, float)
        offset = np.asarray(offset, float)
        if not (
            np.all(np.isfinite(leader_pos))
            and np.all(np.isfinite(leader_vel))
            and np.all(np.isfinite(offset))
        ):
            return SolveReport(False, None, 0.0, 0, status="bad reference")
        prisms = tuple(as_prism(o) for o in obstacles)
        update = _Update(
            x0, leader_pos, leader_vel, offset, t0_s, prisms, tuple(p.halfspaces() for p in prisms)
        )
        solve = partial(self._solve_candidates, update)
        self._log = []
        if c.conventional:
            report = solve("fixed", [c.max_steps], [FULL_ITER])
        elif self.search.h_prev is None:
            lo = shortest_possible_horizon(c, self.envelope, x0, leader_pos, leader_vel, offset)
            report = self.search.start(solve, lo, obstacle_free=not prisms)
        else:
            report = self.search.follow(solve, obstacle_free=not prisms)
        report.log = self._log
        self.search.record(report)
        if report.ok:
            self.last_plan = report.plan
        return report

    def _solve_candidates(
        self, update: _Update, phase: str, candidates: Sequence[int], caps: Sequence[int]
    ) -> SolveReport:
        """Solve the QP of each candidate horizon (each capped at its iteration count); the
        feasible one of least J wins."""
        c = self.config
        best: Plan | None = None
        total_ms, n, status = 0.0, 0, ""
        for blocks, cap in zip(candidates, caps, strict=True):
            qp = self.problem(blocks, len(update.obstacles))
            refs = self.references(
                qp.t_steps, update.leader_pos, update.leader_vel, update.offset, update.obstacles
            )
            obs_rows = []
            if update.obstacles:
                path = reference_path(
                    self.last_plan, update.x0, refs, update.t0_s, c.model_step_s, update.prisms
                )
                obs_rows = obstacle_rows(update.x0, path, update.obstacles, self.limits.position_margins())
            warm = self._warm_start(qp, update.x0, update.t0_s, refs, phase)
            qp.set_max_iter(cap)
            sol = qp.solve(update.x0, refs, obs_rows, warm)
            if c.obstacle_method == "miqp" and update.obstacles:
                speed = max(c.max_horizontal_speed_mps, c.max_vertical_speed_mps)
                limit_s = c.miqp_time_limit_s if self.real_time else None
                margins = self.limits.position_margins()
                sol = solve_with_binaries(
                    qp, update.x0, update.obstacles, obs_rows, margins, sol,
                    (speed, c.model_step_s, c.miqp_max_nodes, limit_s), self.miqp_counters,
                )  # fmt: skip
            status = sol.status
            self._log.append((phase, blocks, sol.solve_ms, sol.iterations, status))
            total_ms += sol.solve_ms
            n += 1
            xs, u = sol.states, sol.inputs
            if xs is None or u is None:
                continue
            j = self.cost(xs, u, refs, blocks)
            if best is None or j < best.cost:
                best = Plan(
                    update.t0_s, c.model_step_s, xs, u, c.block_steps, blocks, j, qp=qp, duals=qp.last_y
                )
        return SolveReport(best is not None, best, total_ms, n, list(candidates), status=status)

    def _warm_start(
        self, qp: HorizonQp, x0: np.ndarray, t0_s: float, refs: np.ndarray, phase: str
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """The previous plan shifted to now, truncated or padded (last input/state) to qp's size:
        [U_0..U_{H-1}; X_0..X_H] with X_b the shifted plan's state at the start of block b.
        Without a plan (and in a rescan): the terminal law's path towards the slot, its input held
        over each block (dynamically consistent, so ADMM starts on the equality rows). Duals: the
        previous plan's, shifted the same way (each row takes the dual of the same constraint one
        block later); zero where there is none."""
        plan = self.last_plan
        if plan is None or phase == "rescan":
            x_warm = held_terminal_law_start(self.model, self.limits.input_limits, x0, refs, qp.blocks, qp.nb)
            return x_warm, None
        shift_blocks = int(round((t0_s - plan.t0_s) / (plan.step_s * plan.block_steps)))
        u = plan.inputs[shift_blocks:] if shift_blocks < len(plan.inputs) else plan.inputs[-1:]
        if len(u) == 0:
            u = np.zeros((1, NU))
        u = np.vstack([u, np.repeat(u[-1:], max(0, qp.blocks - len(u)), axis=0)])[: qp.blocks]
        shift = shift_blocks * plan.block_steps
        idx = np.minimum(shift + qp.nb * np.arange(qp.blocks + 1), len(plan.states) - 1)
        xb = plan.states[idx].copy()
        xb[0] = x0
        y = None
        if plan.duals is not None and isinstance(plan.qp, HorizonQp):
            new_rows, old_rows = qp.dual_map(plan.qp, shift_blocks)
            y = np.zeros(qp.m)
            y[new_rows] = plan.duals[old_rows]
        return np.concatenate([u.ravel(), xb.ravel()]), y

    def terminal_law_plan(
        self, x0, leader_pos, leader_vel, offset, t0_s: float, obstacles: Sequence[Halfspaces] = ()
    ) -> Plan | None:
        """The fallback law's plan towards the slot pushed out of the obstacles (halfspaces); None
        when it would enter one (gcs.planners.hold_mpc.fallback.terminal_law_plan)."""
        refs = self.references(terminal_law_steps(self.config), leader_pos, leader_vel, offset, obstacles)
        return terminal_law_plan(self.model, self.limits.input_limits, self.config, x0, refs, t0_s, obstacles)

    def reset(self) -> None:
        self.search = HorizonSearch(self.config.max_horizon_blocks)
        self.last_plan = None
