"""The constraints of hold_mpc's QP at every fine step, and their robust tightening (5.11)-(5.12).

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2.4 (the problem), §10.4-10.5 (the speed
octagon, the tilt bound, the target set Q_f, the tightening law). The envelope is the planner's
own bounds, capped by the mission's limits where it sets tighter ones; the margins
sum_{j<t} |c' L_j E| w (gcs.planners.tightening) shrink every bound along the horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gcs.planners.base import Limits
from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.model import NX, HoldModel, input_limits
from gcs.planners.tightening import tightening_margins
from vehicles.quadcopter import QuadParams

MAX_TILT_RAD = 0.35  # |phi|, |theta| (project choice: a plan the bottom layer can fly)
# Q_f also bounds the model's tilt and tilt rate (project choice, method note §10.4).
TERMINAL_INDEX = [0, 1, 2, 3, 4, 5, 6, 7, 9, 10]
TERMINAL_TILT_RAD = 0.15
TERMINAL_RATE_RADPS = 1.5
# The horizontal speed limit as the inscribed regular octagon of its circle: face normals.
_OCTAGON_DEG = (0.0, 45.0, 90.0, 135.0)


@dataclass(frozen=True)
class Envelope:
    """What one vehicle's plans may ask: the config's speed limits and the planner's tilt bound,
    each capped by the mission's limit where that is tighter, and the airframe's input bounds."""

    max_horizontal_speed_mps: float
    max_vertical_speed_mps: float
    max_tilt_rad: float
    input_limits: np.ndarray  # |dT|, |tau_phi|, |tau_theta|, |tau_psi|

    @classmethod
    def of(cls, config: HoldMpcConfig, params: QuadParams, limits: Limits | None = None) -> Envelope:
        limits = limits or Limits()
        return cls(
            _capped(config.max_horizontal_speed_mps, limits.max_speed_mps),
            config.max_vertical_speed_mps,
            _capped(MAX_TILT_RAD, limits.max_tilt_rad),
            input_limits(params),
        )


def _capped(bound: float, mission_limit: float | None) -> float:
    return bound if mission_limit is None or mission_limit >= bound else float(mission_limit)


def speed_and_tilt_rows() -> np.ndarray:
    """(7, 12): the octagon's four two-sided rows v . n_k, then vD, phi, theta."""
    rows = []
    for deg in _OCTAGON_DEG:
        c = np.zeros(NX)
        c[3], c[4] = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        rows.append(c)
    for i in (5, 6, 7):  # vD, phi, theta
        c = np.zeros(NX)
        c[i] = 1.0
        rows.append(c)
    return np.array(rows)


class TightenedConstraints:
    """The bounds of every constraint row and their tightening margins over the longest horizon.

    Refuses (ValueError) a disturbance bound that empties the tightened speed/tilt/input limits
    or (variable horizon) the target set Q_f.
    """

    def __init__(self, config: HoldMpcConfig, envelope: Envelope, model: HoldModel) -> None:
        self.state_rows = speed_and_tilt_rows()
        oct_bound = envelope.max_horizontal_speed_mps * math.cos(math.pi / 8.0)
        tilt = envelope.max_tilt_rad
        self.state_limits = np.array([oct_bound] * 4 + [envelope.max_vertical_speed_mps, tilt, tilt])
        self.input_limits = envelope.input_limits
        self.max_steps = steps = config.max_steps
        w = np.full(3, config.disturbance_mps2)
        a_cl, e = model.a_cl, model.e
        self._state_margins = tightening_margins(self.state_rows, a_cl, e, w, steps)
        self._error_margins = tightening_margins(np.eye(6, NX), a_cl, e, w, steps)
        self._terminal_margins = tightening_margins(np.eye(NX)[TERMINAL_INDEX], a_cl, e, w, steps)
        self._terminal_half_widths = np.array(
            [config.target_position_m] * 3
            + [config.target_velocity_mps] * 3
            + [TERMINAL_TILT_RAD] * 2
            + [TERMINAL_RATE_RADPS] * 2
        )
        self._input_margins = tightening_margins(model.k_tight, a_cl, e, w, steps)
        if np.any(self._state_margins[-1] >= self.state_limits) or np.any(
            self._input_margins[-1] >= self.input_limits
        ):
            raise ValueError("disturbance_mps2 is too large: the tightened speed/tilt/input limits are empty")
        if not config.conventional:
            self.terminal_box(steps)  # refuses an empty target set at once

    def state_margin(self, j: int) -> np.ndarray:
        return self._state_margins[min(j, self.max_steps)]

    def input_margin(self, j: int) -> np.ndarray:
        return self._input_margins[min(j, self.max_steps)]

    def terminal_box(self, t_steps: int) -> np.ndarray:
        """Half-widths of Q_f tightened by the margins at t_steps (TERMINAL_INDEX order)."""
        m_t = self._terminal_margins[min(t_steps, self.max_steps)]
        box = self._terminal_half_widths - m_t
        if np.any(box <= 0.0):
            raise ValueError(
                f"the target set Q_f is empty after tightening over {t_steps} steps (margins "
                f"{np.round(m_t, 3).tolist()}): raise target_position_m / target_velocity_mps, lower "
                "disturbance_mps2 or max_horizon_blocks"
            )
        return box

    def position_margins(self) -> np.ndarray:
        """(max_steps+1, 3): per-axis position margins (for obstacle rows)."""
        return self._error_margins[:, :3]
