"""Formation laws side by side from batch-simulator runs: how fast they settle, how well they
track, how much their command chatters (Chen & Deng 2023 claims 5-8; method note
docs/methods/chen2023_leader_follower.md section 9.6).

`fly_law(mission, law=...)` flies the mission in the batch simulator with its planner's section
changed as asked and logs every setpoint. The figures, per follower, worst follower reported:
- settle_s: the report's formation_error_settle_s (into the mission's formation_error_tolerance_m
  band, and in it to the end);
- rms_m / max_m: the report's slot_error_rms_m / slot_error_max_m after steady_state_settle_s;
- chattering_mps3: the total variation per second of the acceleration command's feedback part,
  sum |(u_k - a_ref_k) - (u_k-1 - a_ref_k-1)| / T over the same steady window, a_ref the
  leader's reference acceleration every law feeds forward (on the helix it turns at 3 m/s^3
  whatever the law, and would hide the differences); command_tv_mps3 the same of u itself;
- mean_gain_mps2: the mean switching gain rho_hat over the window (0 for the PID).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.mission.schema import Mission
from gcs.sim.batch import simulate


@dataclass(frozen=True, slots=True)
class LawFigures:
    law: str
    settle_s: float
    rms_m: float
    max_m: float
    chattering_mps3: float
    command_tv_mps3: float
    mean_gain_mps2: float


def with_changes(mission: Mission, planner: dict[str, Any] | None = None, **top: Any) -> Mission:
    """The mission with its planner section updated by `planner` and top-level sections replaced
    by `top` (e.g. environment={...}), validated again."""
    data = mission.model_dump()
    if planner:
        data["planner"] = {**data["planner"], **planner}
    data.update(top)
    return Mission.model_validate(data)


def _total_variation_per_s(t_s: np.ndarray, values: np.ndarray) -> float:
    if len(t_s) < 2:
        return math.nan
    return float(np.sum(np.linalg.norm(np.diff(values, axis=0), axis=1)) / (t_s[-1] - t_s[0]))


def fly_law(mission: Mission, **planner: Any) -> tuple[LawFigures, dict]:
    """Fly `mission` with its planner section updated by `planner` (e.g. law="pid"); the figures
    (module docstring) and the run's metrics."""
    mission = with_changes(mission, planner)
    log: dict[str, list] = {}

    def record(t_s, commands, reference, info) -> None:
        a_ref = np.asarray(reference.leader_acceleration_ned_mps2, float)
        for vid, cmd in commands.items():
            if vid in info.extra and cmd.acceleration_ned_mps2 is not None:
                gain = float(np.mean(info.extra[vid]["rho_hat_mps2"]))
                log.setdefault(vid, []).append(
                    (t_s, np.asarray(cmd.acceleration_ned_mps2, float), a_ref, gain)
                )

    _, metrics = simulate(mission, on_step=record)
    settle = mission.criteria.steady_state_settle_s
    chattering, tv, gains = [], [], []
    for rows in log.values():
        t = np.array([r[0] for r in rows])
        keep = t >= settle
        u = np.array([r[1] for r in rows])[keep]
        a_ref = np.array([r[2] for r in rows])[keep]
        chattering.append(_total_variation_per_s(t[keep], u - a_ref))
        tv.append(_total_variation_per_s(t[keep], u))
        gains.append(float(np.mean([r[3] for r, k in zip(rows, keep, strict=True) if k])))
    figures = LawFigures(
        law=mission.planner.law,  # type: ignore[attr-defined]
        settle_s=float(metrics["formation_error_settle_s"]),
        rms_m=float(metrics["slot_error_rms_m"]),
        max_m=float(metrics["slot_error_max_m"]),
        chattering_mps3=max(chattering, default=math.nan),
        command_tv_mps3=max(tv, default=math.nan),
        mean_gain_mps2=max(gains, default=math.nan),
    )
    return figures, metrics
