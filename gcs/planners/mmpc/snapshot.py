"""What every solve of one mmpc slot sees of the fleet, and the trajectories it plans against.

One snapshot per slot (synchronous: every vehicle solves from the same one): the groups and
slots of the reference, every observed vehicle's state, its cost neighbours (Zhao section 4.4,
section 4.6 item 6) and the other vehicles' predicted trajectories (their latest plans, else their
held commands). Also the reference paths the convexification picks faces and separation axes
from. Method note: docs/methods/zhao2012_mpc_ch1-4.md sections 3.5-3.6 and 5.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from gcs.planners.base import ActiveObstacle, FormationReference, Group, VehicleObservation
from gcs.planners.mmpc.model import PredictionModel, Role
from gcs.planners.mmpc.state import Plan, VehicleState


class CostNeighbours(NamedTuple):
    """The neighbours a wingman's formation cost is on, and whether its range rows (4.12) are."""

    ids: list[str]
    range_rows: bool


NO_NEIGHBOURS = CostNeighbours([], False)


@dataclass
class Snapshot:
    """Groups, slots and every observed vehicle's state [p; v] (first d axes) at one slot."""

    groups: tuple[Group, ...]
    group_of: dict[str, Group]
    slots: dict[str, np.ndarray]
    states: dict[str, np.ndarray]
    leader_slot: np.ndarray
    obstacles: tuple[ActiveObstacle, ...]
    # (vehicle, first-step slots) -> its predicted trajectory on that time grid
    predictions: dict[tuple[str, int], np.ndarray] = field(default_factory=dict)
    # (group leader, members) -> wingman -> its cost neighbours
    neighbour_sets: dict[tuple[str | None, tuple[str, ...]], dict[str, CostNeighbours]] = field(
        default_factory=dict
    )

    @classmethod
    def take(
        cls,
        reference: FormationReference,
        observations: dict[str, VehicleObservation],
        vehicle_ids: list[str],
        dims: int,
    ) -> Snapshot:
        groups = tuple(getattr(reference, "groups", ()) or ())
        if not groups:
            groups = (
                Group(None, tuple(vehicle_ids), np.asarray(reference.leader_position_ned_m, dtype=float)),
            )
        group_of: dict[str, Group] = {}
        for g in groups:
            for m in g.member_ids:
                group_of.setdefault(m, g)
        states = {
            j: np.concatenate(
                [np.asarray(o.position_ned_m, float)[:dims], np.asarray(o.velocity_ned_mps, float)[:dims]]
            )
            for j, o in observations.items()
        }
        return cls(
            groups=groups,
            group_of=group_of,
            slots=reference.slots_ned_m or {},
            states=states,
            leader_slot=np.asarray(reference.leader_slot_ned_m, dtype=float),
            obstacles=tuple(getattr(reference, "obstacles", ()) or ()),
        )

    def slot(self, vehicle_id: str | None) -> np.ndarray:
        v = self.slots.get(vehicle_id) if vehicle_id is not None else None
        return np.zeros(3) if v is None else np.asarray(v, dtype=float)

    def separation(self, i: str, j: str, dims: int) -> float:
        """|p_i - p_j|_inf now."""
        return float(np.max(np.abs(self.states[j][:dims] - self.states[i][:dims])))


@dataclass
class VehicleSolve:
    """One vehicle's solve at one slot: where it is, what it tracks, on which time grid."""

    vehicle_id: str
    t_s: float
    gap_slots: int  # slots until its next update: the first predicted step's length
    grid: np.ndarray  # (N+1,) times of the predicted points, grid[0] = t_s
    p0_ned: np.ndarray  # its position now (3,)
    x0: np.ndarray  # its state now [p; v] (2d,)
    group: Group
    slot: np.ndarray  # its slot (NED offset)
    down_m: float  # the commanded down coordinate (2-D: the group target's, plus its slot's offset)
    neighbours: CostNeighbours
    role_key: int
    role: Role
    x_ref: np.ndarray  # (N+1, 2d) the state it tracks (its anchor, or the mean of its neighbours')
    u_e: np.ndarray  # (N, d) the commands that hold x_ref
    path: np.ndarray  # (N+1, d) the reference path of the convexification
    max_speed_mps: float  # its speed box
    w_bound: np.ndarray  # the disturbance bound per axis (zero: no tightening)
    predict: Callable[[str], np.ndarray]  # another vehicle's predicted trajectory on this grid

    @property
    def dims(self) -> int:
        return len(self.x0) // 2

    def face_margin(self, normal: np.ndarray, point: int) -> float:
        return self.role.face_margin(self.w_bound, normal, point)


