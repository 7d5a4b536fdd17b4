"""Multiplexed robust decentralized MPC (MMPC/RDMPC) of Zhao 2012, chapter 4.

Spec: docs/methods/zhao2012_mpc_ch1-4.md §3 (equation numbers below are the thesis's).

What runs
---------
Every vehicle i has its own RDMPC (4.13)-(4.18), one OSQP problem (gcs.planners.qp.SparseQp) built
once with every row it can ever need (obstacle, separation, range and step rows pre-allocated and
switched on/off through their bounds), updated and warm-started every solve.
- Model (4.15): the position-command quad of gcs.planners.quad_model at sample_time_s (Zhao:
  Ts = 0.3 s), 2-D (N, E at the formation altitude) or 3-D (config.dims), state [p; v], input the
  commanded position. Nominal, no disturbance, no uncertainty. Project choice: the FIRST predicted
  step lasts until the vehicle's next slot (its command is held that long: 0.3 s round robin,
  0.2 s for the leader and 0.4 s for the wingmen under (1,2,1,3)), the later ones Ts.
- Cost (4.13), squared 2-norms (spec proposal; (4.8)/(B-1) are squared), decision U = [u_0..u_{N-1}]:
  leader: sum_{t=1}^{N-1} Q_f |x_t - [y_f; 0]|^2 + sum_t R |u_t - u_e|^2 + F(x_N), u_e = y_f;
  wingman: sum over its neighbours j of Q_l |x_t - x^j_t - [L_ij; 0]|^2 (= n Q_l |x_t - mean_j(.)|^2
  + const), L_ij = slot_i - slot_j (the group's slots), u_e,t = the position part of that mean at
  t+1 (the command that holds the slot: the input cost is on u - u_e, never on the raw command).
  The output y = x (Zhao (4.2), C = I): relative velocities are weighted too (L has no velocity).
  F(x) = (x - x_e)' P (x - x_e): the periodic-LQ terminal cost in error coordinates (spec §3.4
  proposal), per vehicle (Remark 2: from vehicle i's own and its neighbours' information), i.e.
  the periodic recursion of gcs.planners.periodic_lq for the vehicle updating every sample; P of
  (B-2) in the printed convention includes Q at x_N, so x_N has no separate stage term.
- Neighbours (§4.4, §4.6 item 6): the `neighbours` (2) closest members of the vehicle's group in
  the inf-norm, within d_com_m. Zhao assumes every wingman has a path to the leader; project
  choice: a wingman whose closest-neighbour graph has none (e.g. a pair still 15 m off after a
  re-join) takes the group leader as its one neighbour, without the range row. A group led by the
  virtual leader (leader_id None): every member flies to target + slot - leader_slot (leader-like).
  Their trajectories x^j_t: the neighbour's latest plan (the GCS holds every plan: Zhao's optional
  plan broadcast, spec §5), continued under its last input; without one, its current state under
  its held command (thesis: "current states plus their models"); from one snapshot per slot.
- Constraints: velocity box |v| <= max_speed (§4.6 item 8) at x_1..x_N; large known obstacles
  (sensed=False) as polytopes; the inf-norm separation d_safe (4.11) against every other vehicle
  within d_com (project choice: the `max_avoid` closest, of any group, not only the cost
  neighbours, so crossing groups after a split still keep apart; but a group leader does not
  avoid its own wingmen, which avoid it: Zhao's coupling constraints sit on graph edges and the
  leader has none, and two plans dodging each other squeeze a leader onto an obstacle face
  (measured: min separation 0.48 m instead of 0.93 m in Case 1 under (1,2,1,3)); the range (4.12)
  |p_i - p_j|_inf <= d_com with the cost neighbours (graph edges); the step constraint (4.20).
- Convexification (project choice, no MIQP solver here): Zhao's per-face binaries are fixed before
  each solve by gcs.planners.obstacle_constraints.segment_halfspaces from a reference path (the
  vehicle's previous plan re-sampled at t + s Ts, first point = current position; with no recent
  plan, the terminal law's rollout): one face per segment, imposed at both ends of the segment, so no
  straight segment between consecutive predicted points can cross the obstacle. A face row is
  switched off when its segment is farther than 2 v_max N Ts outside it (no plan can reach it).
  Separation: pair_separation_rows likewise (axis and side fixed per step from the reference; for
  formation mates the slot axis wins near ties, see _prefer_slot_axis). A reference path that runs
  THROUGH an obstacle (a pop-up just sensed, a corner cut) would give contradictory faces: then one
  face for all segments, among those the current position is outside of, the one whose half-space
  keeps most of the way to the reference's end point.
  Known limitation (shared by Zhao's N = 3 MIQP, which only sees 0.9 s ahead): local minima. A
  plan pressed on a face square to its way (a box met head-on), or whose reference sits just
  round a corner, stops there: over 3 steps of the slow position loop no detour is cheaper (a
  second face set from the straight line to the reference never wins there; it is kept as a
  rescue when the first set is infeasible). Mission geometry should present slanted faces (as
  Zhao's triangle does).
  `sample_point_obstacles=True` reproduces the thesis's original sample-point-only constraint (one
  face per predicted point, no segment guarantee: Zhao's Fig. 4.4/4.10 a failure) for comparison.
- Sensed / pop-up obstacles (sensed=True) are seen within sensor_range_m (horizontal distance to
  the shape; Zhao's spatial horizon H_i, 3 m proposal). While one is in range, (4.20)
  |p_1 - p_0| <= H* is imposed as the inscribed regular 16-gon (linear; it lies inside the disc,
  so it is conservative), H* = (d - r_o - margin) = the horizontal distance from the current
  position to the inflated obstacle, less the robust one-step margin, clamped at 0 (spec §3.8.3).
  Project choice (share_sightings, default on): an obstacle one group member has sensed is known
  to every member (all plans are made on the GCS, like Zhao's optional plan broadcast). Over
  MAVLink, with Case 4's leader passing the pole on its far side, a wingman whose slot then lay on
  the pole sensed it only 3 m out at 5 m/s and flew through it (1 run in 8, 0.32 m separation);
  shared, Case 4 kept 0.95-0.98 m in 4 runs (one margin brake at the pole, allowed).
  As the note recommends, a sensed obstacle also joins that vehicle's polytope set from then on
  (its circumscribed 8-gon, turned so that a vertex points at the vehicle: _oriented_polygon), so
  the plan routes around it instead of stalling.
  Project choice: with the segment convexification, (4.20) is imposed while the vehicle's reference
  path (the plan made before it saw the obstacle) still runs through the obstacle, i.e. at the
  sighting; once the plan goes round, the segment faces keep every step clear on their own, and the
  ball, which shrinks to nothing next to the obstacle, would only pin the vehicle there (the note's
  caveat: H* ~ 0.1 m cannot even absorb a 1.5 m/s velocity). With sample_point_obstacles (the
  thesis's sample-point constraints) it is imposed whenever the obstacle is in range, as printed.
- Robust (config.robust, Richards & How tightening, spec §3.6): with the per-vehicle terminal law
  K (Remark 4 checked at construction: rho(A(1 +- eps) + B K) < 1), every row is tightened by
  gcs.planners.tightening margins of the disturbance reach set R_t: velocity box, obstacle faces
  (the face normal's support of R_t), separation (d_safe plus the reach of BOTH vehicles) and
  range (d_com minus it). Disturbance: |w| <= disturbance_m per sample on each planned position
  axis (the contract's reading; D = [I; 0]), or `disturbance_channel="command"` (D = B: a
  bounded disturbance on the commanded position, Zhao's "bounded input disturbances" of §4 and his
  Case 3 reading used in the tests). The non-robust variant has no tightening (Zhao Case 3 b).
  Not implemented: the terminal SET (4.9) (maximal admissible set of the periodic loop): the
  terminal cost and the tightened box at x_N stand in for it, so recursive feasibility is not
  formally guaranteed (the fallbacks below cover infeasible solves).
- Multiplexing (§4.2, (4.7)): `step` is called every slot_s; slot k = round((t - t0)/slot_s)
  re-solves only the vehicle schedule[k mod len] (default: round robin in vehicle order; Case 5:
  (uav1, uav2, uav1, uav3)), or, when `synchronous` (Scheme 1 baseline), every vehicle from one
  snapshot every sample_time_s. Every other vehicle keeps its held command (the position setpoint
  u_0 of its last solve: position only, no velocity feed-forward, so the quad flies exactly the
  position loop the model describes). A vehicle that has not solved yet holds its position.
  At construction the fleet's periodic LQ over the schedule (held commands as states,
  gcs.planners.periodic_lq.fleet_model) is checked: monodromy spectral radius < 1 (B-5).
- Splits/rejoins: reference.groups (neighbours only within a group; each group leader goes to its
  target). In 2-D the commanded down coordinate is the group target's down plus the slot's down
  offset from the group leader's slot.
- Separation rows are soft with an exact L1 penalty (SLACK_L1 below), obstacle rows hard.
- (4.16) at t = 0: a measured state inside an inflated obstacle is an infeasible problem, as in
  the thesis. A measured SPEED over the limit is not, by default (initial_speed_tolerance_mps =
  inf, project choice): the speed is an estimate (noise, 40-100 ms latency over MAVLink) of a
  PX4 cascade that overshoots the model's 5 m/s per axis (estimates up to 6.3 m/s over MAVLink), and
  refusing it made the Case 1 leader brake alone mid-acceleration ("hold"; the line collided 3 s
  later). The thesis's reading (tolerance 0) is kept for Case 3: it is how the non-robust variant
  loses feasibility under disturbances, while the tightened one keeps the true state inside X.
- Stale estimates (project choice): an observation identical to the previous one (position and
  velocity: a fresh estimate is never bit-identical) is the same old sample of a stalled
  telemetry stream (seen over MAVLink: 0.2-0.7 s stalls at speed-up 5 on a loaded machine); it
  is dead-reckoned, p + v age (age since first seen, at most STALE_MAX_S), reported in
  last_info.extra["stale_s"]. The sample's own latency is unknown here (VehicleObservation has no
  time stamp), so fresh estimates are used as they are.
- Fallbacks when a solve fails (never raises), counted in last_info.fallbacks: the previous plan's
  next input ("previous_plan", while the plan lasts) -> the terminal law u = u_e + K (x - x_e)
  ("terminal_law"), each only if its N-step model rollout stays within the speed limit, crosses
  no known obstacle and keeps, at every predicted point, the inf-norm separation d_safe (or the
  current one if already less) from the prediction of every other vehicle within d_com, the
  group's leader and wingmen included -> "hold": brake (the command that zeroes the model's
  velocity after one step, capped at v_max Ts) and stay; out of an obstacle margin (below), and
  away from any vehicle whose prediction the brake's first point comes within d_safe of (along
  the axis separating them most, unless that crosses a known obstacle's margin). A wingman whose last
  update fell back is not dodging anyone, so its group leader avoids it (separation rows) until
  it solves again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
import scipy.sparse as sp

from gcs.obstacles import Cylinder, polytope_segment_enters
from gcs.planners.base import (
    FormationReference,
    Group,
    PlannerStepInfo,
    SetpointCommand,
    VehicleObservation,
)
from gcs.planners.obstacle_constraints import pair_separation_rows, segment_halfspaces
from gcs.planners.periodic_lq import fleet_model, fleet_periodic_lq, robust_spectral_radius, vehicle_lq
from gcs.planners.qp import QpResult, SparseQp, csc_pattern_index
from gcs.planners.quad_model import PX4_HORIZONTAL, PX4_VERTICAL, AxisLoop, position_command_model
from gcs.planners.tightening import tightening_margins

_INF = np.inf
STEP_POLYGON_SIDES = 16  # (4.20) as an inscribed 16-gon (spec: 8-16 sides)
# Separation rows are soft with an exact (L1) penalty (project choice): any violation costs far
# more than any formation/target term, so d_safe holds whenever it can, and a neighbour that moved
# differently from its prediction does not make the whole problem infeasible (which would drop the
# vehicle to a fallback that respects no separation at all). Obstacle rows stay hard.
SLACK_L1 = 1.0e4
# Numerical slack of the t = 0 membership test (the QP itself meets its rows to ~1e-5).
INITIAL_STATE_TOL = 1e-3
# How far past the tightened band of a safety-margin face the "hold" fallback steps a vehicle out.
ESCAPE_M = 0.2
# Separation axis: the slot axis wins a near tie (within this) with the path's widest axis.
SLOT_AXIS_TIE_M = 0.1
# ... plus SLACK_L2/2 slack^2 on each separation slack (project choice: strictly convex in the slack).
SLACK_L2 = 1.0e2
# Dead reckoning of a stale (repeated) estimate is trusted this long (project choice: 1 s at 5 m/s
# with the position loop's ~3 m/s^2 is ~1.5 m of error at worst; longer, the held prediction is no
# better, and the runner drops a vehicle silent for 3 s).
STALE_MAX_S = 1.0


@dataclass(frozen=True)
class MmpcSettings:
    """The mmpc planner's parameters (contract defaults = Zhao §4.6 values or spec proposals)."""

    slot_s: float = 0.1  # §4.6 item 3: MMPC update interval
    sample_time_s: float = 0.3  # §4.6 item 3: sample time
    horizon_steps: int = 3  # §4.6 item 2: N = Nu = 3
    schedule: tuple[str, ...] | None = None  # §4.6 item 4: (1,2,3,...) ; Case 5: (1,2,1,3)
    synchronous: bool = False  # Scheme 1 baseline (§4.2)
    robust: bool = True  # tightening (4.16)
    disturbance_m: float = 0.1  # spec §8 proposal 0.05-0.2 m (Case 3: 1 m)
    disturbance_channel: str = "position"  # "position" (D = [I; 0]) or "command" (D = B)
    uncertainty: float = 0.1  # epsilon of (4.4), Remark 4 example
    target_weight: float = 1.0  # Q_f = I (§4.6 item 11)
    formation_weight: float = 1.0  # Q_l = I
    input_weight: float = 0.1  # R = 0.1 I
    max_speed_mps: float = 5.0  # §4.6 item 8
    d_safe_m: float = 0.5  # §4.6 item 9 (inf-norm)
    d_com_m: float = 10.0  # §4.6 item 10 (inf-norm)
    neighbours: int = 2  # two closest neighbours
    sensor_range_m: float = 3.0  # H_i, spec proposal
    step_constraint: bool = True  # (4.20)
    dims: int = 2
    horizontal: AxisLoop = PX4_HORIZONTAL
    vertical: AxisLoop = PX4_VERTICAL
    sample_point_obstacles: bool = False  # the thesis's sample-point-only obstacle rows (comparison)
    max_obstacles: int = 6  # polytope slots per vehicle (project choice)
    max_avoid: int = 4  # separation slots per vehicle (project choice)
    share_sightings: bool = True  # a sensed obstacle seen by one group member is known to all
    # How far over max_speed a MEASURED speed may be before (4.16) at t = 0 calls the problem
    # infeasible. 0 = the thesis's X exactly (tests/test_mmpc.py Case 3, the non-robust variant's
    # loss of feasibility). Project default: never (math.inf). The measured speed is an estimate
    # (GPS-like noise ~0.1 m/s, ~40-100 ms old over MAVLink) of a PX4 cascade that overshoots the
    # linear model's speed by up to 0.65 m/s on the batch quad and 1.2 m/s over MAVLink when the
    # plan rides the 5 m/s limit (tilt/acceleration limits the model lacks, latency); any finite
    # tolerance turned one such sample into a "hold" brake of the leader alone in the middle of
    # the formation's acceleration (Case 1 over MAVLink: 0.8 m/s tolerance, 6.16 m/s measured,
    # collision 3 s later). The QP itself needs no such test: its input (a commanded position) is
    # unbounded, so the tightened speed box at x_1 is reachable from any measured speed.
    initial_speed_tolerance_mps: float = math.inf

    def __post_init__(self) -> None:
        for name in ("slot_s", "sample_time_s", "max_speed_mps", "d_safe_m", "d_com_m", "sensor_range_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("target_weight", "formation_weight", "input_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0")
        if not (self.initial_speed_tolerance_mps >= 0):  # inf allowed (never), NaN refused
            raise ValueError("initial_speed_tolerance_mps must be >= 0 (math.inf: never)")
        if not (math.isfinite(self.disturbance_m) and self.disturbance_m >= 0):
            raise ValueError("disturbance_m must be >= 0")
        if not (0 <= self.uncertainty < 1):
            raise ValueError("uncertainty must be in [0, 1)")
        if self.dims not in (2, 3):
            raise ValueError("dims must be 2 or 3")
        if self.disturbance_channel not in ("position", "command"):
            raise ValueError("disturbance_channel must be 'position' or 'command'")
        if self.horizon_steps < 1 or self.neighbours < 1 or self.max_obstacles < 0 or self.max_avoid < 0:
            raise ValueError("horizon_steps, neighbours must be >= 1 and slot counts >= 0")
        ratio = self.sample_time_s / self.slot_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError("sample_time_s must be a whole number of slots")
        if self.d_com_m <= self.d_safe_m:
            raise ValueError("d_com_m must exceed d_safe_m")


@dataclass
class _Role:
    """Terminal ingredients of one cost shape (leader, or wingman with n neighbours)."""

    stage_weight: float
    p_term: np.ndarray
    k: np.ndarray
    lpos: np.ndarray  # (N, d, q): position rows of L_j D, j = 0..N-1, for the tightening margins
    margin_v: np.ndarray  # (N+1,) velocity-box margin per predicted point
    margin_axis: np.ndarray  # (N+1, d) position margin per axis per predicted point


def _oriented_polygon(cyl: Cylinder, toward_ne: np.ndarray, sides: int = 8):
    """(A2, b2, A3, b3) of the regular polygon circumscribed about a (inflated) cylinder, turned so
    that a VERTEX points at `toward_ne` (the vehicle). Project choice: gcs.obstacles' fixed 8-gon
    has faces square to the N and E axes, and a vehicle meeting one head-on has no side to slide
    to (the plan stops in front of it, measured on the batch quad: Case 4 stalled 1 m short);
    with a vertex ahead the two nearest faces are slanted 22.5 deg and the plan slides round."""
    c = np.asarray(cyl.center_ne_m, dtype=float)
    rel = np.asarray(toward_ne, dtype=float) - c
    theta0 = math.atan2(rel[1], rel[0]) if float(np.hypot(*rel)) > 1e-9 else 0.0
    ang = theta0 + (np.arange(sides) + 0.5) * 2.0 * math.pi / sides
    a2 = np.column_stack([np.cos(ang), np.sin(ang)])
    b2 = a2 @ c + cyl.radius_m  # each face tangent to the circle: inside iff a.p < b
    a3 = np.zeros((sides + 2, 3))
    a3[:sides, :2] = a2
    a3[sides, 2] = -1.0  # -d < alt_max (as gcs.obstacles.Prism.halfspaces)
    a3[sides + 1, 2] = 1.0  # d < -alt_min
    b3 = np.concatenate([b2, [cyl.alt_max_m, -cyl.alt_min_m]])
    return a2, b2, a3, b3


def _segment_pairs(n: int) -> list[tuple[int, int]]:
    """(segment t, predicted point s) pairs getting one face row each: s = t (t >= 1) and s = t + 1."""
    return [(t, t) for t in range(1, n)] + [(t, t + 1) for t in range(n)]


class _VehicleQp:
    """One vehicle's RDMPC QP: variables [u_0..u_{N-1}, x_1..x_N], fixed pattern."""

    def __init__(self, a: np.ndarray, b: np.ndarray, n: int, n_obs: int, n_sep: int, n_com: int, p_init):
        nx, d = b.shape
        self.n, self.nx, self.d = n, nx, d
        self.n_sep = n_sep
        self.n_obs = n_obs
        self.nv = n * d + n * nx + n_sep  # + one separation slack per separation slot
        rows, cols, vals = [], [], []
        r = 0

        def add(row, col, val):
            rows.append(row)
            cols.append(col)
            vals.append(val)

        # dynamics (4.15): x_{t+1} - A x_t - B u_t = (A x0 for t = 0)
        self.dyn = slice(0, n * nx)
        for t in range(n):
            for i in range(nx):
                add(r + i, self.ix(t + 1, i), 1.0)
                for j in range(d):
                    if b[i, j] != 0.0:
                        add(r + i, self.iu(t, j), -b[i, j])
                if t >= 1:
                    for j in range(nx):
                        if a[i, j] != 0.0:
                            add(r + i, self.ix(t, j), -a[i, j])
            r += nx
        # velocity box at x_1..x_N
        self.vel = slice(r, r + n * d)
        for s in range(1, n + 1):
            for k in range(d):
                add(r, self.ix(s, d + k), 1.0)
                r += 1
        # face rows (obstacles, then separation): one row per (segment, point) pair, d coefficients
        self.pairs = _segment_pairs(n)
        self.face_rows: list[list[int]] = []  # [slot][pair] -> row
        face_entries = []  # (row, col) of every face coefficient, in slot/pair/axis order
        for _slot in range(n_obs + n_sep):
            slot_rows = []
            for _t, s in self.pairs:
                for k in range(d):
                    add(r, self.ix(s, k), 1.0)
                    face_entries.append((r, self.ix(s, k)))
                if _slot >= n_obs:  # separation rows are soft: G.p + slack >= h
                    add(r, self.isl(_slot - n_obs), 1.0)
                slot_rows.append(r)
                r += 1
            self.face_rows.append(slot_rows)
        # slack >= 0
        self.slack = slice(r, r + n_sep)
        for k in range(n_sep):
            add(r, self.isl(k), 1.0)
            r += 1
        # range rows (4.12): identity on positions, per neighbour slot, per point, per axis
        self.com = slice(r, r + n_com * n * d)
        for _c in range(n_com):
            for s in range(1, n + 1):
                for k in range(d):
                    add(r, self.ix(s, k), 1.0)
                    r += 1
        # step rows (4.20) on the horizontal position of x_1
        ang = (np.arange(STEP_POLYGON_SIDES) + 0.5) * 2.0 * np.pi / STEP_POLYGON_SIDES
        self.step_normals = np.column_stack([np.cos(ang), np.sin(ang)])
        self.step = slice(r, r + STEP_POLYGON_SIDES)
        for m in range(STEP_POLYGON_SIDES):
            add(r, self.ix(1, 0), self.step_normals[m, 0])
            add(r, self.ix(1, 1), self.step_normals[m, 1])
            r += 1
        self.m = r
        amat = sp.csc_matrix((vals, (rows, cols)), shape=(r, self.nv))
        self.l = np.full(r, -_INF)
        self.u = np.full(r, _INF)
        self.l[self.dyn] = 0.0
        self.u[self.dyn] = 0.0
        self.l[self.slack] = 0.0
        # Hessian pattern: u blocks and x_1..x_{N-1} diagonal, x_N block coupling p_k with v_k.
        self.p_rows, self.p_cols = [], []
        for i in range(n * d):
            self.p_rows.append(i)
            self.p_cols.append(i)
        for s in range(1, n):
            for i in range(nx):
                self.p_rows.append(self.ix(s, i))
                self.p_cols.append(self.ix(s, i))
        for i in range(nx):
            for j in range(i, nx):
                if i % d == j % d:
                    self.p_rows.append(self.ix(n, i))
                    self.p_cols.append(self.ix(n, j))
        for k in range(n_sep):
            self.p_rows.append(self.isl(k))
            self.p_cols.append(self.isl(k))
        self.p_rows, self.p_cols = np.array(self.p_rows), np.array(self.p_cols)
        pvals = self._p_values(*p_init)
        pmat = sp.csc_matrix((pvals, (self.p_rows, self.p_cols)), shape=(self.nv, self.nv))
        self.q = np.zeros(self.nv)
        self.q[n * d + n * nx :] = SLACK_L1
        self.qp = SparseQp(pmat, self.q, amat, self.l, self.u)
        self.a_data = self.qp.A.data.copy()
        # first-step input matrix entries (the first step lasts until the vehicle's next slot)
        b_rows, b_cols = np.nonzero(b)
        self.b0_idx = csc_pattern_index(self.qp.A, b_rows, np.array([self.iu(0, j) for j in b_cols]))
        self.b0_pos = (b_rows, b_cols)
        fr = np.array([e[0] for e in face_entries], dtype=int)
        fc = np.array([e[1] for e in face_entries], dtype=int)
        self.face_idx = csc_pattern_index(self.qp.A, fr, fc).reshape(n_obs + n_sep, len(self.pairs), d)
        self.p_idx = csc_pattern_index(self.qp.P, self.p_rows, self.p_cols)
        self.current_role = None

    def iu(self, t: int, k: int) -> int:
        return t * self.d + k

    def ix(self, s: int, k: int) -> int:
        return self.n * self.d + (s - 1) * self.nx + k

    def isl(self, k: int) -> int:
        return self.n * self.d + self.n * self.nx + k

    def _p_values(self, stage_weight: float, p_term: np.ndarray, r_weight: float) -> np.ndarray:
        full = np.zeros((self.nv, self.nv))
        nd = self.n * self.d
        full[:nd, :nd] = np.eye(nd) * r_weight
        for s in range(1, self.n):
            i0 = self.ix(s, 0)
            full[i0 : i0 + self.nx, i0 : i0 + self.nx] = np.eye(self.nx) * stage_weight
        i0 = self.ix(self.n, 0)
        full[i0 : i0 + self.nx, i0 : i0 + self.nx] = p_term
        for k in range(self.n_sep):
            full[self.isl(k), self.isl(k)] = 0.5 * SLACK_L2
        # OSQP minimises 1/2 z'Pz + q'z: the cost's quadratic form doubled
        return 2.0 * full[self.p_rows, self.p_cols]

    def set_role(self, key, stage_weight: float, p_term: np.ndarray, r_weight: float) -> None:
        if key != self.current_role:
            vals = self._p_values(stage_weight, p_term, r_weight)
            px = self.qp.P.data.copy()
            px[self.p_idx] = vals
            self.qp.update(Px=px)
            self.current_role = key

    def reset_rows(self) -> None:
        s = slice(self.vel.start, self.m)
        self.l[s] = -_INF
        self.u[s] = _INF
        self.l[self.slack] = 0.0


def _settings_from_config(config) -> MmpcSettings:
    """Map the pydantic mmpc config (gcs.mission.schema) onto MmpcSettings; absent fields = defaults."""
    if isinstance(config, MmpcSettings):
        return config
    kw = {}
    names = {f.name for f in fields(MmpcSettings)}
    for name in names - {"horizontal", "vertical", "schedule"}:
        if hasattr(config, name) and getattr(config, name) is not None:
            kw[name] = getattr(config, name)
    sched = getattr(config, "schedule", None)
    kw["schedule"] = tuple(sched) if sched else None
    h, v = PX4_HORIZONTAL, PX4_VERTICAL
    om_xy, z_xy = getattr(config, "model_omega_xy_radps", None), getattr(config, "model_zeta_xy", None)
    om_z, z_z = getattr(config, "model_omega_z_radps", None), getattr(config, "model_zeta_z", None)
    kw["horizontal"] = AxisLoop(om_xy or h.omega_radps, z_xy or h.zeta)
    kw["vertical"] = AxisLoop(om_z or v.omega_radps, z_z or v.zeta)
    return MmpcSettings(**kw)


@dataclass
class _VehicleState:
    held_ned_m: np.ndarray | None = None
    plan_t_s: float = -math.inf
    plan_grid: np.ndarray | None = None  # (N+1,) times of the planned points
    plan_pos: np.ndarray | None = None  # (N+1, d) positions at plan_t + s Ts
    plan_x: np.ndarray | None = None  # (N+1, 2d) planned states
    plan_u: np.ndarray | None = None  # (N, d)
    plan_down_m: float = 0.0
    sensed: set = field(default_factory=set)  # obstacle ids it has sensed (still in the mission)
    fell_back: bool = False  # its last update was a fallback (it is not avoiding anyone)


class MmpcPlanner:
    """Zhao 2012 ch. 4 multiplexed robust decentralized MPC (see the module docstring)."""

    def __init__(self, vehicle_ids: list[str], settings: MmpcSettings | None = None) -> None:
        self.s = settings or MmpcSettings()
        s = self.s
        if not vehicle_ids or len(set(vehicle_ids)) != len(vehicle_ids):
            raise ValueError("vehicle_ids must be non-empty and unique")
        self.ids = list(vehicle_ids)
        self.rate_hz = 1.0 / s.slot_s
        self.schedule = tuple(s.schedule) if s.schedule else tuple(self.ids)
        unknown = set(self.schedule) - set(self.ids)
        if unknown:
            raise ValueError(f"schedule names unknown vehicles {sorted(unknown)}")
        if not s.synchronous and set(self.schedule) != set(self.ids):
            raise ValueError("every vehicle must appear in the schedule (else it never updates)")
        self.cycle_slots = round(s.sample_time_s / s.slot_s)
        self.n, self.d = s.horizon_steps, s.dims
        self.a, self.b = position_command_model(s.sample_time_s, s.dims, s.horizontal, s.vertical)
        self.nx = 2 * self.d
        d_mat = (
            np.vstack([np.eye(self.d), np.zeros((self.d, self.d))])
            if s.disturbance_channel == "position"
            else self.b
        )
        w = np.full(self.d, s.disturbance_m if s.robust else 0.0)
        self.w_bound = w
        r_eye = s.input_weight * np.eye(self.d)
        self.roles: dict = {}
        robust_rho = 0.0
        for key, weight in [("leader", s.target_weight)] + [
            (("wing", k), k * s.formation_weight) for k in range(1, s.neighbours + 1)
        ]:
            p, k = vehicle_lq(self.a, self.b, weight * np.eye(self.nx), r_eye)
            rho = robust_spectral_radius(self.a, self.b, k, s.uncertainty)
            if rho >= 1.0:
                raise ValueError(f"terminal law of role {key} fails Remark 4: rho = {rho:.3f} >= 1")
            robust_rho = max(robust_rho, rho)
            acl = self.a + self.b @ k
            lpos, lj = [], np.eye(self.nx)
            for _j in range(self.n):
                lpos.append((lj @ d_mat)[: self.d])
                lj = acl @ lj
            vel_rows = np.hstack([np.zeros((self.d, self.d)), np.eye(self.d)])
            pos_rows = np.hstack([np.eye(self.d), np.zeros((self.d, self.d))])
            mv = tightening_margins(vel_rows, acl, d_mat, w, self.n).max(axis=1)
            ma = tightening_margins(pos_rows, acl, d_mat, w, self.n)
            self.roles[key] = _Role(weight, p, k, np.array(lpos), mv, ma)
        if np.any(self.roles["leader"].margin_v >= s.max_speed_mps):
            raise ValueError("the disturbance reach set exceeds the speed limit: nothing left to plan with")
        self.stability = self._fleet_stability(robust_rho)
        n_com = s.neighbours
        lead = self.roles["leader"]
        self.qps = {
            i: _VehicleQp(
                self.a,
                self.b,
                self.n,
                s.max_obstacles,
                s.max_avoid,
                n_com,
                (lead.stage_weight, lead.p_term, s.input_weight),
            )
            for i in self.ids
        }
        self.state = {i: _VehicleState() for i in self.ids}
        self.t0: float | None = None
        self.last_slot: int | None = None
        self._last_cycle: int | None = None
        self.last_info = PlannerStepInfo()
        self.stats = {"solves": 0, "failed": 0}
        self._obstacle_cache: dict = {}
        self._gap_models: dict = {}
        self._seen: dict = {}  # id -> (position, velocity, mission time first seen)

    @classmethod
    def from_config(cls, vehicle_ids: list[str], config, limits=None) -> MmpcPlanner:
        return cls(list(vehicle_ids), _settings_from_config(config))

    # ------------------------------------------------------------------------------------------
    def _fleet_stability(self, vehicle_robust_rho: float) -> dict:
        """(B-5) on the multiplexed fleet at the slot period, chain graph (i -> i-1, i-2), vehicle 0 leads."""
        s = self.s
        out = {"vehicle_robust_rho": vehicle_robust_rho}
        if s.synchronous or len(self.ids) > 8:
            return out
        a1, b1 = position_command_model(s.slot_s, s.dims, s.horizontal, s.vertical)
        model = fleet_model(a1, b1, len(self.ids))
        edges = tuple((i, j) for i in range(1, len(self.ids)) for j in (i - 1, i - 2) if j >= 0)
        sched = tuple(self.ids.index(v) for v in self.schedule)
        lq = fleet_periodic_lq(
            model, sched, (0,), edges, s.target_weight, s.formation_weight, s.input_weight, s.input_weight
        )
        if lq.spectral_radius >= 1.0:
            raise ValueError(
                f"schedule {self.schedule}: periodic LQ monodromy radius {lq.spectral_radius:.4f} >= 1"
            )
        out["monodromy_rho"] = lq.spectral_radius
        return out

    def _obstacle(self, ob):
        """(inflated shape, A2, b2, A3, b3) of an ActiveObstacle, cached per id (recomputed when the
        shape object or margin changes, so the cache holds one entry per obstacle id)."""
        hit = self._obstacle_cache.get(ob.id)
        if hit is None or hit[0] is not ob.shape or hit[1] != float(ob.margin_m):
            margin = float(ob.margin_m)
            if not (math.isfinite(margin) and margin >= 0):
                raise ValueError(f"obstacle {ob.id}: margin_m must be >= 0")
            inflated = ob.shape.inflated(margin)
            a3, b3 = inflated.halfspaces()
            a2, b2 = inflated.halfspaces_2d()
            data = (
                inflated,
                np.asarray(a2, float),
                np.asarray(b2, float),
                np.asarray(a3, float),
                np.asarray(b3, float),
            )
            hit = (ob.shape, margin, data)
            self._obstacle_cache[ob.id] = hit
        return hit[2]

    # ------------------------------------------------------------------------------------------
    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference: FormationReference
    ) -> dict[str, SetpointCommand]:
        s = self.s
        obs = {
            i: o
            for i, o in observations.items()
            if i in self.state
            and np.all(np.isfinite(o.position_ned_m))
            and np.all(np.isfinite(o.velocity_ned_mps))
        }
        if self.t0 is None:
            self.t0 = float(t_s)
        stale = self._dead_reckon(float(t_s), obs)
        for i, o in obs.items():
            if self.state[i].held_ned_m is None:
                self.state[i].held_ned_m = np.asarray(o.position_ned_m, dtype=float).copy()
        slot = round((float(t_s) - self.t0) / s.slot_s) if math.isfinite(t_s) else self.last_slot
        solvers: list[str] = []
        if slot is not None and slot != self.last_slot:
            self.last_slot = slot
            if s.synchronous:  # once per cycle (a late call that skipped the cycle's first slot still counts)
                cycle = slot // self.cycle_slots
                solvers = [i for i in self.ids if i in obs] if cycle != self._last_cycle else []
                self._last_cycle = cycle
            else:
                v = self.schedule[slot % len(self.schedule)]
                solvers = [v] if v in obs else []
        info = PlannerStepInfo()
        info.extra = {"slot": slot, "solved": list(solvers), "status": {}}
        if stale:
            info.extra["stale_s"] = stale
        if solvers:
            ctx = self._context(float(t_s), obs, reference)
            new_held = {}
            for i in solvers:
                new_held[i] = self._update_vehicle(i, float(t_s), obs, ctx, info)
                self.state[i].fell_back = i in info.fallbacks
            for i, h in new_held.items():  # synchronous: all from the same snapshot, applied together
                self.state[i].held_ned_m = h
        info.extra["stability"] = self.stability
        for i, st in self.state.items():
            if st.plan_pos is not None:
                pos = np.zeros((len(st.plan_pos), 3))
                pos[:, : self.d] = st.plan_pos
                if self.d == 2:
                    pos[:, 2] = st.plan_down_m
                info.predicted_ned_m[i] = pos
        self.last_info = info
        return {
            i: SetpointCommand(position_ned_m=st.held_ned_m.copy())
            for i, st in self.state.items()
            if st.held_ned_m is not None
        }

    def _dead_reckon(self, t_s: float, obs: dict) -> dict:
        """Stale estimates (module docstring): an observation identical to the one seen before is
        the same old sample (a stalled telemetry stream); replace it in `obs` by its dead-reckoned
        position p + v age (age since first seen, capped at STALE_MAX_S). Returns id -> age."""
        stale = {}
        for i, o in list(obs.items()):
            p = np.asarray(o.position_ned_m, dtype=float)
            v = np.asarray(o.velocity_ned_mps, dtype=float)
            seen = self._seen.get(i)
            if seen is not None and np.array_equal(seen[0], p) and np.array_equal(seen[1], v):
                age = t_s - seen[2]
                if age > 0.0:
                    stale[i] = age
                    obs[i] = replace(o, position_ned_m=p + v * min(age, STALE_MAX_S))
            else:
                self._seen[i] = (p.copy(), v.copy(), t_s)
        return stale

    # ------------------------------------------------------------------------------------------
    def _predict(self, j: str, grid: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Vehicle j's trajectory at the times `grid` (grid[0] = now): its latest plan (the plans are
        on the GCS, so this is Zhao's optional plan broadcast, spec §5; it keeps the coupling
        constraints consistent), continued past the plan's end under its last planned input; without
        a recent plan, its current state under its held command (Zhao: "current states plus their
        models")."""
        st = self.state[j]
        traj = np.empty((len(grid), self.nx))
        traj[0] = x
        use_plan = st.plan_x is not None and st.plan_t_s <= grid[0] < st.plan_grid[-1]
        u = st.plan_u[-1] if use_plan else st.held_ned_m[: self.d]
        for k in range(1, len(grid)):
            if use_plan and grid[k] <= st.plan_grid[-1] + 1e-9:
                for ax in range(self.nx):
                    traj[k, ax] = np.interp(grid[k], st.plan_grid, st.plan_x[:, ax])
            else:
                a, b = self._first_step_model(max(1, round((grid[k] - grid[k - 1]) / self.s.slot_s)))
                traj[k] = a @ traj[k - 1] + b @ u
        return traj

    def _context(self, t_s: float, obs, reference: FormationReference) -> dict:
        """Groups, anchor targets, and every observed vehicle's predicted trajectory (snapshot)."""
        groups = tuple(getattr(reference, "groups", ()) or ())
        if not groups:
            groups = (Group(None, tuple(self.ids), np.asarray(reference.leader_position_ned_m, dtype=float)),)
        slots = reference.slots_ned_m or {}
        group_of = {}
        for g in groups:
            for m in g.member_ids:
                group_of.setdefault(m, g)
        states = {}
        for j, o in obs.items():
            states[j] = np.concatenate(
                [
                    np.asarray(o.position_ned_m, float)[: self.d],
                    np.asarray(o.velocity_ned_mps, float)[: self.d],
                ]
            )
        return {
            "groups": groups,
            "group_of": group_of,
            "slots": slots,
            "x": states,
            "pred": {},
            "leader_slot": np.asarray(reference.leader_slot_ned_m, dtype=float),
            "obstacles": tuple(getattr(reference, "obstacles", ()) or ()),
        }

    def _neighbours(self, ctx, g) -> dict:
        """Cost neighbours of every observed wingman of group g: its `neighbours` closest members
        (inf-norm) within d_com (Zhao §4.6 item 6). Zhao assumes every wingman has a directed path to
        the leader (§4.4); where the closest-neighbour graph breaks that (a pair beyond d_com of the
        rest, e.g. after a rejoin from 15 m), project choice: that wingman takes the group leader as
        its one neighbour, without the range row (it is out of range), so it closes up.
        Returns id -> (neighbours, range rows on)."""
        key = ("nbrs", g.leader_id, g.member_ids)
        if key in ctx:
            return ctx[key]
        d, s = self.d, self.s
        members = [m for m in g.member_ids if m in ctx["x"]]
        out: dict = {}
        if g.leader_id is None:
            ctx[key] = out
            return out
        for i in members:
            if i == g.leader_id:
                continue
            cands = []
            for j in members:
                if j != i:
                    dist = float(np.max(np.abs(ctx["x"][j][:d] - ctx["x"][i][:d])))
                    if dist <= s.d_com_m:
                        cands.append((dist, j))
            out[i] = ([j for _dist, j in sorted(cands)[: s.neighbours]], True)
        # who reaches the leader along the edges i -> neighbour
        reach = {g.leader_id}
        changed = True
        while changed:
            changed = False
            for i, (nb, _on) in out.items():
                if i not in reach and any(j in reach for j in nb):
                    reach.add(i)
                    changed = True
        for i in out:
            if i not in reach:
                out[i] = ([g.leader_id], False) if g.leader_id in ctx["x"] else ([], False)
        ctx[key] = out
        return out

    def _slot(self, ctx, i) -> np.ndarray:
        v = ctx["slots"].get(i)
        return np.zeros(3) if v is None else np.asarray(v, dtype=float)

    def _first_step_model(self, gap_slots: int) -> tuple[np.ndarray, np.ndarray]:
        """Model over the first predicted step, which lasts until the vehicle's next update (its
        command is held that long): gap_slots * slot_s, = Ts for round robin and synchronous.
        Project choice: with (1,2,1,3) the leader holds 0.2 s and the wingmen 0.4 s, and planning
        their first step as 0.3 s would let the wingmen overshoot the speed limit by ~20 %."""
        hit = self._gap_models.get(gap_slots)
        if hit is None:
            s = self.s
            hit = position_command_model(gap_slots * s.slot_s, s.dims, s.horizontal, s.vertical)
            self._gap_models[gap_slots] = hit
        return hit

    def _gap(self, i: str, slot: int) -> int:
        if self.s.synchronous:
            return self.cycle_slots
        m = len(self.schedule)
        for g in range(1, m + 1):
            if self.schedule[(slot + g) % m] == i:
                return g
        return m

    def _update_vehicle(self, i: str, t_s: float, obs, ctx, info: PlannerStepInfo) -> np.ndarray:
        s, n, d = self.s, self.n, self.d
        st = self.state[i]
        o = obs[i]
        gap_slots = self._gap(i, self.last_slot)
        hold_s = gap_slots * s.slot_s
        grid = t_s + np.concatenate([[0.0], hold_s + s.sample_time_s * np.arange(n)])

        def pred(j: str) -> np.ndarray:  # neighbours on this vehicle's time grid, from the snapshot
            key = (j, gap_slots)
            if key not in ctx["pred"]:
                ctx["pred"][key] = self._predict(j, grid, ctx["x"][j])
            return ctx["pred"][key]

        p0_ned = np.asarray(o.position_ned_m, dtype=float)
        x0 = np.concatenate([p0_ned[:d], np.asarray(o.velocity_ned_mps, float)[:d]])
        g = ctx["group_of"].get(i)
        if g is None:  # in no group: keep flying the held command
            info.fallbacks[i] = "hold"
            info.extra["status"][i] = "no group"
            return st.held_ned_m
        target = np.asarray(g.target_ned_m, dtype=float)
        lead_slot = self._slot(ctx, g.leader_id) if g.leader_id is not None else ctx["leader_slot"]
        slot_i = self._slot(ctx, i)
        anchor = target + (slot_i - lead_slot) if g.leader_id != i else target.copy()
        down_cmd = float(anchor[2])
        # role and reference trajectory x_ref[s], s = 0..N, and u_e[t], t = 0..N-1
        nbrs, in_range = self._neighbours(ctx, g).get(i, ([], False))
        if nbrs:
            role_key = ("wing", len(nbrs))
            refs = []
            for j in nbrs:
                lij = np.zeros(self.nx)
                lij[:d] = (slot_i - self._slot(ctx, j))[:d]
                refs.append(pred(j) + lij)
            x_ref = np.mean(refs, axis=0)
        else:
            role_key = "leader"
            x_ref = np.zeros((n + 1, self.nx))
            x_ref[:, :d] = anchor[:d]
        if not (np.all(np.isfinite(x_ref)) and math.isfinite(down_cmd)):
            # a NaN target or slot: documented safe behaviour, hold where it is
            info.fallbacks[i] = "hold"
            info.extra["status"][i] = "non-finite reference"
            st.plan_u = st.plan_x = None
            return p0_ned.copy()
        u_e = x_ref[1:, :d]
        role = self.roles[role_key]
        qp = self.qps[i]
        qp.set_role(role_key, role.stage_weight, role.p_term, s.input_weight)
        # linear cost terms (the quadratic form is doubled in _p_values: q = -2 W ref)
        q = qp.q
        r_w = s.input_weight
        for t in range(n):
            q[qp.iu(t, 0) : qp.iu(t, 0) + d] = -2.0 * r_w * u_e[t]
        for k in range(1, n):
            q[qp.ix(k, 0) : qp.ix(k, 0) + self.nx] = -2.0 * role.stage_weight * x_ref[k]
        q[qp.ix(n, 0) : qp.ix(n, 0) + self.nx] = -2.0 * role.p_term @ x_ref[n]
        # rows
        qp.reset_rows()
        l, u = qp.l, qp.u
        a0, b0 = self._first_step_model(gap_slots)
        ax0 = a0 @ x0
        qp.a_data[qp.b0_idx] = -b0[qp.b0_pos]
        l[qp.dyn.start : qp.dyn.start + self.nx] = ax0
        u[qp.dyn.start : qp.dyn.start + self.nx] = ax0
        l[qp.dyn.start + self.nx : qp.dyn.stop] = 0.0
        u[qp.dyn.start + self.nx : qp.dyn.stop] = 0.0
        vmax = s.max_speed_mps - role.margin_v[1:]
        u[qp.vel] = np.repeat(vmax, d)
        l[qp.vel] = -np.repeat(vmax, d)
        path = self._reference_path(i, grid, x0, x_ref, u_e, role)
        a_data = qp.a_data
        w = self.w_bound
        lpos = role.lpos

        def face_margin(normal: np.ndarray, point: int) -> float:
            if not np.any(w):
                return 0.0
            return float(sum(np.abs(normal @ lpos[j]) @ w for j in range(point)))

        def set_face(slot_k: int, pair_k: int, normal: np.ndarray, lower: float) -> None:
            a_data[qp.face_idx[slot_k, pair_k]] = normal
            row = qp.face_rows[slot_k][pair_k]
            l[row] = lower
            u[row] = _INF

        # obstacles: known polytopes + sensed ones this vehicle (or a group mate) has seen

        def shared(ob_id: str) -> bool:
            # (a group may name ids this planner does not fly: they have sensed nothing)
            return s.share_sightings and any(
                ob_id in self.state[m].sensed for m in g.member_ids if m in self.state
            )

        reach = 2.0 * s.max_speed_mps * n * s.sample_time_s
        alt_now = -down_cmd if d == 2 else -p0_ned[2]
        live_ids = set()
        obstacle_faces = []  # every obstacle this vehicle knows, for the t = 0 check
        chosen = []
        h_star = _INF
        for ob in ctx["obstacles"]:
            live_ids.add(ob.id)
            inflated, a2, b2, a3, b3 = self._obstacle(ob)
            if isinstance(inflated, Cylinder):
                a2, b2, a3, b3 = _oriented_polygon(inflated, p0_ned[:2])
            in_alt = inflated.alt_min_m <= alt_now <= inflated.alt_max_m
            if d == 2 and not in_alt:
                continue
            dist = float(ob.shape.horizontal_distance_m(p0_ned))
            if ob.sensed:
                in_range = (
                    dist <= s.sensor_range_m
                    and (d == 3 or in_alt)
                    and (
                        ob.shape.alt_min_m - s.sensor_range_m
                        <= -p0_ned[2]
                        <= ob.shape.alt_max_m + s.sensor_range_m
                    )
                )
                if in_range:
                    st.sensed.add(ob.id)
                    a_h, b_h = (a2, b2) if d == 2 else (a3, b3)
                    # (4.20) while the vehicle's reference (its plan from before it saw the obstacle)
                    # runs through it; in the sample-point mode always while in range (thesis).
                    if s.step_constraint and (
                        s.sample_point_obstacles
                        or any(polytope_segment_enters(a_h, b_h, path[k], path[k + 1]) for k in range(n))
                    ):
                        h_star = min(h_star, float(inflated.horizontal_distance_m(p0_ned)))
                if ob.id not in st.sensed and not shared(ob.id):
                    continue
            obstacle_faces.append((a2, b2) if d == 2 else (a3, b3))
            if dist <= reach + s.sensor_range_m:
                chosen.append((dist, ob.id, (a2, b2) if d == 2 else (a3, b3)))
        st.sensed &= live_ids
        chosen.sort(key=lambda c: c[0])
        active_obs = [c[2] for c in chosen[: s.max_obstacles]]

        def fill_obstacles(path: np.ndarray) -> None:
            """Obstacle rows from a reference path (see the module docstring)."""
            for slot_k in range(s.max_obstacles):
                for row in qp.face_rows[slot_k]:
                    l[row], u[row] = -_INF, _INF
            for slot_k, (a_h, b_h) in enumerate(active_obs):
                fill_one(slot_k, a_h, b_h, path)

        def fill_one(slot_k, a_h, b_h, path) -> None:
            if s.sample_point_obstacles:
                margins = path @ a_h.T - b_h
                for pair_k, (t, pt) in enumerate(qp.pairs):
                    if pt != t + 1:
                        continue
                    j = int(np.argmax(margins[pt]))
                    if math.isfinite(h_star) and polytope_segment_enters(a_h, b_h, path[0], path[pt]):
                        # the reference point lies past the obstacle: a binary-MIQP constrained by
                        # (4.20) would keep the point on the near side, so take the face we are outside of
                        j = int(np.argmax(margins[0]))
                    if margins[pt, j] <= reach:
                        set_face(slot_k, pair_k, a_h[j], b_h[j] + face_margin(a_h[j], pt))
                return
            if any(polytope_segment_enters(a_h, b_h, path[k], path[k + 1]) for k in range(n)):
                # The reference runs through this obstacle (a pop-up just sensed, or a plan that
                # cut a corner), so its faces would conflict. Project choice: one face for every
                # segment, among those the current position is outside of (always feasible by
                # braking), the one whose half-space keeps most of the way to the reference's
                # end point: a slanted face, so the plan slides around instead of stalling head-on.
                m0 = path[0] @ a_h.T - b_h
                goal = x_ref[n, :d] if np.all(np.isfinite(x_ref[n, :d])) else path[-1]
                score = np.where(m0 >= 0.0, goal @ a_h.T - b_h, -np.inf)
                j = int(np.argmax(score)) if np.isfinite(score).any() else int(np.argmax(m0))
                gmat, hvec = np.repeat(a_h[j : j + 1], n, axis=0), np.full(n, b_h[j])
            else:
                gmat, hvec = segment_halfspaces(a_h, b_h, path, active_within_m=reach)
            for pair_k, (t, pt) in enumerate(qp.pairs):
                if np.isfinite(hvec[t]):
                    set_face(slot_k, pair_k, gmat[t], hvec[t] + face_margin(gmat[t], pt))

        fill_obstacles(path)
        # separation from the closest other vehicles (any group), both reaches when robust
        others = []
        for j, xj in ctx["x"].items():
            # The group leader leaves its own wingmen to keep clear of it (Zhao's coupling
            # constraints sit on graph edges, and the leader has none in its group): two plans that
            # both dodge each other squeeze a leader against an obstacle face. Except a wingman
            # whose last update fell back: it is braking or flying a stale plan, not dodging.
            trusted = not self.state[j].fell_back
            if j != i and not (trusted and g.leader_id == i and j in g.member_ids):
                dist = float(np.max(np.abs(xj[:d] - x0[:d])))
                if dist <= s.d_com_m:
                    others.append((dist, j))
        others.sort()
        for k_sep, (_dist, j) in enumerate(others[: s.max_avoid]):
            pj = pred(j)[:, :d]
            gmat, hvec = pair_separation_rows(path - pj, s.d_safe_m)
            if j in g.member_ids:  # formation mates: keep apart on the axis their slots separate them
                self._prefer_slot_axis(gmat, path - pj, (slot_i - self._slot(ctx, j))[:d])
            slot_k = s.max_obstacles + k_sep
            for pair_k, (t, pt) in enumerate(qp.pairs):
                lower = hvec[t] + float(gmat[t] @ pj[pt]) + 2.0 * face_margin(gmat[t], pt)
                set_face(slot_k, pair_k, gmat[t], lower)
        # range (4.12) with the cost neighbours
        for c, j in enumerate(nbrs if in_range else []):
            pj = pred(j)[:, :d]
            for pt in range(1, n + 1):
                rng = s.d_com_m - 2.0 * role.margin_axis[pt]
                base = qp.com.start + (c * n + (pt - 1)) * d
                l[base : base + d] = pj[pt] - rng
                u[base : base + d] = pj[pt] + rng
        # (4.20) step constraint as the inscribed 16-gon
        if math.isfinite(h_star):
            h = max(0.0, h_star - math.sqrt(2.0) * float(np.max(role.margin_axis[1, :2])))
            u[qp.step] = qp.step_normals @ x0[:2] + h * math.cos(math.pi / STEP_POLYGON_SIDES)
        info.extra.setdefault("h_star", {})[i] = h_star
        qp.qp.update(q=q, l=l, u=u, Ax=a_data)
        # (4.16) at t = 0: the measured state itself must lie in X (the untightened set). A state
        # pushed out of it by a disturbance (speed over the limit, inside an obstacle's margin) makes
        # the thesis's problem infeasible: that is how the non-robust controller "loses feasibility"
        # in Case 3, and what the tightening prevents. Checked, not solved: the QP has no x_0.
        speed_tol = INITIAL_STATE_TOL + s.initial_speed_tolerance_mps
        inside_faces = [(a_h, b_h) for a_h, b_h in obstacle_faces if np.all(a_h @ x0[:d] < b_h)]
        outside = float(np.max(np.abs(x0[d:]))) > s.max_speed_mps + speed_tol or bool(inside_faces)
        res = qp.qp.solve() if not outside else None
        if res is None:
            res = QpResult(False, None, "initial state outside X (4.16, t=0)", 0.0, 0, math.nan)
        elif not res.ok and active_obs and not s.sample_point_obstacles:
            # Rescue (project choice, a second guess at Zhao's binaries): the faces picked from the
            # previous plan can contradict each other once the vehicle has drifted off that plan
            # (e.g. a wingman cutting over a box's edge); pick them again from the straight line to
            # the reference's end point before falling back. (As a second candidate on every solve
            # it never won: over 3 steps the previous plan's faces are the cheaper ones.)
            fill_obstacles(self._straight_path(x0, x_ref[n, :d], grid))
            qp.qp.update(l=l, u=u, Ax=a_data)
            res2 = qp.qp.solve()
            info.solve_ms += res2.solve_ms
            if res2.ok:
                res = res2
                info.extra.setdefault("rescued", []).append(i)
        info.solve_ms += res.solve_ms
        info.extra["status"][i] = res.status
        self.stats["solves"] += 1
        down = down_cmd if d == 2 else None
        if res.ok:
            z = res.x
            u_plan = z[: n * d].reshape(n, d)
            xs = z[n * d : n * d + n * self.nx].reshape(n, self.nx)
            st.plan_pos = np.vstack([x0[:d], xs[:, :d]])
            st.plan_x = np.vstack([x0, xs])
            slack = z[n * d + n * self.nx :]
            if slack.size and float(np.max(slack)) > 1e-4:
                info.extra.setdefault("separation_slack_m", {})[i] = float(np.max(slack))
            st.plan_u = u_plan
            st.plan_t_s = t_s
            st.plan_grid = grid
            st.plan_down_m = down_cmd
            return self._command(u_plan[0], down)
        self.stats["failed"] += 1
        # fallbacks: previous plan's next input -> terminal law -> hold
        # (each candidate is flown only if its one-step prediction crosses no obstacle it knows)
        known = [
            self._obstacle(ob)[0]
            for ob in ctx["obstacles"]
            if not ob.sensed or ob.id in st.sensed or shared(ob.id)
        ]

        # Every other vehicle within d_com (a leader's own wingmen too: a vehicle that has fallen
        # back is not dodging anyone), with the inf-norm separation a fallback must keep from its
        # prediction: d_safe, or what is left now if a disturbance already ate into it (the
        # fallback must not make it worse). Noisy estimates: the untightened d_safe, no reach.
        near = []
        for j, xj in ctx["x"].items():
            if j != i:
                sep0 = float(np.max(np.abs(xj[:d] - x0[:d])))
                if sep0 <= s.d_com_m:
                    near.append((j, min(s.d_safe_m, sep0) - 1e-6))

        def separated(k: int, p_k: np.ndarray) -> bool:
            return all(float(np.max(np.abs(p_k - pred(j)[k, :d]))) >= need for j, need in near)

        def clear(inputs: list) -> bool:
            """Roll the model out over the horizon under `inputs` (then the terminal law): no
            segment may cross a known obstacle, the speed must stay within the limit and every
            predicted point must keep the separation above from the others' predictions."""
            x, p_prev = x0.copy(), p0_ned.copy()
            for k in range(n):
                a_k, b_k = (a0, b0) if k == 0 else (self.a, self.b)
                u_k = inputs[k] if k < len(inputs) else u_e[k] + role.k @ (x - x_ref[k])
                if not np.all(np.isfinite(u_k)):
                    return False
                x = a_k @ x + b_k @ u_k
                p = p_prev.copy()
                p[:d] = x[:d]
                if (
                    np.max(np.abs(x[d:])) > s.max_speed_mps
                    or any(sh.segment_intersects(p_prev, p) for sh in known)
                    or not separated(k + 1, x[:d])
                ):
                    return False
                p_prev = p
            return True

        age = int(np.searchsorted(st.plan_grid, t_s + 1e-9) - 1) if st.plan_u is not None else n
        if 1 <= age < n and clear(list(st.plan_u[age:])):
            info.fallbacks[i] = "previous_plan"
            return self._command(st.plan_u[age], down)
        u_tl = u_e[0] + role.k @ (x0 - x_ref[0])
        if clear([]):
            info.fallbacks[i] = "terminal_law"
            return self._command(u_tl, down)
        info.fallbacks[i] = "hold"
        st.plan_u = st.plan_x = None
        # hold = stop as fast as the position loop allows, then stay: the command that zeroes the
        # model's velocity after the first step (u = p + c v per axis), rather than u = p, which
        # lets a vehicle at 5 m/s coast ~2 m on (into what made the solve fail)
        # (offset capped at v_max Ts per axis: a hard stop from above the limit must not command a
        # reversal faster than the limit)
        c = -np.diag(a0[d:, d:]) / np.diag(b0[d:, :])
        cap = s.max_speed_mps * s.sample_time_s
        hold = x0[:d] + np.clip(c * x0[d:], -cap, cap)
        # Inside an obstacle's safety margin (the real vehicle strayed over it), or in the band just
        # outside it that the tightening keeps the plan out of, every solve stays infeasible until
        # the vehicle is clear: step out along the face it is least inside of / closest outside of,
        # to ESCAPE_M past the band (the command's offset along that normal is at least that much;
        # a brake that already points out harder is kept, the rest of the brake too).
        for a_h, b_h in obstacle_faces:
            m = a_h @ x0[:d] - b_h  # > 0 outside that face
            j = int(np.argmax(m))
            need = face_margin(a_h[j], n) + ESCAPE_M
            if m[j] < need:
                out = float(a_h[j] @ (hold - x0[:d]))
                hold = hold + a_h[j] * max(0.0, need - m[j] + ESCAPE_M - out)
        # Separation: where the brake's first predicted point comes within d_safe of another
        # vehicle's prediction, also step away from it along the axis that separates them most (the
        # brake is what the others expect: they predict a vehicle without a plan from its held
        # command, so they see the step too), unless the step would cut through a known obstacle's
        # margin (getting out of a margin, above, comes first: the step is then left out).
        for j, _need in near:
            p1 = (a0 @ x0 + b0 @ hold)[:d]
            rel = p1 - pred(j)[1, :d]
            k = int(np.argmax(np.abs(rel)))
            gap = abs(float(rel[k]))
            if gap < s.d_safe_m:
                side = 1.0 if rel[k] >= 0.0 else -1.0
                cand = hold.copy()
                cand[k] += side * (s.d_safe_m - gap + ESCAPE_M)
                q0, q1 = p0_ned.copy(), p0_ned.copy()
                q1[:d] = cand
                if not any(sh.segment_intersects(q0, q1) for sh in known):
                    hold = cand
        return self._command(hold, down)

    def _prefer_slot_axis(self, gmat: np.ndarray, rel_path: np.ndarray, offset: np.ndarray) -> None:
        """Adapter on pair_separation_rows: its axis is the one the reference path separates most,
        which locks a formation that has drifted to a diagonal (e.g. (-1, -1) instead of the slot
        offset (0, -1)) onto the wrong axis for good (the sequential convexification cannot switch
        within a solve). Project choice: when the slots separate the pair by >= d_safe on one axis and
        the reference step is already >= d_safe apart on that axis and side and that axis is within
        SLOT_AXIS_TIE_M of the widest one, use it (a near tie only: otherwise the lock is rigid)."""
        k = int(np.argmax(np.abs(offset)))
        if abs(offset[k]) < self.s.d_safe_m:
            return
        sign = 1.0 if offset[k] > 0 else -1.0
        side = sign * rel_path[:, k]
        pref = np.minimum(side[:-1], side[1:])
        best = np.minimum(np.abs(rel_path[:-1]), np.abs(rel_path[1:])).max(axis=1)
        ok = (pref >= self.s.d_safe_m) & (pref >= best - SLOT_AXIS_TIE_M)
        for t in np.nonzero(ok)[0]:
            gmat[t] = 0.0
            gmat[t, k] = sign

    def _command(self, u_plan: np.ndarray, down: float | None) -> np.ndarray:
        if self.d == 2:
            return np.array([u_plan[0], u_plan[1], down])
        return np.asarray(u_plan, dtype=float).copy()

    def _straight_path(self, x0: np.ndarray, goal: np.ndarray, grid: np.ndarray) -> np.ndarray:
        """Points along the straight line to `goal` at the speed limit on the solve's time grid."""
        p0 = x0[: self.d]
        gap = goal - p0
        dist = float(np.linalg.norm(gap))
        reach = np.minimum(self.s.max_speed_mps * (grid - grid[0]), dist)
        direction = gap / dist if dist > 1e-9 else np.zeros_like(gap)
        return p0 + reach[:, None] * direction

    def _reference_path(self, i, grid, x0, x_ref, u_e, role) -> np.ndarray:
        """Previous plan re-sampled on this solve's time grid (first point = current position), else
        the terminal law's rollout: the path the convexification picks faces and separation axes from."""
        n, d = self.n, self.d
        st = self.state[i]
        path = np.empty((n + 1, d))
        path[0] = x0[:d]
        if st.plan_x is not None and st.plan_t_s <= grid[0] < st.plan_grid[-1]:
            for k in range(1, n + 1):
                tk = min(grid[k], st.plan_grid[-1])
                for ax in range(d):
                    path[k, ax] = np.interp(tk, st.plan_grid, st.plan_pos[:, ax])
            return path
        x = x0.copy()
        for k in range(1, n + 1):
            a, b = self._first_step_model(max(1, round((grid[k] - grid[k - 1]) / self.s.slot_s)))
            x = a @ x + b @ (u_e[k - 1] + role.k @ (x - x_ref[k - 1]))
            path[k] = x[:d]
        return path
