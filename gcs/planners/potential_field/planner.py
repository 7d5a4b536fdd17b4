"""Potential-field formation planner of Liao, Dong, Lin, Teo, Wang (MED 2014).

Method note: docs/methods/liao2014_potential_field.md. Equation numbers below are the paper's.

Cascade, evaluated for the whole team at once (arrays of shape (n, 3), row i = vehicle i):
- outer loop (15): desired velocity = K_f * dV/dp_i, gradient descent (K_f < 0) on
  V = V^f + V^a + V^t (7)-(14);
- inner loop (17): acceleration that drives each velocity error to consensus and to zero;
- yaw (24): first-order consensus of the yaws on the virtual leader's yaw.

The avoidance coefficient uses the REPULSIVE sign (method note §3.2): the printed (16) lacks a
minus and would pull vehicles together. Saturation to the Table I limits is a project choice
(method note §3.8): vectors are scaled, so their direction is kept.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from gcs.planners.base import (
    FormationReference,
    Limits,
    Planner,
    PlannerContext,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.potential_field.config import PotentialFieldConfig
from vehicles.frames import wrap_angle_rad

GRAVITY_MPS2 = 9.81
# Below this separation p_i - p_j has no usable direction (coincident vehicles).
_COINCIDENT_M = 1e-9
_NORTH = np.array([1.0, 0.0, 0.0])


_DEFAULT = PotentialFieldConfig.model_fields  # the one declaration of the gains' defaults (25)
# Table I limits, where the mission sets none. A 0.3 rad tilt limit caps the horizontal
# acceleration of a quad at g tan(0.3).
TABLE_I_MAX_SPEED_MPS = 5.0
TABLE_I_MAX_TILT_RAD = 0.3
TABLE_I_MAX_YAW_RATE_RADPS = 1.8


@dataclass(frozen=True)
class PotentialFieldGains:
    """What the equations use: the config's gains (25) and the saturation limits (Table I, or the
    mission's). K_f, K_v are the scalars k in K = k I_3."""

    k_f: float = _DEFAULT["k_f"].default
    k_v: float = _DEFAULT["k_v"].default
    k_psi: float = _DEFAULT["k_psi"].default
    eps_a: float = _DEFAULT["eps_a"].default
    rho_a_m: float = _DEFAULT["rho_a_m"].default
    r_a_m: float = _DEFAULT["r_a_m"].default
    max_speed_mps: float = TABLE_I_MAX_SPEED_MPS
    max_accel_mps2: float = GRAVITY_MPS2 * math.tan(TABLE_I_MAX_TILT_RAD)
    max_yaw_rate_radps: float = TABLE_I_MAX_YAW_RATE_RADPS

    @classmethod
    def of(cls, config: PotentialFieldConfig, limits: Limits | None = None) -> PotentialFieldGains:
        """The config's gains, saturated at the mission's limits where it sets them."""
        table, limits = cls(), limits or Limits()
        return cls(
            k_f=config.k_f, k_v=config.k_v, k_psi=config.k_psi, eps_a=config.eps_a,
            rho_a_m=config.rho_a_m, r_a_m=config.r_a_m,
            max_speed_mps=table.max_speed_mps if limits.max_speed_mps is None else limits.max_speed_mps,
            max_accel_mps2=table.max_accel_mps2
            if limits.max_tilt_rad is None
            else GRAVITY_MPS2 * math.tan(limits.max_tilt_rad),
            max_yaw_rate_radps=table.max_yaw_rate_radps
            if limits.max_yaw_rate_radps is None
            else limits.max_yaw_rate_radps,
        )  # fmt: skip

    def __post_init__(self) -> None:
        # The paper's stability results need negative definite gains and 0 < eps_a < 1, rho_a < R_a.
        if not (self.k_f < 0 and self.k_v < 0 and self.k_psi < 0):
            raise ValueError("k_f, k_v, k_psi must be negative")
        if not (0.0 < self.eps_a < 1.0 and 0.0 < self.rho_a_m < self.r_a_m):
            raise ValueError("need 0 < eps_a < 1 and 0 < rho_a_m < r_a_m")
        if min(self.max_speed_mps, self.max_accel_mps2, self.max_yaw_rate_radps) <= 0:
            raise ValueError("limits must be positive")


