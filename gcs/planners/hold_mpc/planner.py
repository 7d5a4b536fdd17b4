"""Input-hold, variable-horizon robust MPC of Zhao 2012, chapter 5 (the `hold_mpc` planner).

Spec: docs/methods/zhao2012_mpc_ch5-7.md §1.7, §2, §3, §6.1-6.2, §9 claims 1-8.
The top layer of the thesis's two-layer scheme: every T_MPC = N Td (5 Hz at N = 5) it solves a QP
for the follower quadrotor, re-initialized from the measured state (Theorem 3), and streams the
optimal state reference x_m (position + velocity) at the current time at rate_hz (50 Hz, the
thesis's Xbee uplink, §2.1, §7) to the onboard bottom layer (robust feedback linearization,
`controller: rfl`). Each vehicle given is an independent follower of the (virtual) leader: no
inter-vehicle constraints (the thesis flies one).

Uplink, a deviation from the thesis (measured, benchmarks/zhao_table54.py --uplink): besides x_m
the command carries the plan's acceleration (a_N = -g theta, a_E = g phi, a_D = -dT / m at the
current time) as the feed-forward a_r of the position loop (5.37). With position + velocity only
(the thesis's uplink; `planner.acceleration_feedforward = False`, module ACCELERATION_FEEDFORWARD),
our rfl position loop (2 rad/s, vehicles/control/translational.py) lags x_m, every re-plan starts
from that lagging state and the follower never settles: 0.29 m formation error without wind,
H stuck at 3-7, against 0.08 m and H at 1-2 with it.

Model (5.6), hover linearization of (5.1)-(5.4), [D] in spec §1.7, written here in NED (z down):
    state x = [pN pE pD  vN vE vD  phi theta psi  phi_dot theta_dot psi_dot]   (project ordering)
    input u = [dT tau_phi tau_theta tau_psi]  (thrust deviation from m g in N, torques in N m)
    a_N = -g theta, a_E = g phi, a_D = -dT / m, eta_ddot = tau / I  (small angles at psi = 0)
Mass and inertias: Table 5.2 (vehicles/airframes/hummingbird.yaml = QuadParams defaults).
ZOH discretization at Td = model_step_s = 0.04 s (Table 5.1). The planner never measures roll,
pitch or their rates (VehicleObservation has position, velocity, yaw): at a re-plan those model
states are carried over from the plan being flown (zero before the first plan; tilt clipped to
0.9 of its limit) and psi is 0 (the model is linearized at psi = 0; the bottom layer holds the
commanded yaw = the leader's yaw). So phi, theta are the model's NED tilt, in effect its
acceleration states (project choice).

Cost (5.7)-(5.8) with the unit time term of (5.21)-(5.22) (spec §2.4 [R/I]), quadratic norms:
    J = time_weight * H + sum_{t=0}^{N H - 1} ( x_e,t' Q x_e,t + u_t' R u_t ),   x_e = x - x_l - D
Q = diag(0.1 * 1_6, 1 * 1_6), R = 0.02 I_4 (Table 5.1). With the ordering above the 0.1 weights
fall on position and velocity, the 1 weights on the Euler angles and rates (the spec's ordering
[X Xdot Y Ydot Z Zdot ...] puts the same weights on the same physical states). x_l: the leader's
predicted state, CONSTANT VELOCITY from reference.leader_velocity_ned_mps over the whole horizon
(spec §2.5 [I]: the thesis does not say; a wand moves smoothly), zero attitude. D: the slot offset
(slot - leader slot, NED).

Input hold (§2.2): u(k+iN+j) = u(k+iN) for j < N, and the QP's decision variables live at the
block boundaries only, so the hold really shrinks the problem (the N-fold reduction of Remark 5):
per block b = 0..H-1 the held input U_b (4) and the block-start state X_b (12), plus X_H;
X_0 = x0 and X_{b+1} = A^N X_b + G_N U_b are equality rows. Every fine state is written out as
x_{b,j} = A^j X_b + G_j U_b (G_j = sum_{i<j} A^i B, precomputed): the constraint rows stay at EVERY
fine step (the thesis's guarantee and the obstacle segments between fine steps), each a row on
(X_b, U_b) (on X_{b+1} at the block's end), and the fine-step stage cost of a block is a constant
16 x 16 quadratic form on (X_b, U_b) whose linear term comes from the references (only q changes
per update). 4H + 12(H+1) variables: 172 at H = 10, N = 5, against 812 for the conventional MPC.
N = 1 is the conventional MPC (Remark 5) in the same code: a state at every Td, as large as it
should be. `fixed_horizon_steps` set = the conventional MPC of Table 5.4: N = 1, horizon fixed, no
terminal set (from 4 m away the slot cannot be reached in 2 s), terminal cost x_e' P x_e with P
the DARE solution for Table 5.1's Q, R (the usual stabilizing choice; project choice); it re-plans
every N Td like the proposed one. One gcs.planners.qp.SparseQp per (horizon, obstacle count),
built once and cached (HoldMpcPlanner builds the obstacle-free ones of every horizon when it is
made, `HoldMpc.prebuild`, so no update pays an OSQP setup; those with obstacles are built when
first needed). Warm start: the previous plan shifted (for H_prev - 1 exactly Theorem 1's
candidate), its duals shifted the same way (each row takes the dual of the same constraint one
block later, `_HorizonQp.dual_map`; the H_prev - 1 QP then needs ~90-130 iterations, not ~150);
without a plan (the first update) and in a rescan, the terminal law's path towards the slot with
its input held per block (dynamically consistent; it cut a rescan's time by a third). OSQP at
1e-3 absolute/relative accuracy (ten times below the margins after the first steps), no
polishing; a QP not solved to "solved" counts as infeasible. SparseQp gives no access to the
duals nor to max_iter, so `_HorizonQp` reaches into its OSQP object for both (qp.py is not ours).

Constraints at EVERY fine step j = 1..N H (spec §2.4 [R]), tightened (5.11)-(5.12):
- horizontal speed: inscribed regular octagon of the 2 m/s circle (4 two-sided rows
  |v . n_k| <= 2 cos(pi/8), n_k at 0, 45, 90, 135 deg): never more than 2 m/s, at least 1.85 m/s
  in every direction (project choice: a polygon keeps the QP linear; a per-axis box would allow
  2.83 m/s on the diagonal);
- |vD| <= 1.2 m/s (Table 5.1);
- |phi|, |theta| <= 0.35 rad (project choice: a plan the bottom layer can fly; g tan 0.35 =
  3.6 m/s^2);
- inputs |dT| <= 0.5 m g, |tau_phi|, |tau_theta| <= 0.35 N m, |tau_psi| <= 0.05 N m (project
  choice, Hummingbird rotors: arm 0.17 m x about 2 N of differential thrust; yaw from k_M / k_F);
- terminal set Q_f at step N H (variable horizon only), a box around the slot moving with the
  leader: |p_e| <= target_position_m, |v_e| <= target_velocity_mps per axis, and (project
  choice) |phi|, |theta| <= 0.15 rad, |phi_dot|, |theta_dot| <= 1.5 rad/s: without the attitude
  rows a plan reaches the box edge still tilted and the next one has to leave it; with them H
  stays at 1-2 once there (Q_f is still not invariant: now and then H jumps to ~5 and falls back);
- known obstacles (the shapes inflated by their margin_m; a Cylinder as its circumscribed 8-gon):
  gcs.planners.obstacle_constraints.segment_halfspaces on a reference path, one face per segment
  imposed on both predicted end points, so the whole straight segment between fine steps misses
  the obstacle. Reference path: the previous plan shifted (first point = the current position),
  then the slot's path, joined to where the previous plan ended by an offset that fades out over
  the horizon; where that goes through an obstacle, the shortest way round it (`route_around`: a
  visibility graph over its corners, which also picks the side). Rows for segments farther than
  2 m outside their face are switched off. A current position inside the inflated obstacle (the
  tracking error pushed it into the margin) shrinks it for that solve just enough to be outside.
  Sensed (pop-up) obstacles are treated like known ones once they exist (the thesis's ch. 5
  obstacle is Vicon-tracked: known).
- the slot itself may pass through an obstacle (the wand is moved round it): the reference
  path x_l + D is pushed out through one face of the obstacle grown by target_position_m + 0.05 m
  (`detour`, `safe_references`) and its velocity re-derived from it, so the follower waits beside
  the obstacle and goes round instead of facing an unreachable target set.
Tightening: margin_t = sum_{j<t} |c' L_j E| w (gcs.planners.tightening), L_{j+1} = (A + B K) L_j,
disturbance w = E d, d a constant acceleration over one Td with |d_i| <= disturbance_mps2 (E
integrates it: [Td^2/2; Td] on position/velocity). Obstacle rows use the per-axis position margins
(|g . e| <= sum_i |g_i| margin_i). Input rows use c' = K rows. K: LQR on the hover model with
Q_K = diag(1000 1_3, 300 1_3, 1_6), R_K = 0.02 I (project choice: Table 5.1 says LQR but gives no
weights; with the Table 5.1 Q, R themselves the slow closed loop accumulates 0.59 m of position
and 0.58 m/s of velocity margin over 100 steps at 0.5 m/s^2, which would empty the 0.1 m target
set; this K gives 0.047 m, 0.134 m/s, 0.076 rad). An empty tightened target set is refused
(ValueError) when the planner is built.

Choosing H (§2.3), NOT 20 QPs per update: Theorem 2's candidate H_prev - 1 only (the previous plan
shifted one block is feasible for it, nominally); near the slot (H_prev <= 2) the candidates are
{H_prev - 1, H_prev, H_prev + 1} (at least 1), the smallest J wins. At the start, and when no
candidate is feasible, a scan for the shortest feasible H, from a lower bound (at the start: the
distance to the box over the closing speed; in a rescan: the shortest untried H) upwards, then
compared with H + 1 by J (not in a rescan: there, next to the slot, the stage cost is tiny
against the unit time term and H + 1 won 1 of 40 rescans in the benchmark). Without obstacles
feasibility is taken as monotone in H and the scan bisects: at the start between the bound and
max_horizon_blocks, probed first (long horizons are the cheap QPs, ~75 iterations; this took
the start from 8.2 to 5.6 QPs and 27 to 17 ms, same H in 20 of 20 benchmark starts); in a rescan
it first probes the H the last rescan found (they come out at much the same H near the slot),
else gallops up (+1, +2, +4, ...). With obstacles it steps one block at a time, since
feasibility is then not monotone.
Iteration caps (project choice, measured with benchmarks/zhao_table54.py): FULL_ITER = 1000 for
Theorem 2's candidate (at H_prev = 1: H = 1) and for the conventional MPC's one QP;
PROBE_ITER = 300 for every other candidate and every scan probe, and a capped candidate simply
loses. Most of those are the nearly infeasible short horizons that OSQP needs thousands of
iterations to settle, and they made the p95 update time (at 1000-4000 iterations they were the
p95); at 200 the scan sometimes picked a longer H than the shortest feasible one (e.g. 7
instead of 6 after leaving Q_f), at 300 less often. A scan that finds nothing within PROBE_ITER
is repeated once at FULL_ITER before the planner falls back (rare and slow: in the wand mission
twice in 300 updates, next to the obstacle, 50-140 ms; without it one of them fell back to
"hold"). Where the time goes (N = 5, benchmark, 3000 updates, whole update): 46% of the updates
are H_prev - 1 (1.2 ms mean), 45% near the slot (1.0 ms), 7% rescans after Q_f was left (7 ms;
100 of the 150 updates above the p95 of 6.7 ms), and the 1-in-60 start scans (21 ms; the max,
43 ms). The conventional MPC's one QP needs 25 iterations (no terminal set), the proposed's
H_prev - 1 QP ~130 on a problem ~5 times cheaper per iteration: hence no speed-up on average.

Fallbacks (contract), in last_info.fallbacks: "previous_plan" (its tail covers now),
"terminal_law" (the Table 5.1 LQR on the linear model towards the (obstacle-safe) slot, the error
clipped to 0.5 m per axis so the fallback's own speed stays moderate; 2 s long; refused when its
path would enter an obstacle), "hold" (hold the current position). Bad observations (non-finite)
skip the solve and use the fallbacks; a vehicle missing from the observations gets its last
command again. last_info.extra: horizon_blocks, cost, solves per vehicle, search (per vehicle
SolveReport.log: every QP of the update as (phase, blocks, solve_ms, iterations, status)),
updated (the vehicles re-planned this step), horizon (PlannerStepInfo has no field for it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from gcs.obstacles import Cylinder, Prism
from gcs.planners.base import FormationReference, PlannerStepInfo, SetpointCommand, VehicleObservation
from gcs.planners.obstacle_constraints import segment_halfspaces
from gcs.planners.periodic_lq import dlqr
from gcs.planners.qp import SparseQp
from gcs.planners.quad_model import zoh
from gcs.planners.tightening import tightening_margins
from vehicles.quadcopter import QuadParams

GRAVITY_MPS2 = 9.81
NX, NU = 12, 4
# State indices (module docstring ordering).
POS, VEL, ANG, RATE = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
Q_DIAG = np.array([0.1] * 6 + [1.0] * 6)  # Table 5.1
R_DIAG = np.full(4, 0.02)  # Table 5.1
QK_DIAG = np.array([1000.0] * 3 + [300.0] * 3 + [1.0] * 6)  # tightening LQR (docstring)
MAX_TILT_RAD = 0.35
# Q_f also bounds the model's tilt and tilt rate (project choice): an arrival near hover can stay
# in Q_f with H = 1-2; without it the plan reaches the box edge still tilted and must leave it.
TERMINAL_INDEX = [0, 1, 2, 3, 4, 5, 6, 7, 9, 10]
TERMINAL_TILT_RAD = 0.15
TERMINAL_RATE_RADPS = 1.5
OBSTACLE_ACTIVE_WITHIN_M = 2.0
DETOUR_CLEARANCE_M = 0.05
TERMINAL_LAW_CLIP_M = 0.5
TERMINAL_LAW_S = 2.0
ACCELERATION_FEEDFORWARD = True
# OSQP accuracy 1e-3 (m, m/s, rad): ten times below the tightening margins after the first steps
# (0.008 m, 0.067 m/s at step 5); polishing rarely pays here; scaling=25 Ruiz passes (the states
# and inputs span 4 decades). max_iter is set per QP (FULL_ITER / PROBE_ITER below).
# adaptive_rho_interval fixed at 50 iterations: OSQP's default picks it from the measured setup
# time, which would make a plan depend on the machine's load.
QP_SETTINGS = dict(
    eps_abs=1e-3, eps_rel=1e-3, polishing=False, max_iter=1000, scaling=25, adaptive_rho_interval=50
)
_OCTAGON_DEG = (0.0, 45.0, 90.0, 135.0)
# Iteration caps (docstring, "Choosing H"): Theorem 2's candidate H_prev - 1 and the conventional
# MPC's one QP get FULL_ITER; every other candidate PROBE_ITER, and a capped candidate loses.
FULL_ITER = 1000
PROBE_ITER = 300


# ---------------------------------------------------------------------------------------------
# Model


def hover_model(model_step_s: float, params: QuadParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (5.6): the hover linearization, ZOH-discretized at model_step_s."""
    if not (math.isfinite(model_step_s) and model_step_s > 0):
        raise ValueError(f"model_step_s must be > 0, got {model_step_s}")
    p = params or QuadParams()
    ac = np.zeros((NX, NX))
    bc = np.zeros((NX, NU))
    for a in range(3):
        ac[a, 3 + a] = 1.0
        ac[6 + a, 9 + a] = 1.0
    ac[3, 7] = -GRAVITY_MPS2  # nose up tilts the thrust backwards: a_N = -g theta
    ac[4, 6] = GRAVITY_MPS2  # right roll: a_E = g phi
    bc[5, 0] = -1.0 / p.mass_kg  # more thrust: up (negative down)
    bc[9, 1] = 1.0 / p.ixx_kgm2
    bc[10, 2] = 1.0 / p.iyy_kgm2
    bc[11, 3] = 1.0 / p.izz_kgm2
    return zoh(ac, bc, model_step_s)


