"""Choosing hold_mpc's horizon H (§2.3) without solving a QP for every H at every update.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2.3 and §10.9 (the search and its iteration
caps). Theorem 2's candidate H_prev - 1 only; near the slot (H_prev <= 2) {H_prev - 1, H_prev,
H_prev + 1}, the smallest J wins. At the start, and when no candidate is feasible, a scan for the
shortest feasible H from a lower bound upwards (bisecting when there is no obstacle, where
feasibility is taken as monotone in H; one block at a time with obstacles).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.constraints import Envelope
from gcs.planners.hold_mpc.model import GRAVITY_MPS2, POS
from gcs.planners.hold_mpc.plan import SolveReport

# Iteration caps: Theorem 2's candidate H_prev - 1 and the conventional MPC's one QP get
# FULL_ITER; every other candidate and every scan probe PROBE_ITER, and a capped candidate loses.
FULL_ITER = 1000
PROBE_ITER = 300

# (phase, horizons, iteration caps) -> the report of the cheapest feasible plan among them.
SolveCandidates = Callable[[str, Sequence[int], Sequence[int]], SolveReport]


def shortest_possible_horizon(
    config: HoldMpcConfig, envelope: Envelope, x0: np.ndarray, leader_pos, leader_vel, offset
) -> int:
    """A lower bound on the feasible H: the follower closes on the target box (which moves at
    the leader's velocity) at most at the speed limit plus the leader's speed, and ends slowed
    to the box's velocity at most at g tan(tilt limit) (that last phase costs at least
    v_max / (2 a_max) more than cruising through it); shorter horizons need not be tried."""
    err = np.abs(x0[POS] - (leader_pos + offset)) - config.target_position_m
    v_l = np.abs(leader_vel)
    a_max = GRAVITY_MPS2 * math.tan(envelope.max_tilt_rad)
    d_h = float(np.hypot(max(err[0], 0.0), max(err[1], 0.0)))
    v_h = envelope.max_horizontal_speed_mps
    t_h = d_h / (v_h + float(np.hypot(v_l[0], v_l[1])))
    if d_h > v_h * v_h / (2.0 * a_max):
        t_h += v_h / (2.0 * a_max)
    t_v = max(err[2], 0.0) / (envelope.max_vertical_speed_mps + v_l[2])
    block_s = config.block_steps * config.model_step_s
    return int(min(max(1, math.floor(max(t_h, t_v) / block_s)), config.max_horizon_blocks))


@dataclass
class HorizonSearch:
    """The search's memory between updates: the last H (None: search everything next time) and
    the H the last rescan found (near the slot the rescans come out at much the same H)."""

    max_blocks: int
    h_prev: int | None = None
    rescan_guess: int | None = None

    def start(self, solve: SolveCandidates, lo: int, obstacle_free: bool) -> SolveReport:
        """The first update (or after a failed one): scan from the lower bound `lo`, the longest
        horizon probed first (the cheap QP), then bisected back."""
        report = self.scan(solve, "start", lo, PROBE_ITER, obstacle_free, guess=self.max_blocks)
        if not report.ok:  # nothing solved within the probe cap: the full cap, once
            report = self.scan(solve, "start", lo, FULL_ITER, obstacle_free).merged_after(report)
        return report

    def follow(self, solve: SolveCandidates, obstacle_free: bool) -> SolveReport:
        """Theorem 2's candidate H_prev - 1 (its shifted plan is feasible) gets the full cap; near
        the slot (H_prev <= 2) also its neighbours, capped: a capped candidate simply loses."""
        h = self.h_prev
        assert h is not None
        thesis = max(h - 1, 1)
        cand = {h - 1, h, h + 1} if h <= 2 else {thesis}
        phase = "near" if h <= 2 else "shift"
        candidates = sorted(c for c in cand if 1 <= c <= self.max_blocks)
        caps = [FULL_ITER if c == thesis else PROBE_ITER for c in candidates]
        report = solve(phase, candidates, caps)
        if not report.ok:
            # No candidate (a disturbance outside W, a leader that turned, an obstacle in the
            # way): search the longer horizons, capped.
            lo = max(candidates) + 1
            again = self.scan(
                solve, "rescan", lo, PROBE_ITER, obstacle_free, self.rescan_guess, compare=False
            )
            report = again.merged_after(report)
            if not report.ok:  # nothing within the probe cap: the full cap, once
                report = self.scan(solve, "rescan", lo, FULL_ITER, obstacle_free).merged_after(report)
            if report.ok:
                assert report.plan is not None
                self.rescan_guess = report.plan.horizon_blocks
        return report

    def record(self, report: SolveReport) -> None:
        self.h_prev = report.plan.horizon_blocks if report.ok and report.plan is not None else None

    def scan(
        self,
        solve: SolveCandidates,
        phase: str,
        lo: int,
        cap: int,
        obstacle_free: bool,
        guess: int | None = None,
        compare: bool = True,
    ) -> SolveReport:
        """Search H = lo, lo + 1, ... up to max_blocks for the first feasible H, then compare it
        with H + 1 by cost J, every QP capped at `cap` iterations. Without obstacles feasibility
        is taken as monotone in H (a longer horizon can always arrive later; project assumption)
        and the search gallops (lo, lo+1, lo+3, lo+7, ...) and bisects back; with obstacles it is
        not (the slot may pass through one), so it steps one block at a time. `guess` (no
        obstacles): probed first, then bisected back from if feasible; if infeasible the gallop
        goes on above it."""
        hi = self.max_blocks
        total_ms, n, tried = 0.0, 0, []
        feasible: dict[int, SolveReport] = {}

        def probe(h: int) -> bool:
            nonlocal total_ms, n
            r = solve(phase, [h], [cap])
            total_ms += r.solve_ms
            n += r.solves
            tried.append(h)
            if r.ok:
                feasible[h] = r
            return r.ok

        first = None
        if lo <= hi:
            gallop = obstacle_free
            a, h, step = lo - 1, lo, 1
            searching = True
            if gallop and guess is not None and lo < guess <= hi:
                if probe(guess):
                    first, searching = guess, False
                else:
                    a, h, searching = guess, guess + 1, guess < hi
            while searching:
                if probe(h):
                    first = h
                    break
                a = h
                if h >= hi:
                    break
                h = min(h + step, hi)
                if gallop:
                    step *= 2
            if first is not None and gallop:
                while first - a > 1:  # bisect back between the last infeasible and first feasible
                    mid = (a + first) // 2
                    if probe(mid):
                        first = mid
                    else:
                        a = mid
        if first is None:
            return SolveReport(False, None, total_ms, n, tried, True, "infeasible at every horizon")
        if compare and first + 1 <= hi and first + 1 not in feasible:
            probe(first + 1)
        best = min(feasible.values(), key=lambda r: r.plan.cost if r.plan is not None else math.inf)
        return SolveReport(True, best.plan, total_ms, n, tried, True, "solved")