# ---------------------------------------------------------------------------------------------
# Graph (1)-(5)


def laplacian(adjacency: np.ndarray) -> np.ndarray:
    """L_G of (4) from the 0/1 weights omega_ij of (5): L_ij = -w_ij, L_ii = sum_k w_ik."""
    a = np.asarray(adjacency, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or not np.array_equal(a, a.T):
        raise ValueError("adjacency must be a square symmetric matrix (undirected graph)")
    if np.any(np.diag(a) != 0):
        raise ValueError("adjacency must have a zero diagonal")
    return np.diag(a.sum(axis=1)) - a


def complete_graph(n: int) -> np.ndarray:
    """Adjacency of the complete graph on n vehicles (every UAV hears every other)."""
    return np.ones((n, n)) - np.eye(n)


# ---------------------------------------------------------------------------------------------
# Potentials (8)-(14), for tests and diagnostics


def formation_potential(positions_ned_m, slots_ned_m, adjacency) -> float:
    """V^f of (8)-(9)."""
    e = np.asarray(positions_ned_m, float) - np.asarray(slots_ned_m, float)
    rel = e[:, None, :] - e[None, :, :]  # p_i - p_j - (p_fi - p_fj)
    v_ij = 0.5 * np.sum(rel * rel, axis=2)
    return float(0.5 * np.sum(np.asarray(adjacency, float) * v_ij))


def avoidance_potential(positions_ned_m, gains: PotentialFieldGains) -> float:
    """V^a of (10)-(11). Discontinuous at d = R_a: jumps from 0 to eps_a."""
    d, inside = _separations(np.asarray(positions_ned_m, float), gains)[1:]
    v_ij = gains.eps_a ** ((gains.rho_a_m - d[inside]) / (gains.rho_a_m - gains.r_a_m))
    return float(0.5 * np.sum(v_ij))


def leader_potential(
    positions_ned_m, slots_ned_m, leader_position_ned_m, leader_slot_ned_m, leader_access
) -> float:
    """V^t of (12)-(14)."""
    err = _leader_errors(positions_ned_m, slots_ned_m, leader_position_ned_m, leader_slot_ned_m)
    return float(np.sum(np.asarray(leader_access, float) * 0.5 * np.sum(err * err, axis=1)))


# ---------------------------------------------------------------------------------------------
# Outer loop (15)-(16)


def avoidance_gradient(positions_ned_m, gains: PotentialFieldGains) -> np.ndarray:
    """sum_{j in D_i} alpha_ij (p_i - p_j): the avoidance part of the braces of (15), = dV^a/dp_i.

    D_i (6) is every other vehicle within R_a, graph neighbour or not. alpha_ij is (16) with the
    repulsive sign: eps_a^((rho_a - d)/(rho_a - R_a)) ln(eps_a) / (d (R_a - rho_a)) < 0.
    Coincident vehicles (d ~ 0) get a deterministic direction: the later one in the list is
    pushed north, the earlier south (antisymmetric, so they separate).
    """
    p = np.asarray(positions_ned_m, float)
    diff, d, inside = _separations(p, gains)
    # alpha_ij * d_ij is finite at d = 0 (it is the slope of V^a_ij); multiply it by a unit vector.
    slope = np.zeros_like(d)
    slope[inside] = (
        gains.eps_a ** ((gains.rho_a_m - d[inside]) / (gains.rho_a_m - gains.r_a_m))
        * math.log(gains.eps_a)
        / (gains.r_a_m - gains.rho_a_m)
    )
    coincident = d < _COINCIDENT_M
    unit = diff / np.where(coincident, 1.0, d)[:, :, None]
    if np.any(coincident & inside):
        order = np.arange(len(p))
        tie = np.sign(order[:, None] - order[None, :])  # +1 if i after j
        unit[coincident] = (tie[:, :, None] * _NORTH)[coincident]
    return np.einsum("ij,ijk->ik", slope, unit)


def potential_gradient(
    positions_ned_m,
    slots_ned_m,
    leader_position_ned_m,
    leader_slot_ned_m,
    adjacency,
    leader_access,
    gains: PotentialFieldGains,
) -> np.ndarray:
    """The braces of (15) = dV/dp_i for V of (7); the unsaturated velocity law is k_f times this."""
    p = np.asarray(positions_ned_m, float)
    e = p - np.asarray(slots_ned_m, float)
    formation = laplacian(adjacency) @ e  # sum_j w_ij [p_i - p_j - (p_fi - p_fj)]
    c = np.asarray(leader_access, float)[:, None]
    leader = c * _leader_errors(p, slots_ned_m, leader_position_ned_m, leader_slot_ned_m)
    return formation + leader + avoidance_gradient(p, gains)


def desired_velocities(
    positions_ned_m,
    slots_ned_m,
    leader_position_ned_m,
    leader_slot_ned_m,
    adjacency,
    leader_access,
    gains: PotentialFieldGains,
) -> np.ndarray:
    """Desired velocities p_dot_ri of (15), each scaled down to at most max_speed_mps."""
    grad = potential_gradient(
        positions_ned_m,
        slots_ned_m,
        leader_position_ned_m,
        leader_slot_ned_m,
        adjacency,
        leader_access,
        gains,
    )
    return _limit_norm(gains.k_f * grad, gains.max_speed_mps)


# ---------------------------------------------------------------------------------------------
# Inner loop (17) and yaw (24)


def inner_loop_accelerations(
    velocities_ned_mps, desired_velocities, adjacency, leader_access, gains: PotentialFieldGains
) -> np.ndarray:
    """Acceleration commands of (17): K_v (L_G + C_f) (p_dot - p_dot_r), then saturated.

    Horizontal part scaled to max_accel_mps2 (tilt limit); vertical part clipped to the same bound.
    """
    err = np.asarray(velocities_ned_mps, float) - np.asarray(desired_velocities, float)
    lc = laplacian(adjacency) + np.diag(np.asarray(leader_access, float))
    acc = gains.k_v * (lc @ err)
    acc[:, :2] = _limit_norm(acc[:, :2], gains.max_accel_mps2)
    acc[:, 2] = np.clip(acc[:, 2], -gains.max_accel_mps2, gains.max_accel_mps2)
    return acc


def yaw_rates(yaws_rad, leader_yaw_rad, adjacency, leader_access, gains: PotentialFieldGains) -> np.ndarray:
    """Yaw-rate references of (24), every angle difference wrapped to (-pi, pi], clipped to the limit."""
    psi = np.asarray(yaws_rad, float)
    neighbours = np.sum(np.asarray(adjacency, float) * wrap_angles_rad(psi[:, None] - psi[None, :]), axis=1)
    to_leader = np.array([wrap_angle_rad(y - leader_yaw_rad) for y in psi])
    rate = gains.k_psi * (neighbours + np.asarray(leader_access, float) * to_leader)
    return np.clip(rate, -gains.max_yaw_rate_radps, gains.max_yaw_rate_radps)


def wrap_angles_rad(angles_rad) -> np.ndarray:
    """Array form of vehicles.frames.wrap_angle_rad (same (-pi, pi] convention), for pairwise terms."""
    return np.pi - np.mod(np.pi - np.asarray(angles_rad, float), 2.0 * np.pi)


# ---------------------------------------------------------------------------------------------
# Planner


class PotentialFieldPlanner(Planner):
    """Runs (15), (17), (24) for the whole team each step and returns velocity+acceleration+yaw-rate.

    The team's limits are the fleet's tightest (the mission's `limits:`), else Table I's.
    A vehicle missing from `observations` (link lost) gets no command for that step and is left out
    of everybody else's sums: its row and column of the graph and its c_i are dropped, exactly as if
    it were not in the team. This may disconnect the graph or leave nobody hearing the leader for
    that step; the law still evaluates, the others just keep the shape among themselves.
    """

    Config = PotentialFieldConfig
    FALLBACKS = ()  # a closed-form law: nothing to fall back from

    def __init__(self, context: PlannerContext, config: PotentialFieldConfig) -> None:
        vehicle_ids = context.vehicle_ids
        n = len(vehicle_ids)
        index = {vid: k for k, vid in enumerate(vehicle_ids)}
        adjacency = np.zeros((n, n))
        for a, b in config.edge_list(vehicle_ids):
            if a not in index or b not in index or a == b:
                raise ValueError(f"bad graph edge {[a, b]!r}")
            adjacency[index[a], index[b]] = adjacency[index[b], index[a]] = 1.0
        if config.leader_access is not None:
            unknown = set(config.leader_access) - set(index)
            if unknown:
                raise ValueError(f"leader_access names unknown vehicles {sorted(unknown)}")
        self.vehicle_ids = list(vehicle_ids)
        self.gains = PotentialFieldGains.of(config, context.fleet_limits())
        self.adjacency = adjacency
        weights = config.leader_weights(vehicle_ids)
        self.leader_access = np.array([weights[vid] for vid in vehicle_ids], float)
        self.rate_hz = float(config.rate_hz)
        self.last_info = PlannerStepInfo()
        lap = laplacian(self.adjacency)
        if len(set(self.vehicle_ids)) != n:
            raise ValueError("vehicle ids must be unique")
        # Assumption 1 and (13): connected graph, c_i >= 0 with sum c_i > 0.
        if n > 0 and np.linalg.matrix_rank(lap) != n - 1:
            raise ValueError("communication graph must be connected (Assumption 1)")
        if np.any(self.leader_access < 0) or (n > 0 and self.leader_access.sum() <= 0):
            raise ValueError("leader_access must be >= 0 with a positive sum (13)")

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        active = [k for k, vid in enumerate(self.vehicle_ids) if vid in observations]
        ids = [self.vehicle_ids[k] for k in active]
        missing = [vid for vid in self.vehicle_ids if vid not in observations]
        if not ids:
            self.last_info = PlannerStepInfo(0.0, {"active": 0, "missing": missing})
            return {}
        obs = [observations[vid] for vid in ids]
        p = np.array([o.position_ned_m for o in obs], dtype=float)
        v = np.array([o.velocity_ned_mps for o in obs], dtype=float)
        psi = np.array([o.yaw_rad for o in obs], dtype=float)
        slots = np.array([reference.slots_ned_m[vid] for vid in ids], dtype=float)
        adj = self.adjacency[np.ix_(active, active)]
        c = self.leader_access[active]

        t0 = time.perf_counter()
        v_r = desired_velocities(
            p, slots, reference.leader_position_ned_m, reference.leader_slot_ned_m, adj, c, self.gains
        )
        acc = inner_loop_accelerations(v, v_r, adj, c, self.gains)
        rate = yaw_rates(psi, reference.leader_yaw_rad, adj, c, self.gains)
        solve_ms = (time.perf_counter() - t0) * 1e3

        self.last_info = PlannerStepInfo(solve_ms, {"active": len(ids), "missing": missing})
        return {
            vid: SetpointCommand(
                velocity_ned_mps=v_r[k], acceleration_ned_mps2=acc[k], yaw_rate_radps=float(rate[k])
            )
            for k, vid in enumerate(ids)
        }


# ---------------------------------------------------------------------------------------------
# helpers


def _separations(p: np.ndarray, gains: PotentialFieldGains):
    """p_i - p_j (n,n,3), d_ij (n,n), and the mask j in D_i of (6) (d_ij <= R_a, j != i)."""
    diff = p[:, None, :] - p[None, :, :]
    d = np.linalg.norm(diff, axis=2)
    inside = d <= gains.r_a_m
    np.fill_diagonal(inside, False)
    return diff, d, inside


def _leader_errors(positions_ned_m, slots_ned_m, leader_position_ned_m, leader_slot_ned_m) -> np.ndarray:
    """p_i - p_v - (p_fi - p_fv) of (14), one row per vehicle."""
    return (
        np.asarray(positions_ned_m, float)
        - np.asarray(leader_position_ned_m, float)
        - (np.asarray(slots_ned_m, float) - np.asarray(leader_slot_ned_m, float))
    )


def _limit_norm(vectors: np.ndarray, max_norm: float) -> np.ndarray:
    """Scale each row down to norm <= max_norm, keeping its direction."""
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors * np.minimum(1.0, max_norm / np.maximum(norm, 1e-300))
