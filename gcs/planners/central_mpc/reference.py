"""What central_mpc reads from the mission at each step: the measured fleet state and the
formation equilibrium x^e, u^e it steers to (docs/methods/zhao2012_mpc_ch1-4.md §3.6, (4.13)).

Each group's members sit at target + slot_i - slot of the group's origin (its leader's slot, or
the virtual leader's); vehicles in no group hold their slot behind the mission's virtual leader;
a vehicle without a slot (or whose group leader has none) holds where it is. For a virtual
leader moving at v the equilibrium slides, p^e_t = p^e_0 + v t dt, and u^e = p^e + lag v per
axis (the position loop's steady lag). A vehicle with a non-finite observation is treated as
missing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gcs.planners.base import FormationReference, VehicleObservation
from gcs.planners.central_mpc.cost import GroupKey
from gcs.planners.central_mpc.model import FleetModel


@dataclass(frozen=True)
class Measurement:
    """The stacked state x_0 (nx,) with the last valid observation where one is missing, the
    indices of the vehicles flown this step, the ids of bad observations, and each flown
    vehicle's measured down (index -> m)."""

    x0: np.ndarray
    flown: list[int]
    bad: list[str]
    down_m: dict[int, float]


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """x^e (N+1, nx), u^e (N, nu), the groups as the cost sees them, each vehicle's down (M,)."""

    xe: np.ndarray
    ue: np.ndarray
    groups: GroupKey
    down_m: np.ndarray


def measured_state(
    vehicle_ids: list[str], observations: dict[str, VehicleObservation], x_last: np.ndarray, dims: int
) -> Measurement:
    d, ns = dims, 2 * dims
    x0 = x_last.copy()
    flown, bad, down = [], [], {}
    for k, vid in enumerate(vehicle_ids):
        obs = observations.get(vid)
        if obs is None:
            continue
        try:
            p = np.asarray(obs.position_ned_m, dtype=float).reshape(3)
            v = np.asarray(obs.velocity_ned_mps, dtype=float).reshape(3)
        except (TypeError, ValueError):
            bad.append(vid)
            continue
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            bad.append(vid)
            continue
        x0[k * ns : k * ns + d] = p[:d]
        x0[k * ns + d : (k + 1) * ns] = v[:d]
        down[k] = p[2]
        flown.append(k)
    return Measurement(x0, flown, bad, down)


def formation_equilibrium(
    model: FleetModel,
    vehicle_ids: list[str],
    reference: FormationReference,
    flown: list[int],
    x_last: np.ndarray,
    down_meas: np.ndarray,
) -> Equilibrium | None:
    """The equilibrium of this step; None when the reference is malformed or not finite for a
    flown vehicle. x_last: the last measured state (holding vehicles without a slot),
    down_meas: each vehicle's last measured down (NaN: none)."""
    try:
        return _equilibrium(model, vehicle_ids, reference, flown, x_last, down_meas)
    except (AttributeError, TypeError, ValueError, KeyError):
        return None


def _equilibrium(
    model: FleetModel,
    vehicle_ids: list[str],
    reference: FormationReference,
    flown: list[int],
    x_last: np.ndarray,
    down_meas: np.ndarray,
) -> Equilibrium | None:
    m, d, n_h, ns = model.vehicles, model.dims, model.horizon, model.state_size
    index = {vid: k for k, vid in enumerate(vehicle_ids)}
    leader_pos = np.asarray(reference.leader_position_ned_m, dtype=float).reshape(3)
    leader_slot = np.asarray(reference.leader_slot_ned_m, dtype=float).reshape(3)
    lead_vel = np.asarray(getattr(reference, "leader_velocity_ned_mps", np.zeros(3)), float).reshape(3)
    if not np.all(np.isfinite(lead_vel)):
        lead_vel = np.zeros(3)
    groups = tuple(getattr(reference, "groups", ()) or ())
    slots = reference.slots_ned_m
    anchor = np.full((m, 3), np.nan)  # equilibrium position at t = 0
    assigned = np.zeros(m, dtype=bool)
    vel = np.zeros((m, 3))
    keyed = []
    seen = set()
    for g in groups:
        members = tuple(v for v in g.member_ids if v in index)
        keyed.append((g.leader_id, members))
        target = np.asarray(g.target_ned_m, dtype=float).reshape(3)
        moving = g.leader_id is None and np.allclose(target, leader_pos)
        origin = slots.get(g.leader_id) if g.leader_id is not None else leader_slot
        for vid in members:
            seen.add(vid)
            slot = slots.get(vid)
            if slot is None or origin is None:
                continue
            anchor[index[vid]] = target + np.asarray(slot, float) - np.asarray(origin, float)
            assigned[index[vid]] = True
            if moving:
                vel[index[vid]] = lead_vel
    # vehicles in no group: each its own group behind the virtual leader
    for vid in vehicle_ids:
        if vid in seen:
            continue
        keyed.append((None, (vid,)))
        slot = slots.get(vid)
        if slot is not None:
            anchor[index[vid]] = leader_pos + np.asarray(slot, float) - leader_slot
            assigned[index[vid]] = True
            vel[index[vid]] = lead_vel
    x_held = x_last.reshape(m, ns)
    for k in range(m):
        if not assigned[k]:  # no slot (or its group leader has none): hold where it is
            anchor[k, :d] = x_held[k, :d]
            anchor[k, d:] = down_meas[k] if np.isfinite(down_meas[k]) else 0.0
            vel[k] = 0.0
    if not np.all(np.isfinite(anchor[flown])):
        return None
    steps = np.arange(n_h + 1)[:, None, None] * model.sample_time_s
    p_e = anchor[None, :, :d] + steps * vel[None, :, :d]  # (N+1, M, d)
    xe = np.concatenate([p_e, np.broadcast_to(vel[None, :, :d], p_e.shape)], axis=2).reshape(n_h + 1, -1)
    ue = (p_e[:n_h] + model.lag_s * vel[None, :, :d]).reshape(n_h, -1)
    down = anchor[:, 2] + 0.0
    return Equilibrium(xe, ue, tuple(keyed), down)
