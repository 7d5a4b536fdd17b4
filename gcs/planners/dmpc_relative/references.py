"""What each UAV's QP tracks over its horizon: the leader's reference line, a follower's neighbours.

Method note: docs/methods/dmpc_relative_sensing_2022.md sections 2.2 (the neighbourhood state
estimation model) and 3 (Assumption 1, the two costs).
- Leader (the only UAV that knows the reference): the reference line over the horizon (the
  mission's leader.trajectory: its state now, integrated through the sampled model at the
  line's accelerations in mid-step), or, without a trajectory, extrapolated from the current
  reference at constant acceleration.
- Follower i: for each in-neighbour j it has the relative measurement r = p_j - p_i,
  r' = v_j - v_i (sensed, optionally noisy) and its own state. Neighbour estimate (the
  paper's chain position -> velocity -> acceleration): p_j = p_i + r, v_j = v_i + r', a_j the
  derivative of successive v_j estimates, low-pass filtered (time constant
  acceleration_filter_s). Over the horizon j is predicted at constant a_j (no plans are
  exchanged). The follower's reference is the mean over its neighbours of p_j + (slot_i -
  slot_j), v_j and a_j: sum_j |x_i - x_j - d_ij|^2 is, up to a constant, N_i |x_i - mean|^2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class RelativeMeasurement:
    """What follower i senses of neighbour j: relative position and velocity (NED)."""

    neighbour_id: str
    position_m: np.ndarray  # p_j - p_i
    velocity_mps: np.ndarray  # v_j - v_i


@dataclass(frozen=True, slots=True)
class NeighbourEstimate:
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray
    acceleration_ned_mps2: np.ndarray


class NeighbourEstimator:
    """One follower's running estimate of one neighbour from its relative measurements."""

    def __init__(self, filter_time_constant_s: float) -> None:
        self.filter_s = float(filter_time_constant_s)
        self._t_s: float | None = None
        self._v: np.ndarray | None = None
        self._a = np.zeros(3)

    def reset(self) -> None:
        self._t_s, self._v, self._a = None, None, np.zeros(3)

    def update(
        self, t_s: float, own_position: np.ndarray, own_velocity: np.ndarray, meas: RelativeMeasurement
    ) -> NeighbourEstimate:
        p = np.asarray(own_position, float) + meas.position_m
        v = np.asarray(own_velocity, float) + meas.velocity_mps
        if self._t_s is not None and self._v is not None and t_s > self._t_s:
            dt = t_s - self._t_s
            raw = (v - self._v) / dt
            alpha = dt / (self.filter_s + dt)
            self._a = self._a + alpha * (raw - self._a)
        self._t_s, self._v = t_s, v
        return NeighbourEstimate(p, v, self._a.copy())


def constant_acceleration(
    position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray, horizon_steps: int, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """States [p; v] at k = 0..N (N + 1, 6) and accelerations at k = 0..N-1 (N, 3) of a point
    moving at constant acceleration."""
    s = np.arange(horizon_steps + 1)[:, None] * dt_s
    p = position[None, :] + velocity[None, :] * s + 0.5 * acceleration[None, :] * s * s
    v = velocity[None, :] + acceleration[None, :] * s
    return np.hstack([p, v]), np.tile(acceleration, (horizon_steps, 1))


def follower_references(
    estimates: list[tuple[NeighbourEstimate, np.ndarray]], horizon_steps: int, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The follower's reference from its neighbours: `estimates` are (estimate of j, desired
    offset d_ij = slot_i - slot_j) pairs; the mean of the neighbour-implied targets."""
    states = np.zeros((horizon_steps + 1, 6))
    accels = np.zeros((horizon_steps, 3))
    for est, offset in estimates:
        s, a = constant_acceleration(
            est.position_ned_m + offset, est.velocity_ned_mps, est.acceleration_ned_mps2, horizon_steps, dt_s
        )
        states += s
        accels += a
    return states / len(estimates), accels / len(estimates)


def leader_references(
    t_s: float, horizon_steps: int, dt_s: float, reference, trajectory=None
) -> tuple[np.ndarray, np.ndarray]:
    """The leader's reference line over the horizon: the trajectory sampled at t + k dt (exact),
    or the current reference (position, velocity, acceleration) at constant acceleration."""
    if trajectory is not None:
        # From the line's state now, at its accelerations at the middle of each step: a reference
        # the sampled error model (18) follows exactly (zero-order hold), within
        # jerk T^2 / 24 of the line per step.
        accels = np.array(
            [trajectory.acceleration_ned_mps2(t_s + (k + 0.5) * dt_s) for k in range(horizon_steps)]
        )
        p = np.asarray(trajectory.position_ned_m(t_s), float)
        v = np.asarray(trajectory.velocity_ned_mps(t_s), float)
        states = [np.concatenate([p, v])]
        for a in accels:
            p, v = p + dt_s * v + 0.5 * dt_s * dt_s * a, v + dt_s * a
            states.append(np.concatenate([p, v]))
        return np.array(states), accels
    p = np.asarray(reference.leader_position_ned_m, float)
    v = np.asarray(getattr(reference, "leader_velocity_ned_mps", np.zeros(3)), float)
    a = np.asarray(getattr(reference, "leader_acceleration_ned_mps2", np.zeros(3)), float)
    return constant_acceleration(p, v, a, horizon_steps, dt_s)


def finite(*arrays) -> bool:
    return all(a is not None and bool(np.all(np.isfinite(np.asarray(a, float)))) for a in arrays)


def add_noise(meas: RelativeMeasurement, rng: np.random.Generator, sigma_m: float, sigma_mps: float):
    """The measurement with white Gaussian noise (drawn every time, from the planner's seeded rng)."""
    if sigma_m <= 0 and sigma_mps <= 0:
        return meas
    noise = rng.standard_normal(6)
    return RelativeMeasurement(
        meas.neighbour_id,
        meas.position_m + sigma_m * noise[:3],
        meas.velocity_mps + sigma_mps * noise[3:],
    )