def disturbance_input(model_step_s: float) -> np.ndarray:
    """E (12, 3): a constant acceleration d over one step moves p by Td^2/2 d and v by Td d."""
    e = np.zeros((NX, 3))
    for a in range(3):
        e[a, a] = 0.5 * model_step_s**2
        e[3 + a, a] = model_step_s
    return e


def detour(
    path: np.ndarray, a: np.ndarray, b: np.ndarray, clearance_m: float = DETOUR_CLEARANCE_M
) -> np.ndarray:
    """The path with its points inside the obstacle {a x < b} grown by clearance_m put on ONE face
    of the grown obstacle.

    segment_halfspaces picks a face per segment; on a path straight through the obstacle the picks
    flip from one side to the other mid-way and no plan can satisfy both (a jump across the
    obstacle in one step). The face kept is the one the inside points are least deep behind (for
    a crossing through the middle of a square: a side face, the same for all of them), so the
    detour passes on one side. Points already outside are left alone.
    """
    margins = path @ a.T - (b + clearance_m)  # > 0 outside that face of the grown obstacle
    inside = np.all(margins < 0.0, axis=1)
    if not inside.any():
        return path
    face = int(np.argmax(np.min(margins[inside], axis=0)))
    out = path.copy()
    out[inside] -= margins[inside, face][:, None] * a[face]  # onto that face of the grown obstacle
    return out


