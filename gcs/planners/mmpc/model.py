"""mmpc's prediction model, terminal ingredients and stability checks (Zhao 2012 ch. 4).

The model (4.15) is the position-command quad of gcs.planners.quad_model (state [p; v], input the
commanded position), at the sample time Ts and, for the first predicted step, over however many
slots the vehicle holds its command. Each cost shape (a leader, or a wingman with n neighbours)
has its periodic-LQ terminal cost P and law K (B-2), checked against Remark 4, and the
tightening margins of the disturbance reach set (Richards & How, gcs.planners.tightening).
The fleet's periodic LQ over the schedule is checked at construction (B-5).
Method note: docs/methods/zhao2012_mpc_ch1-4.md sections 3.2-3.7.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.periodic_lq import fleet_model, fleet_periodic_lq, robust_spectral_radius, vehicle_lq
from gcs.planners.quad_model import position_command_model
from gcs.planners.terminal_set import TerminalSet, maximal_invariant_set
from gcs.planners.tightening import tightening_margins

# Role keys: the number of cost neighbours of a wingman; a leader (it flies to its target) has none.
LEADER_ROLE = 0


@dataclass
class PredictionModel:
    """(A, B) of the position-command model at Ts, and over a first step of `gap_slots` slots
    (the first predicted step lasts until the vehicle's next update: its command is held that
    long; = Ts for round robin and synchronous; under (1,2,1,3) 0.2 s for the leader and 0.4 s
    for the wingmen, where a 0.3 s first step would let the wingmen overshoot the speed limit)."""

    config: MmpcConfig
    a: np.ndarray = field(init=False)
    b: np.ndarray = field(init=False)
    _by_gap: dict[int, tuple[np.ndarray, np.ndarray]] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        c = self.config
        self.a, self.b = position_command_model(c.sample_time_s, c.dims, c.horizontal, c.vertical)

    @property
    def dims(self) -> int:
        return self.config.dims

    @property
    def nx(self) -> int:
        return 2 * self.config.dims

    def over_slots(self, gap_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) over gap_slots * slot_s, cached."""
        hit = self._by_gap.get(gap_slots)
        if hit is None:
            c = self.config
            hit = position_command_model(gap_slots * c.slot_s, c.dims, c.horizontal, c.vertical)
            self._by_gap[gap_slots] = hit
        return hit


@dataclass
class Role:
    """Terminal ingredients of one cost shape (leader, or wingman with n neighbours)."""

    stage_weight: float
    p_term: np.ndarray  # terminal cost P in error coordinates
    k: np.ndarray  # terminal law u = u_e + K (x - x_e)
    lpos: np.ndarray  # (N, d, q): position rows of L_j D, j = 0..N-1, for the tightening margins
    margin_v: np.ndarray  # (N+1,) velocity-box margin per predicted point
    margin_axis: np.ndarray  # (N+1, d) position margin per axis per predicted point
    terminal_set: TerminalSet  # (4.9) in the error x - x_e: where the law K keeps the speed box

    def face_margin(self, w_bound: np.ndarray, normal: np.ndarray, point: int) -> float:
        """How much a face row h' p >= b at predicted point `point` is tightened: the support of
        the disturbance reach set R_point in the direction of the normal."""
        if not np.any(w_bound):
            return 0.0
        return float(sum(np.abs(normal @ self.lpos[j]) @ w_bound for j in range(point)))


def disturbance_input(model: PredictionModel) -> np.ndarray:
    """D: the disturbance on each planned position axis ([I; 0]), or on the command (B)."""
    d = model.dims
    if model.config.disturbance_channel == "position":
        return np.vstack([np.eye(d), np.zeros((d, d))])
    return model.b


def disturbance_bound(config: MmpcConfig) -> np.ndarray:
    """|w| per axis per sample; zero for the non-robust variant (no tightening)."""
    return np.full(config.dims, config.disturbance_m if config.robust else 0.0)


def build_roles(model: PredictionModel, w_bound: np.ndarray) -> tuple[dict[int, Role], float]:
    """Every role (LEADER_ROLE, then wingmen with 1..neighbours neighbours) and the worst
    robust spectral radius of their terminal laws (Remark 4: must be < 1, else ValueError)."""
    c, a, b, d, nx, n = model.config, model.a, model.b, model.dims, model.nx, model.config.horizon_steps
    d_mat = disturbance_input(model)
    r_eye = c.input_weight * np.eye(d)
    roles: dict[int, Role] = {}
    robust_rho = 0.0
    weights = [(LEADER_ROLE, c.target_weight)] + [
        (k, k * c.formation_weight) for k in range(1, c.neighbours + 1)
    ]
    for key, weight in weights:
        p, k = vehicle_lq(a, b, weight * np.eye(nx), r_eye)
        rho = robust_spectral_radius(a, b, k, c.uncertainty)
        if rho >= 1.0:
            name = "leader" if key == LEADER_ROLE else f"wingman with {key} neighbours"
            raise ValueError(f"terminal law of the {name} fails Remark 4: rho = {rho:.3f} >= 1")
        robust_rho = max(robust_rho, rho)
        acl = a + b @ k
        lpos, lj = [], np.eye(nx)
        for _j in range(n):
            lpos.append((lj @ d_mat)[:d])
            lj = acl @ lj
        vel_rows = np.hstack([np.zeros((d, d)), np.eye(d)])
        pos_rows = np.hstack([np.eye(d), np.zeros((d, d))])
        mv = tightening_margins(vel_rows, acl, d_mat, w_bound, n).max(axis=1)
        ma = tightening_margins(pos_rows, acl, d_mat, w_bound, n)
        # (4.9): inside the speed box tightened at x_N, robust to what is left of the disturbance
        # after the horizon (L_N D w), the closed loop of the terminal law (Richards and How)
        box = np.full(2 * d, c.max_speed_mps - mv[n])
        o_set = maximal_invariant_set(acl, np.vstack([vel_rows, -vel_rows]), box, lj @ d_mat, w_bound)
        roles[key] = Role(weight, p, k, np.array(lpos), mv, ma, o_set)
    return roles, robust_rho


def fleet_stability(
    config: MmpcConfig, vehicle_ids: list[str], schedule: tuple[str, ...], vehicle_robust_rho: float
) -> dict[str, float]:
    """(B-5) on the multiplexed fleet at the slot period, chain graph (i -> i-1, i-2), vehicle 0
    leads: the monodromy's spectral radius must be < 1 (else ValueError). Skipped for the
    synchronous scheme and fleets over 8 vehicles (the fleet matrix grows with the fleet)."""
    out = {"vehicle_robust_rho": vehicle_robust_rho}
    if config.synchronous or len(vehicle_ids) > 8:
        return out
    a1, b1 = position_command_model(config.slot_s, config.dims, config.horizontal, config.vertical)
    model = fleet_model(a1, b1, len(vehicle_ids))
    edges = tuple((i, j) for i in range(1, len(vehicle_ids)) for j in (i - 1, i - 2) if j >= 0)
    sched = tuple(vehicle_ids.index(v) for v in schedule)
    lq = fleet_periodic_lq(
        model, sched, (0,), edges, config.target_weight, config.formation_weight,
        config.input_weight, config.input_weight,
    )  # fmt: skip
    if lq.spectral_radius >= 1.0:
        raise ValueError(f"schedule {schedule}: periodic LQ monodromy radius {lq.spectral_radius:.4f} >= 1")
    out["monodromy_rho"] = lq.spectral_radius
    return out
