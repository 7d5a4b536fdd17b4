"""What a wingman flies when its pair MPC gives no plan (Zhao 2012 ch. 3, project choices).

Method note: docs/methods/zhao2012_mpc_ch1-4.md section 2.8 (the terminal equilibrium). A solve
fails when the QP is infeasible, the solver has trouble, a measurement is NaN or the leader is
lost; the wingman then flies, in this order:
1. "previous_plan": the next move of the last successful plan (at most Nu - 1 such steps);
2. "terminal_law": match the leader's commands (the equilibrium the terminal set describes),
   moved there within the rate limits and the speed envelope;
3. "hold": repeat the last command (when the leader's commands are not finite).
"""

from __future__ import annotations

import numpy as np

from gcs.planners.pair_mpc.config import PairMpcConfig
from vehicles.frames import wrap_angle_rad as wrap_rad  # (-pi, pi]

FALLBACKS = ("previous_plan", "terminal_law", "hold")

Command = tuple[float, float]  # (speed m/s, heading rad)


def terminal_law(wing_cmd_prev: Command, leader_cmd: Command, config: PairMpcConfig) -> Command:
    """Fallback 2: move the wingman's commands toward the leader's (the terminal equilibrium),
    within the rate limits and the speed envelope."""
    dv = min(max(leader_cmd[0] - wing_cmd_prev[0], -config.max_delta_speed_mps), config.max_delta_speed_mps)
    dpsi = min(
        max(wrap_rad(leader_cmd[1] - wing_cmd_prev[1]), -config.max_delta_heading_rad),
        config.max_delta_heading_rad,
    )
    v = wing_cmd_prev[0] + dv
    if config.max_speed_mps is not None:
        v = min(v, config.max_speed_mps)
    if config.min_speed_mps is not None:
        v = max(v, config.min_speed_mps)
    return v, wrap_rad(wing_cmd_prev[1] + dpsi)


def fallback_command(
    plan: np.ndarray | None,
    plan_index: int,
    last_command: Command | None,
    leader_cmd: Command,
    leader_cmd_usable: bool,
    config: PairMpcConfig,
) -> tuple[Command | None, str]:
    """(the command, the fallback kind) of the first fallback that applies. plan: the absolute
    commands of the last good plan (Nu, 2), plan_index its next unused move (the caller advances
    it on "previous_plan"). The command is None when nothing is known: no plan, no command sent
    yet and no usable leader command."""
    if plan is not None and plan_index < len(plan):
        return (float(plan[plan_index, 0]), float(plan[plan_index, 1])), "previous_plan"
    if leader_cmd_usable:
        base = last_command if last_command is not None else leader_cmd
        return terminal_law(base, leader_cmd, config), "terminal_law"
    return last_command, "hold"