def as_prism(shape) -> Prism:
    """A Prism as is; a Cylinder as its circumscribed 8-gon prism (what its halfspaces() are)."""
    if isinstance(shape, Prism):
        return shape
    if isinstance(shape, Cylinder):
        return shape.as_prism()
    raise TypeError(f"an obstacle must be a gcs.obstacles Prism or Cylinder, got {type(shape).__name__}")


def route_around(start, end, prism: Prism, clearance_m: float = DETOUR_CLEARANCE_M) -> np.ndarray:
    """Shortest horizontal polyline start -> end that keeps out of `prism` grown by clearance_m
    (a visibility graph over the corners of the prism grown a little more, Dijkstra): the way
    round a convex obstacle the plan will take, on the side that is shorter. (k, 3) points, the
    down coordinate interpolated along it."""
    inner = prism.inflated(clearance_m)
    outer = prism.inflated(2.0 * clearance_m)
    mid_d = -0.5 * (prism.alt_min_m + prism.alt_max_m)
    nodes = [np.asarray(start, float)[:2], np.asarray(end, float)[:2], *outer.vertices_ne_m]
    n = len(nodes)

    def visible(i: int, j: int) -> bool:
        a = np.array([nodes[i][0], nodes[i][1], mid_d])
        b = np.array([nodes[j][0], nodes[j][1], mid_d])
        return not inner.segment_intersects(a, b)

    dist = [math.inf] * n
    prev = [-1] * n
    dist[0] = 0.0
    done = [False] * n
    for _ in range(n):
        i = min((k for k in range(n) if not done[k]), key=lambda k: dist[k])
        if dist[i] == math.inf or i == 1:
            break
        done[i] = True
        for j in range(n):
            if not done[j] and j != i and visible(i, j):
                d = dist[i] + float(np.linalg.norm(nodes[j] - nodes[i]))
                if d < dist[j]:
                    dist[j], prev[j] = d, i
    if dist[1] == math.inf:  # start or end inside: no route, keep the straight line
        return np.array([start, end], dtype=float)
    chain = [1]
    while chain[-1] != 0:
        chain.append(prev[chain[-1]])
    pts2 = np.array([nodes[k] for k in reversed(chain)])
    seg = np.linalg.norm(np.diff(pts2, axis=0), axis=1)
    f = np.concatenate([[0.0], np.cumsum(seg)]) / max(float(seg.sum()), 1e-12)
    down = start[2] + f * (end[2] - start[2])
    return np.column_stack([pts2, down])


