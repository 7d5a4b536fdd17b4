"""The pair between the mission's NED frame and the wingman's velocity frame (Zhao 2012 (3.1)).

Method note: docs/methods/zhao2012_mpc_ch1-4.md sections 2.1-2.3. What the pair MPC reads and
what the planner draws: the measurement (x, y, speeds, courses) from two observations, the
nominal separation (x_bar, y_bar) from the formation's slots, and the predicted NED paths of the
leader (its autopilot model (3.13)-(3.14) under its commands) and of each wingman.
A speed below MIN_COURSE_SPEED_MPS has no course (a vehicle on the ground, a hovering quad): the
measurement is then refused, since (3.1) needs the velocity frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gcs.planners.base import FormationReference, VehicleObservation
from gcs.planners.pair_mpc.config import PairMpcConfig
from gcs.planners.pair_mpc.mpc import PairMeasurement
from vehicles.frames import wrap_angle_rad as wrap_rad  # (-pi, pi]

MIN_COURSE_SPEED_MPS = 0.5  # below this the course (velocity frame) is undefined


def pair_measurement(wing: VehicleObservation, leader: VehicleObservation) -> PairMeasurement | None:
    """(3.1)'s frame from two observations: None when either has no course or is not finite.
    Course = atan2(v_e, v_n), speed = horizontal ground speed; (x, y) = the leader's horizontal
    position relative to the wingman, in the wingman's velocity frame."""
    wp, wv = np.asarray(wing.position_ned_m, float), np.asarray(wing.velocity_ned_mps, float)
    lp, lv = np.asarray(leader.position_ned_m, float), np.asarray(leader.velocity_ned_mps, float)
    if not (
        np.all(np.isfinite(wp))
        and np.all(np.isfinite(wv))
        and np.all(np.isfinite(lp))
        and np.all(np.isfinite(lv))
    ):
        return None
    vw = math.hypot(wv[0], wv[1])
    vl = math.hypot(lv[0], lv[1])
    if vw < MIN_COURSE_SPEED_MPS or vl < MIN_COURSE_SPEED_MPS:
        return None
    psi_w = math.atan2(wv[1], wv[0])
    psi_l = math.atan2(lv[1], lv[0])
    dn, de = lp[0] - wp[0], lp[1] - wp[1]
    c, s = math.cos(psi_w), math.sin(psi_w)
    return PairMeasurement(c * dn + s * de, -s * dn + c * de, vw, vl, psi_w, psi_l)


def nominal_separation(
    reference: FormationReference, wing_id: str, leader_id: str
) -> tuple[float, float, float] | None:
    """(x_bar, y_bar, slot down offset) from the rotated slots, or None if a slot is missing.
    wingman slot - leader slot = (-x_bar, -y_bar) in the formation frame; slots_ned_m are rotated
    by leader_yaw_rad, so they are rotated back by it."""
    slots = getattr(reference, "slots_ned_m", None) or {}
    if wing_id not in slots or leader_id not in slots:
        return None
    rel = np.asarray(slots[wing_id], float) - np.asarray(slots[leader_id], float)
    yaw = float(reference.leader_yaw_rad)
    c, s = math.cos(yaw), math.sin(yaw)
    fwd = c * rel[0] + s * rel[1]
    right = -s * rel[0] + c * rel[1]
    return -fwd, -right, float(rel[2])


def predict_leader_path(
    position_ned_m: Sequence[float] | np.ndarray,
    speed_mps: float,
    heading_rad: float,
    cmd: tuple[float, float],
    config: PairMpcConfig,
) -> np.ndarray:
    """(N2+1, 3) NED path of the leader under its commands, (3.13)-(3.14) integrated exactly per
    sample for the speed and heading lags (trapezoidal position)."""
    dt, n2 = config.sample_time_s, config.horizon_steps
    av = math.exp(-dt / config.tau_v_s)
    ap = math.exp(-dt / config.tau_psi_s)
    out = np.empty((n2 + 1, 3))
    n, e, d = (float(v) for v in position_ned_m)
    v, psi = speed_mps, heading_rad
    out[0] = (n, e, d)
    for i in range(n2):
        v1 = cmd[0] + (v - cmd[0]) * av
        psi1 = psi + wrap_rad(cmd[1] - psi) * (1.0 - ap)
        n += 0.5 * dt * (v * math.cos(psi) + v1 * math.cos(psi1))
        e += 0.5 * dt * (v * math.sin(psi) + v1 * math.sin(psi1))
        v, psi = v1, psi1
        out[i + 1] = (n, e, d)
    return out


def wingman_path(leader_path: np.ndarray, obs: VehicleObservation, predicted: np.ndarray) -> np.ndarray:
    """Wingman NED path = leader path - R(psi_W) [x, y] (first point: where it is), from the MPC's
    predicted absolute (x, y, psi_W)."""
    out = np.empty_like(leader_path)
    out[0] = np.asarray(obs.position_ned_m, float)
    x, y, psi = predicted[:, 0], predicted[:, 1], predicted[:, 2]
    c, s = np.cos(psi), np.sin(psi)
    out[1:, 0] = leader_path[1:, 0] - (c * x - s * y)
    out[1:, 1] = leader_path[1:, 1] - (s * x + c * y)
    out[1:, 2] = out[0, 2]
    return out