def cost_neighbours(
    snapshot: Snapshot, group: Group, count: int, d_com_m: float, dims: int
) -> dict[str, CostNeighbours]:
    """Cost neighbours of every observed wingman of the group: its `count` closest members
    (inf-norm) within d_com. Zhao assumes every wingman has a directed path to the leader; where
    the closest-neighbour graph breaks that (a pair beyond d_com of the rest, e.g. after a rejoin
    from 15 m), that wingman takes the group leader as its one neighbour, without the range row
    (it is out of range), so it closes up. A group led by the virtual leader has no wingmen.
    Cached in the snapshot."""
    key = (group.leader_id, group.member_ids)
    hit = snapshot.neighbour_sets.get(key)
    if hit is not None:
        return hit
    out: dict[str, CostNeighbours] = {}
    snapshot.neighbour_sets[key] = out
    if group.leader_id is None:
        return out
    members = [m for m in group.member_ids if m in snapshot.states]
    for i in members:
        if i == group.leader_id:
            continue
        cands = []
        for j in members:
            if j != i:
                dist = float(np.max(np.abs(snapshot.states[j][:dims] - snapshot.states[i][:dims])))
                if dist <= d_com_m:
                    cands.append((dist, j))
        out[i] = CostNeighbours([j for _dist, j in sorted(cands)[:count]], True)
    reach = _reaching_the_leader(group.leader_id, out)
    for i in out:
        if i not in reach:
            out[i] = (
                CostNeighbours([group.leader_id], False)
                if group.leader_id in snapshot.states
                else NO_NEIGHBOURS
            )
    return out


def _reaching_the_leader(leader_id: str, neighbours: dict[str, CostNeighbours]) -> set[str]:
    """Who reaches the leader along the edges i -> neighbour."""
    reach = {leader_id}
    changed = True
    while changed:
        changed = False
        for i, (nb, _on) in neighbours.items():
            if i not in reach and any(j in reach for j in nb):
                reach.add(i)
                changed = True
    return reach


def predicted_trajectory(
    state: VehicleState, model: PredictionModel, grid: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """A vehicle's trajectory at the times `grid` (grid[0] = now, x its state): its latest plan
    (this keeps the coupling constraints consistent), continued past the plan's end under its
    last planned input; without a recent plan, its current state under its held command (Zhao:
    "current states plus their models")."""
    plan = state.plan if state.plan is not None and state.plan.covers(grid[0]) else None
    traj = np.empty((len(grid), model.nx))
    traj[0] = x
    if plan is not None:
        u = plan.u[-1]
    else:
        assert state.held_ned_m is not None, "an observed vehicle always has a held command"
        u = state.held_ned_m[: model.dims]
    for k in range(1, len(grid)):
        if plan is not None and grid[k] <= plan.grid[-1] + 1e-9:
            for ax in range(model.nx):
                traj[k, ax] = np.interp(grid[k], plan.grid, plan.x[:, ax])
        else:
            a, b = model.over_slots(max(1, round((grid[k] - grid[k - 1]) / model.config.slot_s)))
            traj[k] = a @ traj[k - 1] + b @ u
    return traj


def reference_path(
    plan: Plan | None,
    model: PredictionModel,
    grid: np.ndarray,
    x0: np.ndarray,
    x_ref: np.ndarray,
    u_e: np.ndarray,
    role: Role,
) -> np.ndarray:
    """The path the convexification picks faces and separation axes from: the vehicle's
    previous plan re-sampled on this solve's time grid (first point = current position), else
    the terminal law's rollout."""
    n, d = len(grid) - 1, model.dims
    path = np.empty((n + 1, d))
    path[0] = x0[:d]
    if plan is not None and plan.covers(grid[0]):
        positions = plan.positions
        for k in range(1, n + 1):
            tk = min(grid[k], plan.grid[-1])
            for ax in range(d):
                path[k, ax] = np.interp(tk, plan.grid, positions[:, ax])
        return path
    x = x0.copy()
    for k in range(1, n + 1):
        a, b = model.over_slots(max(1, round((grid[k] - grid[k - 1]) / model.config.slot_s)))
        x = a @ x + b @ (u_e[k - 1] + role.k @ (x - x_ref[k - 1]))
        path[k] = x[:d]
    return path


def straight_path(p0: np.ndarray, goal: np.ndarray, grid: np.ndarray, speed_mps: float) -> np.ndarray:
    """Points along the straight line from p0 to `goal` at `speed_mps` on the solve's time grid."""
    gap = goal - p0
    dist = float(np.linalg.norm(gap))
    reach = np.minimum(speed_mps * (grid - grid[0]), dist)
    direction = gap / dist if dist > 1e-9 else np.zeros_like(gap)
    return p0 + reach[:, None] * direction