def _resample(polyline: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions (0..1) of the polyline's length."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = max(float(cum[-1]), 1e-12)
    return np.column_stack([np.interp(fractions * total, cum, polyline[:, k]) for k in range(3)])


@dataclass(frozen=True)
class HoldMpcSettings:
    hold_steps: int = 5  # N (Table 5.1)
    model_step_s: float = 0.04  # Td (Table 5.1)
    max_horizon_blocks: int = 20
    fixed_horizon_steps: int | None = None  # conventional MPC (N = 1, fixed horizon)
    max_horizontal_speed_mps: float = 2.0  # Table 5.1
    max_vertical_speed_mps: float = 1.2  # Table 5.1
    target_position_m: float = 0.1
    target_velocity_mps: float = 0.2
    disturbance_mps2: float = 0.5
    time_weight: float = 1.0

    def __post_init__(self) -> None:
        if int(self.hold_steps) != self.hold_steps or self.hold_steps < 1:
            raise ValueError(f"hold_steps must be an integer >= 1, got {self.hold_steps}")
        if int(self.max_horizon_blocks) != self.max_horizon_blocks or self.max_horizon_blocks < 1:
            raise ValueError(f"max_horizon_blocks must be an integer >= 1, got {self.max_horizon_blocks}")
        if self.fixed_horizon_steps is not None and (
            int(self.fixed_horizon_steps) != self.fixed_horizon_steps or self.fixed_horizon_steps < 1
        ):
            raise ValueError(f"fixed_horizon_steps must be an integer >= 1, got {self.fixed_horizon_steps}")
        for name in (
            "model_step_s",
            "max_horizontal_speed_mps",
            "max_vertical_speed_mps",
            "target_position_m",
            "target_velocity_mps",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("disturbance_mps2", "time_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")

    @property
    def conventional(self) -> bool:
        return self.fixed_horizon_steps is not None

    @property
    def block_steps(self) -> int:
        """Fine steps per decision block: N, or 1 for the conventional MPC."""
        return 1 if self.conventional else int(self.hold_steps)

    @property
    def update_period_s(self) -> float:
        """Time between MPC updates: N Td (the conventional MPC re-plans every N Td too)."""
        return self.hold_steps * self.model_step_s


@dataclass
class Plan:
    """One MPC solution: fine states x_0..x_T (x_0 = the state it started from) and inputs."""

    t0_s: float
    step_s: float
    states: np.ndarray  # (T+1, 12)
    inputs: np.ndarray  # (blocks, 4)
    block_steps: int
    horizon_blocks: int
    cost: float
    source: str = "mpc"  # "mpc" | "terminal_law"
    qp: object = None  # the _HorizonQp that made it and its duals (the next update's warm start)
    duals: np.ndarray | None = None

    @property
    def end_s(self) -> float:
        return self.t0_s + (len(self.states) - 1) * self.step_s

    def acceleration_at(self, t_s: float, mass_kg: float) -> np.ndarray:
        """The model's acceleration (a_N = -g theta, a_E = g phi, a_D = -dT / m) at t_s."""
        x = self.state_at(t_s)
        k = int(math.floor((t_s - self.t0_s) / self.step_s)) // max(self.block_steps, 1)
        thrust = self.inputs[min(max(k, 0), len(self.inputs) - 1), 0] if len(self.inputs) else 0.0
        return np.array([-GRAVITY_MPS2 * x[7], GRAVITY_MPS2 * x[6], -thrust / mass_kg])

    def state_at(self, t_s: float) -> np.ndarray:
        """Linear interpolation between fine steps; the last state after the end."""
        s = (t_s - self.t0_s) / self.step_s
        if s <= 0.0:
            return self.states[0].copy()
        k = int(math.floor(s))
        if k >= len(self.states) - 1:
            return self.states[-1].copy()
        f = s - k
        return (1.0 - f) * self.states[k] + f * self.states[k + 1]


@dataclass
class SolveReport:
    ok: bool
    plan: Plan | None
    solve_ms: float
    solves: int
    candidates: list[int] = field(default_factory=list)
    full_search: bool = False
    status: str = ""
    # Every QP of the update: (phase, blocks, solve_ms, iterations, status); phase "fixed"
    # (conventional), "start" (first scan), "shift" (H_prev - 1), "near" ({1, 2, 3}), "rescan".
    log: list = field(default_factory=list)


class _HorizonQp:
    """The QP for one horizon, condensed within each hold block: variables [U_0..U_{H-1};
    X_0..X_H] (held input and block-start state of every block, X_0 = x0 as an equality row).
    The fine state j steps into block b is x_{b,j} = A^j X_b + G_j U_b (G_j = sum_{i<j} A^i B,
    precomputed), so every fine-step row (speed, tilt, obstacles, all tightened) is a row on
    (X_b, U_b) and the fine-step stage cost of a block a constant quadratic form on (X_b, U_b).
    N = 1 (the conventional MPC) gives the usual sparse QP with a state at every Td."""

    def __init__(self, core: HoldMpc, blocks: int, n_obstacles: int) -> None:
        s = core.settings
        nb = self.nb = s.block_steps
        self.blocks = blocks
        t_steps = self.t_steps = blocks * nb
        self.n_obs = n_obstacles
        nu = self.nu = NU * blocks
        self.nvar = nu + NX * (blocks + 1)
        self.apow, self.gsum = core.apow, core.gsum  # A^j, G_j for j = 0..nb
        self.p_terminal = core.p_terminal

        def xcol(b: int) -> int:  # first column of X_b, b = 0..H
            return nu + NX * b

        self.xcol = xcol
        rows, cols, vals = [], [], []

        def put(r0: int, c0: int, m: np.ndarray) -> None:
            rr, cc = np.nonzero(m)
            rows.extend((r0 + rr).tolist())
            cols.extend((c0 + cc).tolist())
            vals.extend(m[rr, cc].tolist())

        def put_point(r0: int, k: int, c: np.ndarray) -> None:
            """Rows c x_k on fine step k = b nb + j (1 <= j <= nb): on X_{b+1} at the block's end,
            else c A^j on X_b and c G_j on U_b."""
            b, j = divmod(k - 1, nb)
            j += 1
            if j == nb:
                put(r0, xcol(b + 1), c)
            else:
                put(r0, xcol(b), c @ self.apow[j])
                put(r0, NU * b, c @ self.gsum[j])

        r = 0
        put(r, xcol(0), np.eye(NX))  # X_0 = x0
        r += NX
        # Dynamics per block: -X_{b+1} + A^nb X_b + G_nb U_b = 0.
        for b in range(blocks):
            put(r, xcol(b + 1), -np.eye(NX))
            put(r, xcol(b), self.apow[nb])
            put(r, NU * b, self.gsum[nb])
            r += NX
        self.n_eq = r
        # State rows at every fine step k = 1..T.
        self.r_state = r
        srows = core.state_rows
        for k in range(1, t_steps + 1):
            put_point(r, k, srows)
            r += len(srows)
        # Input rows per block.
        self.r_input = r
        for i in range(blocks):
            put(r, NU * i, np.eye(NU))
            r += NU
        # Terminal set rows (variable horizon only), on X_H.
        self.r_term = r
        if not s.conventional:
            put(r, xcol(blocks), np.eye(NX)[TERMINAL_INDEX])
            r += len(TERMINAL_INDEX)
        # Obstacle rows: per obstacle, for k = 1..T the row of segment k-1 and (k <= T-1) of
        # segment k, on the position of x_k. Pattern: every column the position of an inner
        # fine step can depend on (placeholder 1.0), or X_{b+1}'s position at a block's end.
        self.r_obs = r
        inner_cols_x = (
            np.nonzero(np.any(np.abs(np.array(self.apow[1:nb])[:, POS]) > 0, axis=(0, 1)))[0]
            if nb > 1
            else np.zeros(0, int)
        )
        inner_cols_u = (
            np.nonzero(np.any(np.abs(np.array(self.gsum[1:nb])[:, POS]) > 0, axis=(0, 1)))[0]
            if nb > 1
            else np.zeros(0, int)
        )
        self.obs = []  # per obstacle: (rows, t, k, index into A.data (E, w), coefficient maps (E, 3, w))
        obs_entries = []
        for _ in range(n_obstacles):
            entries = []
            for k in range(1, t_steps + 1):
                b, j = divmod(k - 1, nb)
                j += 1
                for t in (k - 1, k):
                    if t > t_steps - 1:
                        continue
                    if j == nb:
                        cc = xcol(b + 1) + np.arange(3)
                    else:
                        cc = np.concatenate([xcol(b) + inner_cols_x, NU * b + inner_cols_u])
                    rows.extend([r] * len(cc))
                    cols.extend(cc.tolist())
                    vals.extend([1.0] * len(cc))
                    entries.append((r, t, k, j, cc))
                    r += 1
            obs_entries.append(entries)
        self.m = r
        # What each row means, to carry duals from one QP to a shifted one (warm start).
        keys = [("x0", i) for i in range(NX)]
        keys += [("dyn", b, i) for b in range(blocks) for i in range(NX)]
        keys += [("state", k, i) for k in range(1, t_steps + 1) for i in range(len(srows))]
        keys += [("input", b, i) for b in range(blocks) for i in range(NU)]
        keys += [("term", i) for i in range(self.r_obs - self.r_term)]
        keys += [("obs", o, e[2], e[1]) for o, entries in enumerate(obs_entries) for e in entries]
        self.row_keys = keys
        self.row_of = {key: i for i, key in enumerate(keys)}
        self._dual_maps: dict = {}
        amat = sp.csc_matrix((vals, (rows, cols)), shape=(self.m, self.nvar))
        amat.sort_indices()
        self.amat = amat
        self.ax = amat.data.copy()
        if n_obstacles:
            lookup = {}
            for c in range(self.nvar):
                for p in range(amat.indptr[c], amat.indptr[c + 1]):
                    lookup[(int(amat.indices[p]), c)] = p
            maps_inner = [
                np.hstack([self.apow[j][POS][:, inner_cols_x], self.gsum[j][POS][:, inner_cols_u]])
                for j in range(nb)
            ]
            for entries in obs_entries:
                groups = {}
                for row, t, k, j, cc in entries:
                    g = groups.setdefault(j == nb, ([], [], [], [], []))
                    g[0].append(row)
                    g[1].append(t)
                    g[2].append(k)
                    g[3].append([lookup[(row, int(c))] for c in cc])
                    g[4].append(np.eye(3) if j == nb else maps_inner[j])
                self.obs.append(
                    [
                        (np.array(g[0]), np.array(g[1]), np.array(g[2]), np.array(g[3]), np.array(g[4]))
                        for g in groups.values()
                    ]
                )

        # Cost: per block the fine-step stage sum_{j<nb} x_{b,j}' Q x_{b,j} + nb U_b' R U_b on
        # z_b = [X_b; U_b] (times 2: OSQP's 1/2 z'Pz); X_H: 2 P_term (conventional) or nothing.
        blk = core.block_hessian  # (16, 16) on [X_b; U_b]
        for b in range(blocks):
            zc = np.concatenate([xcol(b) + np.arange(NX), NU * b + np.arange(NU)])
            rr, cc = np.nonzero(blk)
            rows_p = zc[rr]
            cols_p = zc[cc]
            if b == 0:
                prow, pcol, pval = [rows_p], [cols_p], [blk[rr, cc]]
            else:
                prow.append(rows_p)
                pcol.append(cols_p)
                pval.append(blk[rr, cc])
        if s.conventional:
            c_t = xcol(blocks)
            pt = 2.0 * core.p_terminal
            rr, cc = np.nonzero(pt)
            prow.append(c_t + rr)
            pcol.append(c_t + cc)
            pval.append(pt[rr, cc])
        self.pmat = sp.csc_matrix(
            (np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))), shape=(self.nvar, self.nvar)
        )
        self.block_q = core.block_linear  # (nb, 16, 12): -2 M_j' Q, stage reference -> q on z_b

        # Fixed bounds (state and input limits with their margins); obstacles start switched off.
        self.l0 = np.full(self.m, -np.inf)
        self.u0 = np.full(self.m, np.inf)
        self.l0[: self.n_eq] = 0.0
        self.u0[: self.n_eq] = 0.0
        lim = core.state_limits
        for k in range(1, t_steps + 1):
            rr = self.r_state + (k - 1) * len(lim)
            bound = lim - core.state_margin(k)
            self.l0[rr : rr + len(lim)] = -bound
            self.u0[rr : rr + len(lim)] = bound
        for i in range(blocks):
            rr = self.r_input + NU * i
            bound = core.input_limits - core.input_margin(i * nb)
            self.l0[rr : rr + NU] = -bound
            self.u0[rr : rr + NU] = bound
        self.terminal_box = None if s.conventional else core.terminal_box(t_steps)
        self.qp = SparseQp(self.pmat, np.zeros(self.nvar), self.amat, self.l0, self.u0, **QP_SETTINGS)
        self.max_iter = QP_SETTINGS["max_iter"]
        self.last_x: np.ndarray | None = None
        self.last_y: np.ndarray | None = None

    def dual_map(self, old: _HorizonQp, shift_blocks: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows of this QP and the rows of `old` that mean the same constraint shifted by
        shift_blocks blocks (cached)."""
        key = (id(old), shift_blocks)
        hit = self._dual_maps.get(key)
        if hit is None:
            s = shift_blocks
            sf = s * self.nb
            new_rows, old_rows = [], []
            for i, k in enumerate(self.row_keys):
                kind = k[0]
                if kind == "dyn" or kind == "input":
                    ok = (kind, k[1] + s, k[2])
                elif kind == "state":
                    ok = (kind, k[1] + sf, k[2])
                elif kind == "obs":
                    ok = (kind, k[1], k[2] + sf, k[3] + sf)
                elif kind == "term":
                    ok = k
                else:
                    continue
                j = old.row_of.get(ok)
                if j is not None:
                    new_rows.append(i)
                    old_rows.append(j)
            hit = self._dual_maps[key] = (np.array(new_rows, int), np.array(old_rows, int))
        return hit

    def set_max_iter(self, max_iter: int) -> None:
        if max_iter != self.max_iter:
            self.qp.set_max_iter(max_iter)
            self.max_iter = max_iter

    def solve(
        self, x0, refs, obstacles, warm
    ) -> tuple[bool, np.ndarray | None, np.ndarray | None, float, str, int]:
        """refs (T+1, 12) reference states; obstacles: list of (G (T,3), h (T,), margins (T+1,3))."""
        t_steps, nb, blocks = self.t_steps, self.nb, self.blocks
        zq = np.einsum("jcn,bjn->bc", self.block_q, refs[:t_steps].reshape(blocks, nb, NX))
        q = np.empty(self.nvar)
        q[: self.nu] = zq[:, NX:].ravel()
        q[self.nu : self.nu + NX * blocks] = zq[:, :NX].ravel()
        q[self.nu + NX * blocks :] = 0.0
        if self.terminal_box is None:  # conventional: terminal cost on the error
            q[self.xcol(blocks) :] = -2.0 * self.p_terminal @ refs[-1]
        lo, up = self.l0.copy(), self.u0.copy()
        lo[:NX] = x0
        up[:NX] = x0
        if self.terminal_box is not None:
            r = self.r_term
            tgt = refs[-1, TERMINAL_INDEX]
            lo[r : r + len(tgt)] = tgt - self.terminal_box
            up[r : r + len(tgt)] = tgt + self.terminal_box
        ax = None
        if self.n_obs:
            ax = self.ax.copy()
            for groups, (g, h, marg) in zip(self.obs, obstacles, strict=True):
                for rows, ts, ks, idx, maps in groups:
                    gt, ht = g[ts], h[ts]
                    on = np.isfinite(ht)
                    gt = np.where(on[:, None], gt, 0.0)
                    ax[idx] = np.einsum("ed,edw->ew", gt, maps)
                    lo[rows] = np.where(on, ht + np.sum(np.abs(gt) * marg[ks], axis=1), -np.inf)
        self.qp.update(q=q, l=lo, u=up, Ax=ax)
        if warm is not None:
            x_warm, y_warm = warm
            if y_warm is None:
                y_warm = np.zeros(self.m)
            self.qp.warm_start(x_warm, y_warm)
        res = self.qp.solve()
        if not res.ok or res.status != "solved":
            return False, None, None, res.solve_ms, res.status, res.iterations
        z = res.x
        self.last_y = res.y if res.y is not None and len(res.y) == self.m else None
        u = z[: self.nu].reshape(blocks, NU)
        xb = z[self.nu :].reshape(blocks + 1, NX)
        fine = np.einsum("jmn,bn->bjm", self.apow[:nb], xb[:-1]) + np.einsum("jmn,bn->bjm", self.gsum[:nb], u)
        xs = np.vstack([fine.reshape(t_steps, NX), xb[-1:]])
        xs[0] = x0
        self.last_x = z
        return True, xs, u, res.solve_ms, res.status, res.iterations


class HoldMpc:
    """The optimization core: one follower, full 12-state x0 given (for tests on the linear model)."""

    def __init__(self, settings: HoldMpcSettings | None = None, params: QuadParams | None = None) -> None:
        self.settings = s = settings or HoldMpcSettings()
        self.params = params or QuadParams()
        self.a, self.b = hover_model(s.model_step_s, self.params)
        self.q = np.diag(Q_DIAG)
        self.r = np.diag(R_DIAG)
        self.k_lqr, self.p_terminal = dlqr(self.a, self.b, self.q, self.r)  # Table 5.1 LQR
        self.k_tight, _ = dlqr(self.a, self.b, np.diag(QK_DIAG), self.r)
        self.a_cl = self.a + self.b @ self.k_tight
        # Within a hold block: x_{b,j} = A^j X_b + G_j U_b, G_j = sum_{i<j} A^i B (j = 0..N).
        nb = s.block_steps
        self.apow = np.empty((nb + 1, NX, NX))
        self.gsum = np.empty((nb + 1, NX, NU))
        self.apow[0], self.gsum[0] = np.eye(NX), 0.0
        for j in range(nb):
            self.apow[j + 1] = self.a @ self.apow[j]
            self.gsum[j + 1] = self.a @ self.gsum[j] + self.b
        # The block's fine-step stage cost as a quadratic form on z_b = [X_b; U_b]: Hessian (times
        # 2, OSQP's 1/2 z'Pz) and the map from the stage references to its linear term.
        maps = np.concatenate([self.apow[:nb], self.gsum[:nb]], axis=2)  # (nb, 12, 16)
        hess = 2.0 * np.einsum("jmc,m,jmd->cd", maps, Q_DIAG, maps)
        hess[NX:, NX:] += 2.0 * nb * np.diag(R_DIAG)
        self.block_hessian = 0.5 * (hess + hess.T)
        self.block_linear = -2.0 * np.einsum("jmc,m->jcm", maps, Q_DIAG)  # (nb, 16, 12)
        self.e = disturbance_input(s.model_step_s)
        w = np.full(3, s.disturbance_mps2)
        rows = []
        for deg in _OCTAGON_DEG:
            c = np.zeros(NX)
            c[3], c[4] = math.cos(math.radians(deg)), math.sin(math.radians(deg))
            rows.append(c)
        for i in (5, 6, 7):  # vD, phi, theta
            c = np.zeros(NX)
            c[i] = 1.0
            rows.append(c)
        self.state_rows = np.array(rows)
        oct_bound = s.max_horizontal_speed_mps * math.cos(math.pi / 8.0)
        self.state_limits = np.array([oct_bound] * 4 + [s.max_vertical_speed_mps, MAX_TILT_RAD, MAX_TILT_RAD])
        weight = self.params.mass_kg * GRAVITY_MPS2
        self.input_limits = np.array([0.5 * weight, 0.35, 0.35, 0.05])
        if s.conventional:
            self.max_steps = int(s.fixed_horizon_steps)
        else:
            self.max_steps = s.block_steps * s.max_horizon_blocks
        steps = self.max_steps
        self._state_margins = tightening_margins(self.state_rows, self.a_cl, self.e, w, steps)
        self._error_margins = tightening_margins(np.eye(6, NX), self.a_cl, self.e, w, steps)
        self._terminal_margins = tightening_margins(np.eye(NX)[TERMINAL_INDEX], self.a_cl, self.e, w, steps)
        self._terminal_half_widths = np.array(
            [s.target_position_m] * 3
            + [s.target_velocity_mps] * 3
            + [TERMINAL_TILT_RAD] * 2
            + [TERMINAL_RATE_RADPS] * 2
        )
        self._input_margins = tightening_margins(self.k_tight, self.a_cl, self.e, w, steps)
        if np.any(self._state_margins[-1] >= self.state_limits) or np.any(
            self._input_margins[-1] >= self.input_limits
        ):
            raise ValueError("disturbance_mps2 is too large: the tightened speed/tilt/input limits are empty")
        if not s.conventional:
            self.terminal_box(steps)  # refuses an empty target set at once

        self._qps: dict[tuple[int, int], _HorizonQp] = {}
        self.h_prev: int | None = None
        self.last_plan: Plan | None = None
        self._prisms: tuple[Prism, ...] = ()  # this solve's obstacles (set by `solve`)
        self._log: list = []
        self._phase = ""
        self._rescan_guess: int | None = None

    # margins ---------------------------------------------------------------------------------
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

    # problems --------------------------------------------------------------------------------
    def problem(self, blocks: int, n_obstacles: int) -> _HorizonQp:
        key = (blocks, n_obstacles)
        qp = self._qps.get(key)
        if qp is None:
            qp = _HorizonQp(self, blocks, n_obstacles)
            self._qps[key] = qp
        return qp

    def prebuild(self, n_obstacles: int = 0) -> None:
        """Build (set up) the QP of every horizon the search can ask for, for n_obstacles
        obstacles, so that no MPC update pays an OSQP setup (about 5-20 ms per horizon)."""
        s = self.settings
        horizons = [int(s.fixed_horizon_steps)] if s.conventional else range(1, s.max_horizon_blocks + 1)
        for h in horizons:
            self.problem(h, n_obstacles)

    def references(self, t_steps: int, leader_pos, leader_vel, offset) -> np.ndarray:
        """(T+1, 12): x_l + D at every fine step, constant leader velocity."""
        ts = np.arange(t_steps + 1) * self.settings.model_step_s
        refs = np.zeros((t_steps + 1, NX))
        refs[:, POS] = np.asarray(leader_pos) + np.asarray(offset) + ts[:, None] * np.asarray(leader_vel)
        refs[:, VEL] = leader_vel
        return refs

    def safe_references(self, refs: np.ndarray, obstacles) -> np.ndarray:
        """The slot path pushed out of every (inflated) obstacle through one face, far enough that
        the whole target box Q_f around it is outside: where the slot itself passes through an
        obstacle, the follower waits beside it instead of facing an unreachable target set."""
        if not obstacles:
            return refs
        clearance = self.settings.target_position_m + DETOUR_CLEARANCE_M
        out = refs.copy()
        for a, b in obstacles:
            out[:, POS] = detour(out[:, POS], a, b, clearance)
        if len(out) > 1 and not np.array_equal(out[:, POS], refs[:, POS]):
            # The detoured path's own velocity (zero into the face where it waits): a target
            # set that still asked for the leader's velocity there could not be stopped from.
            out[:, VEL] = np.gradient(out[:, POS], self.settings.model_step_s, axis=0)
        return out

    def cost(self, states: np.ndarray, inputs: np.ndarray, refs: np.ndarray, blocks: int) -> float:
        """J of (5.7) with the time term (variable horizon) or the terminal cost (conventional)."""
        s = self.settings
        err = states - refs
        stage = float(np.sum(err[:-1] ** 2 * Q_DIAG)) + s.block_steps * float(np.sum(inputs**2 * R_DIAG))
        if s.conventional:
            return stage + float(err[-1] @ self.p_terminal @ err[-1])
        return s.time_weight * blocks + stage

    def solve(
        self,
        x0,
        leader_pos,
        leader_vel,
        offset,
        t0_s: float = 0.0,
        obstacles: tuple = (),
    ) -> SolveReport:
        """One MPC update from the full model state x0 (12,). obstacles: gcs.obstacles Prism or
        Cylinder shapes, already inflated by their margins."""
        s = self.settings
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
            return SolveReport(False, None, 0.0, 0, status="bad state")
        leader_pos = np.asarray(leader_pos, float)
        leader_vel = np.asarray(leader_vel, float)
        offset = np.asarray(offset, float)
        if not (
            np.all(np.isfinite(leader_pos))
            and np.all(np.isfinite(leader_vel))
            and np.all(np.isfinite(offset))
        ):
            return SolveReport(False, None, 0.0, 0, status="bad reference")
        self._prisms = tuple(as_prism(o) for o in obstacles)
        obstacles = tuple(p.halfspaces() for p in self._prisms)
        args = (x0, leader_pos, leader_vel, offset, t0_s, obstacles)
        self._log = []
        if s.conventional:
            self._phase = "fixed"
            report = self._search(*args, [int(s.fixed_horizon_steps)], [FULL_ITER])
        elif self.h_prev is None:
            self._phase = "start"
            lo = self.shortest_possible_horizon(x0, leader_pos, leader_vel, offset)
            report = self._scan(args, lo, PROBE_ITER, guess=s.max_horizon_blocks)
            if not report.ok:  # nothing solved within the probe cap: the full cap, once
                report = self._merge(report, self._scan(args, lo, FULL_ITER))
        else:
            h = self.h_prev
            # Theorem 2's candidate H_prev - 1 (its shifted plan is feasible) gets the full cap; near
            # the slot (H_prev <= 2) also its neighbours, capped: a capped candidate simply loses.
            thesis = max(h - 1, 1)
            cand = {h - 1, h, h + 1} if h <= 2 else {thesis}
            self._phase = "near" if h <= 2 else "shift"
            candidates = sorted(c for c in cand if 1 <= c <= s.max_horizon_blocks)
            caps = [FULL_ITER if c == thesis else PROBE_ITER for c in candidates]
            report = self._search(*args, candidates, caps)
            if not report.ok:
                # No candidate (a disturbance outside W, a leader that turned, an obstacle in the
                # way): search the longer horizons, capped.
                self._phase = "rescan"
                again = self._scan(args, max(candidates) + 1, PROBE_ITER, self._rescan_guess, compare=False)
                report = self._merge(report, again)
                if not report.ok:  # nothing within the probe cap: the full cap, once
                    report = self._merge(report, self._scan(args, max(candidates) + 1, FULL_ITER))
                if report.ok:
                    self._rescan_guess = report.plan.horizon_blocks
        report.log = self._log
        if report.ok:
            self.h_prev = report.plan.horizon_blocks
            self.last_plan = report.plan
        else:
            self.h_prev = None  # search everything next time
        return report

    def shortest_possible_horizon(self, x0, leader_pos, leader_vel, offset) -> int:
        """A lower bound on the feasible H: the follower closes on the target box (which moves at
        the leader's velocity) at most at the speed limit plus the leader's speed, and ends slowed
        to the box's velocity at most at g tan(tilt limit) (that last phase costs at least
        v_max / (2 a_max) more than cruising through it); shorter horizons need not be tried."""
        s = self.settings
        err = np.abs(x0[POS] - (leader_pos + offset)) - s.target_position_m
        v_l = np.abs(leader_vel)
        a_max = GRAVITY_MPS2 * math.tan(MAX_TILT_RAD)
        d_h = float(np.hypot(max(err[0], 0.0), max(err[1], 0.0)))
        v_h = s.max_horizontal_speed_mps
        t_h = d_h / (v_h + float(np.hypot(v_l[0], v_l[1])))
        if d_h > v_h * v_h / (2.0 * a_max):
            t_h += v_h / (2.0 * a_max)
        t_v = max(err[2], 0.0) / (s.max_vertical_speed_mps + v_l[2])
        block_s = s.block_steps * s.model_step_s
        return int(min(max(1, math.floor(max(t_h, t_v) / block_s)), s.max_horizon_blocks))

    @staticmethod
    def _merge(first: SolveReport, then: SolveReport) -> SolveReport:
        then.solve_ms += first.solve_ms
        then.solves += first.solves
        then.candidates = first.candidates + then.candidates
        return then

    def _scan(self, args, lo: int, cap: int, guess: int | None = None, compare: bool = True) -> SolveReport:
        """Search H = lo, lo + 1, ... up to max_horizon_blocks for the first feasible H, then
        compare it with H + 1 by cost J, every QP capped at `cap` iterations. Without obstacles
        feasibility is taken as monotone in H (a longer horizon can always arrive later; project
        assumption) and the search gallops (lo, lo+1, lo+3, lo+7, ...) and bisects back; with
        obstacles it is not (the slot may pass through one), so it steps one block at a time.
        `guess` (no obstacles): probed first, then bisected back from if feasible (the start
        passes max_horizon_blocks, the cheap QP; a rescan the H its last one found: near the slot
        they come out at much the same H); if infeasible the gallop goes on above it."""
        hi = self.settings.max_horizon_blocks
        total_ms, n, tried = 0.0, 0, []
        feasible: dict[int, SolveReport] = {}

        def probe(h: int) -> bool:
            nonlocal total_ms, n
            r = self._search(*args, [h], [cap])
            total_ms += r.solve_ms
            n += r.solves
            tried.append(h)
            if r.ok:
                feasible[h] = r
            return r.ok

        first = None
        if lo <= hi:
            gallop = not self._prisms
            a, h, step = lo - 1, lo, 1
            searching = True
            if gallop and guess is not None and lo < guess <= hi:
                if probe(guess):
                    first, searching = guess, False
                else:
                    a, h, searching = guess, guess + 1, guess < hi
            while searching:
                if probe(h):
                    first = h
                    break
                a = h
                if h >= hi:
                    break
                h = min(h + step, hi)
                if gallop:
                    step *= 2
            if first is not None and gallop:
                while first - a > 1:  # bisect back between the last infeasible and first feasible
                    mid = (a + first) // 2
                    if probe(mid):
                        first = mid
                    else:
                        a = mid
        if first is None:
            return SolveReport(False, None, total_ms, n, tried, True, "infeasible at every horizon")
        if compare and first + 1 <= hi and first + 1 not in feasible:
            probe(first + 1)
        best = min(feasible.values(), key=lambda r: r.plan.cost)
        return SolveReport(True, best.plan, total_ms, n, tried, True, "solved")

    def _search(self, x0, leader_pos, leader_vel, offset, t0_s, obstacles, candidates, caps) -> SolveReport:
        s = self.settings
        best: Plan | None = None
        total_ms, n, status = 0.0, 0, ""
        for blocks, cap in zip(candidates, caps, strict=True):
            qp = self.problem(blocks, len(obstacles))
            t_steps = qp.t_steps
            refs = self.safe_references(self.references(t_steps, leader_pos, leader_vel, offset), obstacles)
            obs_rows = self._obstacle_rows(x0, refs, t_steps, t0_s, obstacles)
            warm = self._warm_start(qp, x0, t0_s, refs)
            qp.set_max_iter(cap)
            ok, xs, u, ms, status, iters = qp.solve(x0, refs, obs_rows, warm)
            self._log.append((self._phase, blocks, ms, iters, status))
            total_ms += ms
            n += 1
            if not ok:
                continue
            j = self.cost(xs, u, refs, blocks)
            if best is None or j < best.cost:
                best = Plan(t0_s, s.model_step_s, xs, u, s.block_steps, blocks, j, qp=qp, duals=qp.last_y)
        return SolveReport(best is not None, best, total_ms, n, list(candidates), status=status)

    def _reference_path(self, x0, refs, t_steps, t0_s) -> np.ndarray:
        """The previous plan shifted to start now (first point = current position); after its end
        (or without one) the slot's own (obstacle-safe) path, offset by where the previous plan
        ended and the offset fading out linearly by the end of the horizon."""
        path = np.empty((t_steps + 1, 3))
        plan = self.last_plan
        ts = t0_s + np.arange(t_steps + 1) * self.settings.model_step_s
        if plan is not None and plan.end_s > t0_s:
            for k, t in enumerate(ts):
                path[k] = plan.state_at(t)[POS] if t <= plan.end_s else np.nan
        else:
            path[:] = np.nan
        path[0] = x0[POS]
        known = np.nonzero(np.all(np.isfinite(path), axis=1))[0]
        last = int(known[-1])
        if last < t_steps:
            f = (np.arange(last, t_steps + 1) - last) / max(t_steps - last, 1)
            gap = path[last] - refs[last, POS]
            path[last:] = refs[last:, POS] + (1.0 - f)[:, None] * gap
            for prism in self._prisms:
                grown = prism.inflated(DETOUR_CLEARANCE_M)
                if any(
                    grown.segment_intersects(p, q)
                    for p, q in zip(path[last:-1], path[last + 1 :], strict=True)
                ):
                    # Through the obstacle: go round it instead, on the shorter side.
                    path[last:] = _resample(route_around(path[last], refs[-1, POS], prism), f)
        return path

    def _obstacle_rows(self, x0, refs, t_steps, t0_s, obstacles):
        if not obstacles:
            return []
        path = self._reference_path(x0, refs, t_steps, t0_s)
        marg = self.position_margins()
        out = []
        for a, b in obstacles:
            # Inside the margin zone (the tracking error pushed it in): shrink the obstacle for this
            # solve just enough that the current position is outside its nearest face again.
            depth = float(np.max(a @ x0[POS] - b))
            if depth < 0.0:
                b = b + depth - DETOUR_CLEARANCE_M
            path = detour(path, a, b)
            g, h = segment_halfspaces(a, b, path, active_within_m=OBSTACLE_ACTIVE_WITHIN_M)
            out.append((g, h, marg))
        return out

    def _warm_start(self, qp: _HorizonQp, x0, t0_s, refs) -> tuple[np.ndarray, np.ndarray | None]:
        """The previous plan shifted to now, truncated or padded (last input/state) to qp's size:
        [U_0..U_{H-1}; X_0..X_H] with X_b the shifted plan's state at the start of block b.
        Without a plan: the terminal law's path towards the slot, its input held over each block
        (dynamically consistent, so ADMM starts on the equality rows). Duals: the previous plan's,
        shifted the same way (each row takes the dual of the same constraint one block later);
        zero where there is none."""
        plan = self.last_plan
        if plan is None or self._phase == "rescan":
            u = np.empty((qp.blocks, NU))
            xb = np.empty((qp.blocks + 1, NX))
            x = xb[0] = np.asarray(x0, float)
            for i in range(qp.blocks):
                err = x - refs[i * qp.nb]
                err[POS] = np.clip(err[POS], -TERMINAL_LAW_CLIP_M, TERMINAL_LAW_CLIP_M)
                u[i] = np.clip(self.k_lqr @ err, -self.input_limits, self.input_limits)
                x = xb[i + 1] = self.apow[qp.nb] @ x + self.gsum[qp.nb] @ u[i]
            return np.concatenate([u.ravel(), xb.ravel()]), None
        shift_blocks = int(round((t0_s - plan.t0_s) / (plan.step_s * plan.block_steps)))
        u = plan.inputs[shift_blocks:] if shift_blocks < len(plan.inputs) else plan.inputs[-1:]
        if len(u) == 0:
            u = np.zeros((1, NU))
        u = np.vstack([u, np.repeat(u[-1:], max(0, qp.blocks - len(u)), axis=0)])[: qp.blocks]
        shift = shift_blocks * plan.block_steps
        idx = np.minimum(shift + qp.nb * np.arange(qp.blocks + 1), len(plan.states) - 1)
        xb = plan.states[idx].copy()
        xb[0] = x0
        y = None
        if plan.duals is not None and isinstance(plan.qp, _HorizonQp):
            new_rows, old_rows = qp.dual_map(plan.qp, shift_blocks)
            y = np.zeros(qp.m)
            y[new_rows] = plan.duals[old_rows]
        return np.concatenate([u.ravel(), xb.ravel()]), y

    def terminal_law_plan(self, x0, leader_pos, leader_vel, offset, t0_s: float, obstacles=()) -> Plan | None:
        """Fallback: the Table 5.1 LQR on the linear model towards the moving slot, the position
        error clipped to TERMINAL_LAW_CLIP_M per axis, for TERMINAL_LAW_S, towards the slot pushed
        out of the obstacles. None when that path would enter an (inflated) obstacle: the law knows
        nothing of obstacles, so the caller holds position instead."""
        s = self.settings
        steps = max(1, int(round(TERMINAL_LAW_S / s.model_step_s)))
        refs = self.safe_references(self.references(steps, leader_pos, leader_vel, offset), obstacles)
        xs = np.empty((steps + 1, NX))
        us = np.empty((steps, NU))
        x = np.asarray(x0, float).copy()
        xs[0] = x
        for j in range(steps):
            err = x - refs[j]
            err[POS] = np.clip(err[POS], -TERMINAL_LAW_CLIP_M, TERMINAL_LAW_CLIP_M)
            u = np.clip(self.k_lqr @ err, -self.input_limits, self.input_limits)
            x = self.a @ x + self.b @ u
            xs[j + 1] = x
            us[j] = u
        for a, b in obstacles:
            if np.any(np.all(xs[:, POS] @ a.T < b, axis=1)):
                return None
        return Plan(t0_s, s.model_step_s, xs, us, 1, 0, float("nan"), source="terminal_law")

    def reset(self) -> None:
        self.h_prev = None
        self.last_plan = None


# ---------------------------------------------------------------------------------------------
# Planner


def _vec3(v) -> np.ndarray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=float).reshape(-1)
    return a if a.shape == (3,) and np.all(np.isfinite(a)) else None


class HoldMpcPlanner:
    """Planner interface: each vehicle an independent follower of the virtual leader (the thesis
    flies one; several share no constraints here). Re-plans every N Td, streams x_m at rate_hz."""

    def __init__(
        self, vehicle_ids: list[str], settings: HoldMpcSettings | None = None, rate_hz: float = 50.0,
        params: QuadParams | None = None,
    ) -> None:  # fmt: skip
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        if len(set(vehicle_ids)) != len(vehicle_ids) or not vehicle_ids:
            raise ValueError("vehicle_ids must be non-empty and unique")
        self.vehicle_ids = list(vehicle_ids)
        self.settings = settings or HoldMpcSettings()
        self.rate_hz = float(rate_hz)
        self.cores = {vid: HoldMpc(self.settings, params) for vid in self.vehicle_ids}
        for core in self.cores.values():
            core.prebuild(0)  # obstacle-free QPs now; those with obstacles when first needed
        self.plans: dict[str, Plan | None] = dict.fromkeys(self.vehicle_ids)
        self.last_solve_s: dict[str, float | None] = dict.fromkeys(self.vehicle_ids)
        self.last_command: dict[str, SetpointCommand] = {}
        self.last_info = PlannerStepInfo()
        self.acceleration_feedforward = ACCELERATION_FEEDFORWARD

    def prepare(self, max_obstacles: int) -> None:
        """Build the QPs with up to max_obstacles obstacles too, before the flight (the runner
        calls it on the ground): set up in the middle of the 50 Hz stream they would stall it,
        at 10x long enough for a vehicle to declare its offboard stream lost."""
        for core in self.cores.values():
            for n in range(1, max_obstacles + 1):
                core.prebuild(n)

    @classmethod
    def from_config(cls, vehicle_ids: list[str], cfg, limits=None) -> HoldMpcPlanner:
        names = (
            "hold_steps", "model_step_s", "max_horizon_blocks", "fixed_horizon_steps",
            "max_horizontal_speed_mps", "max_vertical_speed_mps", "target_position_m",
            "target_velocity_mps", "disturbance_mps2", "time_weight",
        )  # fmt: skip
        defaults = HoldMpcSettings()
        kw = {n: getattr(cfg, n, getattr(defaults, n)) for n in names}
        planner = cls(vehicle_ids, HoldMpcSettings(**kw), rate_hz=float(getattr(cfg, "rate_hz", 50.0)))
        planner.acceleration_feedforward = bool(
            getattr(cfg, "acceleration_feedforward", ACCELERATION_FEEDFORWARD)
        )
        return planner

    def step(
        self, t_s: float, observations: dict[str, VehicleObservation], reference: FormationReference
    ) -> dict[str, SetpointCommand]:
        s = self.settings
        leader = _vec3(reference.leader_position_ned_m)
        leader_vel = _vec3(getattr(reference, "leader_velocity_ned_mps", None))
        if leader_vel is None:
            leader_vel = np.zeros(3)
        leader_slot = _vec3(getattr(reference, "leader_slot_ned_m", None))
        if leader_slot is None:
            leader_slot = np.zeros(3)
        yaw = reference.leader_yaw_rad if math.isfinite(reference.leader_yaw_rad) else None
        obstacles = []
        for ob in getattr(reference, "obstacles", ()) or ():
            shape = ob.shape.inflated(ob.margin_m) if ob.margin_m > 0 else ob.shape
            obstacles.append(as_prism(shape))
        commands: dict[str, SetpointCommand] = {}
        fallbacks: dict[str, str] = {}
        predicted: dict[str, np.ndarray] = {}
        horizon: dict[str, int] = {}
        solve_ms = 0.0
        extra: dict = {"horizon_blocks": {}, "cost": {}, "solves": {}, "search": {}, "updated": []}
        for vid in self.vehicle_ids:
            obs = observations.get(vid)
            if obs is None:
                if vid in self.last_command:
                    commands[vid] = self.last_command[vid]
                continue
            pos, vel = _vec3(obs.position_ned_m), _vec3(obs.velocity_ned_mps)
            slot = _vec3(reference.slots_ned_m.get(vid)) if vid in reference.slots_ned_m else None
            core = self.cores[vid]
            last = self.last_solve_s[vid]
            due = last is None or t_s - last >= s.update_period_s - 1e-9 or t_s < last
            if due:
                self.last_solve_s[vid] = t_s
                extra["updated"].append(vid)
                plan = self.plans[vid]
                if pos is None or vel is None or leader is None or slot is None:
                    kind = self._fallback(vid, t_s, pos)
                    fallbacks[vid] = kind
                else:
                    offset = slot - leader_slot
                    x0 = np.zeros(NX)
                    if plan is not None:
                        x0 = plan.state_at(t_s)  # unmeasured attitude states: from the plan
                    x0[POS], x0[VEL], x0[8], x0[11] = pos, vel, 0.0, 0.0
                    x0[6:8] = np.clip(x0[6:8], -0.9 * MAX_TILT_RAD, 0.9 * MAX_TILT_RAD)
                    rep = core.solve(x0, leader, leader_vel, offset, t_s, tuple(obstacles))
                    solve_ms += rep.solve_ms
                    extra["solves"][vid] = rep.solves
                    extra["search"][vid] = rep.log
                    if rep.ok:
                        self.plans[vid] = rep.plan
                        extra["cost"][vid] = rep.plan.cost
                    else:
                        extra["status"] = rep.status
                        if plan is not None and plan.end_s > t_s and plan.source == "mpc":
                            fallbacks[vid] = "previous_plan"
                        else:
                            law = core.terminal_law_plan(
                                x0, leader, leader_vel, offset, t_s, tuple(o.halfspaces() for o in obstacles)
                            )
                            if law is not None:
                                self.plans[vid] = law
                                fallbacks[vid] = "terminal_law"
                            else:
                                self._hold_plan(vid, t_s, pos)
                                fallbacks[vid] = "hold"
            plan = self.plans[vid]
            if plan is None:
                if pos is None:
                    if vid in self.last_command:
                        commands[vid] = self.last_command[vid]
                    continue
                plan = self._hold_plan(vid, t_s, pos)
            x = plan.state_at(t_s)
            acc = (
                plan.acceleration_at(t_s, self.cores[vid].params.mass_kg)
                if self.acceleration_feedforward
                else None
            )
            cmd = SetpointCommand(
                position_ned_m=x[POS].copy(),
                velocity_ned_mps=x[VEL].copy(),
                acceleration_ned_mps2=acc,
                yaw_rad=yaw,
            )
            commands[vid] = cmd
            self.last_command[vid] = cmd
            predicted[vid] = plan.states[:, POS].copy()
            horizon[vid] = plan.horizon_blocks
            extra["horizon_blocks"][vid] = plan.horizon_blocks
        info = PlannerStepInfo(solve_ms=solve_ms, extra=extra)
        # Fields the LEAD adds to PlannerStepInfo (set only when the dataclass has them).
        for name, value in (("predicted_ned_m", predicted), ("fallbacks", fallbacks), ("horizon", horizon)):
            if hasattr(info, name):
                setattr(info, name, value)
            else:
                extra[name] = value
        self.last_info = info
        return commands

    def _fallback(self, vid: str, t_s: float, pos) -> str:
        plan = self.plans[vid]
        if plan is not None and plan.end_s > t_s:
            return "previous_plan"
        self.plans[vid] = None
        if pos is not None:
            self._hold_plan(vid, t_s, pos)
        return "hold"

    def _hold_plan(self, vid: str, t_s: float, pos) -> Plan:
        x = np.zeros(NX)
        x[POS] = pos
        plan = Plan(
            t_s, self.settings.model_step_s, x[None, :], np.zeros((1, NU)), 1, 0, float("nan"), "hold"
        )
        self.plans[vid] = plan
        return plan
