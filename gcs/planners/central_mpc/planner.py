"""Centralized formation MPC over the stacked fleet: the baseline Zhao 2012 decentralizes.

Spec: docs/methods/zhao2012_mpc_ch1-4.md §1.2 (centralized organisation: one problem over
the whole fleet, optimal but heavy), §3.1-3.6 (model, cost, constraints of ch. 4). One QP per
step for every vehicle at once:

  min  sum_{t=0}^{N-1} ( |x_t - x^e_t|^2_Q + |u_t - u^e_t|^2_R ) + |x_N - x^e_N|^2_P
  s.t. x_{t+1} = diag(A_i) x_t + diag(B_i) u_t       (4.6), x_0 = the measured fleet state
       |v_i,t|_axis <= 0.98 max_speed_mps, t = 1..N  (4.5), §3.10 item 8 (per-axis box)
       |v_i,t+1 - v_i,t|_axis <= a_max dt             (4.5) acceleration as velocity change
       v_i,N = v^e_i                                  terminal: rest, or the leader's velocity
       |p_i,t - p_j,t|_inf >= d_safe_m, all pairs      (4.11), convexified (below)
       p_i,t outside every known obstacle              §3.8.2, convexified (below)

Model (Zhao Assumption 1, (4.2)): each quad flies its own position loop, state [p; v], input =
commanded position, from gcs.planners.quad_model.position_command_model at sample_time_s (the
PX4 cascade of our pid controller), dims 2 (N-E at the group's altitude) or 3. The command sent
is the first input u_0 (a position setpoint; the yaw is the leader's heading).

On the real quads (issue: the planner as first written flew mission_files/central_mpc_vee10.yaml
on gcs.batch_sim's SimulatedQuad + pid to 0.29-0.33 m separation at d_safe 0.6, 50-60 fallbacks,
3 obstacle violations, 7 collisions, solve p95 60-68 ms). Instrumented (per step: plan vs truth,
solver status): the one-step prediction error reached 1.3 m; the chain was (1) the linear loop
ignores the attitude lag: a new command moves a real quad ~0.13 s late, so at the 0.7 g
acceleration box the plan's first step was 0.1-0.2 m off; (2) the next QP, from that state, with
its rows tightened by only 0.05 m and the vehicles unable to brake in one step, was infeasible
(OSQP needs 600-1500 iterations to say so: the 150 ms time limits), (3) the retry without the
acceleration box then returned plans no quad can fly (errors of 0.5-1.3 m), and the fallback flew
stale plans into neighbours. The remedies, each measured on that mission (batch sim):
1. Delay compensation (model_delay_s, identified): the real pid Hummingbird under MPC-like
   piecewise-constant commands (0.2 s holds, offsets up to 6 m) is fitted best by the PX4 loop
   with its command acting 0.136 s late horizontally (least squares on one-step position and
   velocity: RMS 0.0099 m against 0.035 m for the delay-free loop and 0.028 m for a refitted
   omega 1.03 / zeta 0.54 without delay) and 0.028 s vertically (thrust only, motor lag): 0.13 s
   and 0.03 s. The planner carries the measured state forward by the delay under the command
   the vehicle is flying (the last one sent) and plans from there (a Smith-predictor reading:
   u_0 acts from t + delay on). It costs nothing in the QP (an input-delay state in the QP
   doubled the KKT factorisation time instead, measured). Alone: 0.60 m, 10 fallbacks, p95 17 ms.
   tests/test_central_mpc.py checks the fit on the real quad.
2. An acceleration limit the real quad meets (accel_fraction, below): 0.4 g tan(tilt) per axis
   instead of 0.7: room for the attitude lag, the rotor drag (~2.5 m/s^2 at 5 m/s) and the
   velocity integrator the linear loop leaves out (0.5: 0.60 m; 0.4: 0.67 m).
3. Robust tightening (disturbance, as mmpc does with gcs.planners.tightening): each position row
   at point t is tightened by the reach of the prediction error e+ = (A + B K) e + w, |w| <=
   (0.05 m, 0.12 m/s) per step per axis (the measured one-step error of the delay model under
   accel-limited plans in the batch sim: position p95 0.022 m, p99 0.04-0.06 m; raised for the
   MAVLink system, where telemetry age and the solve's own wall time add to the delay: with
   (0.02, 0.1) and TRACK_R 1 a MAVLink run came to 0.52 m, with (0.04, 0.1) and TRACK_R 0.1 to
   0.54 m), K the tracking law below; pairs by twice that (two vehicles err), obstacle faces by
   |a|_1 times it; 0 at t = 0, 0.05 m at t = 1, 0.11 at t = 2, 0.17 m per vehicle from t = 3
   on. The full reach set would grow to 0.37 m at t = 10: pair rows of 0.6 + 0.05 + 0.74 m
   there, more than a 1 m formation spacing (tests/test_central_mpc.py's 2-D line at d_safe 0.5
   then converged to 0.11 m instead of 0.01 m); held from TIGHTEN_STEPS = 3 (0.6 s: every plan
   is replanned three times before its fourth point is flown) it costs no formation a slot, and
   a candidate beyond it is relaxed (item 4) rather than infeasible (project choice).
4. Feasibility by construction: the candidate (reference) is the last plan shifted with the
   tracking law u = u_plan + K (x - x_plan) (per-axis single-quad LQR, Q = I, R = TRACK_R = 0.1,
   the default input weight; K = -(1.16, 1.52) horizontally; the gentler R = 1 lets the reach
   set grow 50 % more: 0.29 m against 0.19 m at t = 10 for w = (0.02, 0.1)) pulling
   it back onto the old plan, the tail flying the steady command; it meets the dynamics
   exactly, and every inequality row it violates (a tracking error beyond w) is relaxed to the
   candidate's own value (_relax_to_reference), so the QP always has a feasible point and is
   never "nearly infeasible": no acceleration-free retry is needed (removed) and OSQP converges
   in its usual 10-300 iterations. A relaxed pair row lets the plan keep, never worsen, what the
   candidate achieves: with the tracking-law candidate this is the tracking error only (the
   open-loop shifted inputs as candidate instead ratcheted pairs to 0.29 m, measured). Pairs
   that the candidate brings inside d_safe are exempt from the post-solve check (recovery).
Together (batch sim): 0.87 m, 0 fallbacks, 0 obstacle violations, 0 collisions, solve median
1.2-2.6 ms and p95 20-30 ms depending on the shared machine's load (it was 60-68 ms); at d_safe
1.0 1.23 m and 0 fallbacks (the first version: 0.25 m, 90 fallbacks). The one-step prediction
error (plan x_1 vs truth) fell from max 1.3 m to p95 0.023 m, p99 0.06 m, max 0.13 m per axis.
Every step relaxes ~30 rows (mostly the terminal v_N = v^e rows, by the candidate's ~mm/s).
Over MAVLink (python -m gcs run, speedup 1, 10 SITL processes on the loaded 2-core machine) the
GCS's own solve time (wall p95 45-115 ms there) is a further delay between observation and
command that this planner does not see (the batch sim applies commands at once): 0 fallbacks
and 0 obstacle violations, but pairs that swap sides came to 0.32-0.54 m (see the report).

Cost (4.13), stacked:
- Zhao's outputs are the whole state (C = I, Q_f = Q_l = I on [p; v]), so the target and the
  formation terms weigh positions AND velocities (velocity reference: the leader's).
- A group led by a vehicle: its leader pays target_weight |s_L - s_target|^2 (Zhao's leader,
  who alone knows the target); a group led by the virtual leader: every member pays it towards
  its slot (target + slot_i - leader_slot). Vehicles in no group hold their slot behind the
  mission's virtual leader.
- Formation: EVERY pair (i, j) of a group pays |s_i - s_j - L_ij|^2, L_ij = slot_i - slot_j
  (the complete graph: centralized, nothing is lost by using all edges), with the edge weight
  formation_weight / (n_group - 1) (project choice): the Laplacian of K_n scaled so its shape
  modes sit at ~formation_weight whatever the group size (a 10-quad V is no stiffer than
  Zhao's 3-UAV line). Groups do not couple each other's cost.
- Input cost R = input_weight I on u - u^e, u^e the command that holds the formation
  equilibrium (the spec's reconstruction of (4.13); never |u|, which pulls to the origin). For a
  virtual leader moving at v the equilibrium slides: p^e_t = p^e_0 + v t dt and
  u^e = p^e + (2 zeta / omega) v per axis (the position loop's steady lag).
All terms vanish at the formation equilibrium x^e, so the cost is the quadratic form of the
stacked error e = x - x^e with Q = W (x) I_2d (W = target indicators + weighted Laplacian), and
the terminal weight P is the LQR (periodic_lq.dlqr) of the error system e+ = A e + B w
with (Q, R) (spec §3.4 [PROPOSAL]: in error coordinates the periodic-LQ terminal cost is the
plain Riccati solution; centralized = a period of one). It decouples per axis, so it is solved
per axis (2M states), and recomputed (then OSQP refactors once) only when the groups or the set
of flown vehicles change. The LQR gain K is the fallback terminal law.

Limits (project choices where the thesis is silent, spec §3.2 (4.5) [RECON, low-medium]):
- speed: max_speed_mps per axis (Zhao's box), capped per vehicle by `limits` (a dict id ->
  VehicleLimits-like or the fleet-wide gcs.mission.vehicle_config.FleetLimits); planned at 98 %
  because the smooth response overshoots the sampled box by ~1 % between samples (measured
  4.95 m/s at 5). In 3-D the vertical axis also keeps the onboard climb 3 m/s / descent 1.5 m/s
  (PX4 defaults of vehicles.control.setpoint.FlightLimits), which the position loop would clip.
- acceleration, written as the velocity change per step (the spec's reading of (4.5)),
  (v_{t+1} - v_t) / dt: accel_fraction (0.4) g tan(max tilt) per horizontal axis, tilt from
  `limits` or PX4's 45 deg, and 0.5 g vertically. 0.7 (both axes at the bound just within the
  tilt) was the first choice; on the real quads it left no room for the lag, the drag and the
  velocity integrator (see "On the real quads", item 2). accel_rows="instant" writes it as the
  loop's command at each step start, omega^2 (u_t - p_t) - 2 zeta omega v_t, instead (one-step
  error p99 0.057 m vs 0.040 m for "step" at 0.4, but 1.5-2x OSQP's iterations: not the default).
  Like every inequality it is relaxed to the candidate where the candidate breaks it (item 4).

Terminal constraint (project choice): v_N = v^e (rest for a fixed target, clipped to the box).
A plan that ends at rest stays feasible when shifted: holding position keeps it there, clear of
every static obstacle and of every other stopped vehicle. Without it a plan may end flying into
a face at full speed and the next problem is infeasible (seen in the 10-quad test). Tracking a
moving virtual leader (2 m/s) loses nothing measurable (0.017 m vs 0.015 m without).

Convexification (gcs.planners.obstacle_constraints; its docstring explains why a constraint at
both ends of a straight step holds along the whole step). Reference path = the candidate of item
4 above (the last good plan's inputs shifted by the elapsed samples with the tracking law,
rolled out from the delay-compensated measured state), the tail (and the whole path at the first
step) flying the steady command u = p + lag v^e: it is feasible for the new problem (see above
and item 4), so the sides and faces picked from it are consistent. At the first step (no plan:
the hold reference says nothing of where the vehicles go) every pair is active. (The terminal
law would not be: it ignores obstacles and the other vehicles; a terminal-law reference made the
first QPs infeasible when the start is a tangle.)
- Pairs: per step the axis/side of pair_separation_rows, written as FIXED rows
  p_i[a] - p_j[a] in [l, u], one per pair, point t = 1..N and axis: only bounds change
  (l = d for the + side, u = -d for the - side, else free), so the pair part of the matrix never
  changes and OSQP never refactors for it. For step 0 only a side the current relative position
  already keeps is used (else the step x_0 -> x_1 is not covered; the shared helper does not
  restrict step 0, so this module re-picks there). A pair already closer than d_safe is
  constrained from x_1 on (recovery, not infeasibility). At a point where the steps before and
  after it ask for opposite sides of one axis (only when the reference itself is inside the
  d_safe box) the earlier step's side is kept.
  Pairs whose reference inf-norm separation stays above d_safe + pair_range_m along the whole
  path are relaxed; pair_range_m = 2 max_speed sample_time (project choice: two vehicles
  closing head-on at full speed for one step). Every solution is then checked against the exact
  inf-norm box for EVERY pair on every straight step (slab clipping); a relaxed pair the plan
  brings closer is activated (sides from the reference) and the QP re-solved (at most
  MAX_RESOLVES times), so relaxing saves work without giving up the guarantee; a plan that
  still leaves d_safe on some step (other than for a pair the candidate itself brings inside
  d_safe: recovery, item 4) is not flown: the step counts as a solver failure.
- Obstacles: segment_halfspaces per vehicle and obstacle, two rows per step (the face of step t
  on x_t and x_{t+1}) with coefficients on that point's position; their values change only when
  a chosen face changes (OSQP then refactors once). Rows for max_obstacles obstacles are
  pre-allocated (the nearest to the fleet are used; extra["obstacles_dropped"] counts the rest);
  a segment is relaxed only if its reference lies farther outside its face than the fleet can
  move in the horizon (1.2 x 2 sqrt(d) max_speed N dt), so no check is needed. Each obstacle is
  inflated by its margin_m. The rows also act on x_0, so a vehicle inside an obstacle itself
  makes the QP infeasible (contract: a solver failure -> fallback); a vehicle only inside the
  inflation (a tracking error on a real quad) gets its x_0 and x_1 rows switched off and has to
  be out by x_2 (extra["recovering"]), instead of failing step after step. Sensed (pop-up)
  obstacles are treated the same once they exist: the planner at the GCS sees everything in the
  reference, and the step-wise faces already cover small obstacles between samples (Zhao's
  (4.20) is not needed for that here). In 2-D the footprints count at every altitude
  (conservative).
- Every convexified row is tightened by constraint_margin_m = 0.05 m (project choice, measured):
  the flown path between samples is a smooth curve, not the chord the argument covers; the chord
  error reached 0.024 m (pairs, relative acceleration ~5 m/s^2) in the 10-quad test, and OSQP
  stops at a 1e-3 residual. The measured point's own row is not tightened. On top of it, the
  robust tightening of item 3 (growing along the horizon); the deadlock breakers' "pressed"
  tests below count both.
- Relaxed rows get l = -inf, u = inf (see FREE).

Deadlock breakers (project choice; a convexification that follows the reference never changes
its mind by itself): a plan pressed against a side face with its goal behind it is pushed along
the face towards the shorter way round (_detour_direction); two vehicles pressed together on the
axis that separates them while their goals lie the other way round are pushed apart on another
axis (_add_pair_pushes). Both are linear cost terms only: no refactor, never infeasibility.

Solver: gcs.planners.qp.SparseQp built once (sparse form: states and inputs are variables,
dynamics are equality rows); per step only q, l, u (and obstacle values / P on a change) are
updated. The QP is solved in coordinates centred on the fleet (the model is translation
invariant), so OSQP's relative tolerances act on metres of formation, not on the distance from
the mission origin. Warm start: the shifted plan (the reference path above). OSQP settings
(benchmarks/bench_central_mpc.py): eps 1e-3, no polishing, check_termination 10, adaptive rho
every 25 iterations (fixed rather than OSQP's timing-based default, so a run is repeatable),
2000 iterations, a 150 ms time limit (a step is 200 ms). solve_ms = OSQP's solves plus the
updates that refactor its KKT matrix.

Fallbacks (contract): a failed solve (infeasible, time limit, bad data) flies
1. "previous_plan": the last good plan's inputs, shifted, while it lasts (N - 1 steps);
2. "terminal_law": u = u^e + K (x - x^e), with the offset u - p clipped so the model's steady
   speed stays at 0.9 max_speed, per vehicle, only if its next model step stays clear of the
   inflated obstacles and keeps d_safe from the others' next steps;
3. "hold": command the current position.
On the real quads (item 4) the QP is feasible by construction, so a fallback now means OSQP's
time limit (or bad data, or a vehicle inside an obstacle itself); none in the missions measured.
x_0 here is the delay-compensated state; "hold" commands that predicted position.
Every fallback is reported per vehicle in last_info.fallbacks.

Bad input: a vehicle with a non-finite observation is treated as missing
(extra["bad_observations"]); a missing vehicle is left out of the QP (no cost, no pair or
obstacle rows: the others do not avoid it) and gets its last command repeated (held), or none
if it never had one. A vehicle without a slot (or whose group leader has none) holds where it
is. A non-finite or malformed target fails the step (fallback) without reaching OSQP. Bad
settings raise ValueError.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from gcs.planners.base import FormationReference, PlannerStepInfo, SetpointCommand, VehicleObservation
from gcs.planners.obstacle_constraints import pair_separation_rows, segment_halfspaces
from gcs.planners.periodic_lq import dlqr
from gcs.planners.qp import SparseQp
from gcs.planners.quad_model import (
    PX4_HORIZONTAL,
    PX4_VERTICAL,
    continuous_model,
    position_command_model,
    zoh,
)
from gcs.planners.tightening import tightening_margins
from vehicles.control.setpoint import FlightLimits

# OSQP settings for this problem (benchmarks/bench_central_mpc.py): 1e-3 residuals are 1 mm on
# positions; every convexified row carries constraint_margin_m to absorb them.
OSQP_SETTINGS = dict(
    eps_abs=1e-3,
    eps_rel=1e-3,
    polishing=False,
    check_termination=10,
    adaptive_rho=True,
    adaptive_rho_interval=25,  # fixed, not OSQP's timing-based default: runs are repeatable
    max_iter=2000,
)
TIME_LIMIT_S = 0.15
GRAVITY_MPS2 = 9.81
_ONBOARD = FlightLimits()  # the onboard pid's PX4 default climb 3 m/s, descent 1.5 m/s
MAX_RESOLVES = 2  # re-solves after activating relaxed pairs the plan brought close
# A relaxed row gets l = -inf, u = inf (the brief). OSQP treats such "loose" rows with its
# smallest rho, so they cost no iterations; a row that changes class (loose <-> active) makes it
# refactor once. Finite +-1e6 bounds instead (no refactors) took 40 % more iterations and more
# time in total (benchmarks/bench_central_mpc.py, measured), so infinity it is.
FREE = np.inf
# The box holds at the samples; the smooth response between them overshoots it by ~1 % (measured
# 0.047 m/s at 5 m/s in tests/test_central_mpc.py), so the plan keeps 2 % below the limit.
VELOCITY_FRACTION = 0.98
TIGHTEN_STEPS = 3  # the tightening grows over the first 3 steps, then is held (module docstring)
TRACK_R = 0.1  # input weight of the tracking law (project choice: = the default input_weight)
RELAX_SLACK = 1e-6  # a relaxed row leaves the reference this far inside it
UNBLOCK_M = 0.3  # a reference point this close to its face (or to d_safe) is "pressed against it"


@dataclass(frozen=True)
class CentralMpcSettings:
    """The mission's central_mpc fields (defaults = contract), plus module choices."""

    rate_hz: float = 5.0
    sample_time_s: float = 0.2
    horizon_steps: int = 10
    target_weight: float = 1.0
    formation_weight: float = 1.0
    input_weight: float = 0.1
    max_speed_mps: float = 5.0
    d_safe_m: float = 0.5
    dims: int = 3
    max_obstacles: int = 4
    constraint_margin_m: float = 0.05
    pair_range_m: float | None = None  # None: 2 max_speed sample_time
    osqp: dict = field(default_factory=lambda: dict(OSQP_SETTINGS))
    time_limit_s: float = TIME_LIMIT_S
    terminal_rest: bool = True
    # bound of the one-step prediction error per axis (position m, velocity m/s): tightening
    disturbance: tuple[float, float] = (0.05, 0.12)
    accel_rows: str = "step"  # "instant": the loop's command at each step start; "step": dv / dt
    accel_fraction: float = 0.4  # per horizontal axis, of g tan(max tilt): module docstring
    # effective input delay of the real position loop (horizontal, vertical): module docstring
    model_delay_s: tuple[float, float] = (0.13, 0.03)

    def __post_init__(self) -> None:
        positive = ("rate_hz", "sample_time_s", "target_weight", "formation_weight", "input_weight")
        for name in positive + ("max_speed_mps", "d_safe_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(self.horizon_steps, int) and 1 <= self.horizon_steps <= 50):
            raise ValueError(f"horizon_steps must be an integer in [1, 50], got {self.horizon_steps!r}")
        if self.dims not in (2, 3):
            raise ValueError(f"dims must be 2 or 3, got {self.dims!r}")
        if not (isinstance(self.max_obstacles, int) and self.max_obstacles >= 0):
            raise ValueError(f"max_obstacles must be a non-negative integer, got {self.max_obstacles!r}")
        if not (math.isfinite(self.constraint_margin_m) and self.constraint_margin_m >= 0):
            raise ValueError("constraint_margin_m must be >= 0")
        if not (math.isfinite(self.accel_fraction) and 0.0 < self.accel_fraction <= 1.0):
            raise ValueError(f"accel_fraction must be in (0, 1], got {self.accel_fraction!r}")
        if self.accel_rows not in ("step", "instant"):
            raise ValueError(f"accel_rows must be 'step' or 'instant', got {self.accel_rows!r}")
        dist = tuple(self.disturbance)
        if len(dist) != 2 or not all(math.isfinite(x) and x >= 0.0 for x in dist):
            raise ValueError(f"disturbance must be 2 numbers >= 0, got {self.disturbance!r}")
        delays = tuple(self.model_delay_s)
        if len(delays) != 2 or not all(math.isfinite(x) and 0.0 <= x < self.sample_time_s for x in delays):
            raise ValueError(
                f"model_delay_s must be 2 numbers in [0, sample_time_s), got {self.model_delay_s!r}"
            )

    @property
    def pair_range(self) -> float:
        if self.pair_range_m is not None:
            return float(self.pair_range_m)
        return 2.0 * self.max_speed_mps * self.sample_time_s


@dataclass(frozen=True)
class _Structure:
    """What the cost looks like for one set of groups and flown vehicles."""

    key: tuple
    weights: np.ndarray  # W (M, M): target indicators + weighted Laplacian
    p_terminal: np.ndarray  # (nx, nx)
    k_terminal: np.ndarray  # (nu, nx): w = K e


def _finite_or_none(value) -> float | None:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


class CentralMpcPlanner:
    """One QP over the whole fleet each step; see the module docstring."""

    def __init__(
        self, vehicle_ids: list[str], settings: CentralMpcSettings | None = None, limits=None
    ) -> None:
        if len(vehicle_ids) == 0 or len(set(vehicle_ids)) != len(vehicle_ids):
            raise ValueError("vehicle_ids must be a non-empty list of distinct ids")
        self.settings = s = settings or CentralMpcSettings()
        self.vehicle_ids = list(vehicle_ids)
        self.rate_hz = float(s.rate_hz)
        self.last_info = PlannerStepInfo()
        self._index = {vid: k for k, vid in enumerate(self.vehicle_ids)}
        m, d, n_h = len(vehicle_ids), s.dims, s.horizon_steps
        self._m, self._d, self._n = m, d, n_h
        self._ns = 2 * d  # state per vehicle [p; v]
        self._nx, self._nu = m * 2 * d, m * d
        self._vmax = np.full(m, s.max_speed_mps)
        for k, speed in self._limit_speeds(limits).items():
            self._vmax[k] = min(s.max_speed_mps, speed)
        # per-axis velocity box (M, d): +-max_speed; in 3-D the vertical axis also keeps to the
        # onboard climb / descent limits (PX4 defaults), which the position loop would clip
        self._v_lo = -np.repeat(self._vmax[:, None], d, axis=1)
        self._v_hi = np.repeat(self._vmax[:, None], d, axis=1)
        if d == 3:
            self._v_lo[:, 2] = np.maximum(self._v_lo[:, 2], -_ONBOARD.max_climb_mps)
            self._v_hi[:, 2] = np.minimum(self._v_hi[:, 2], _ONBOARD.max_descent_mps)
        self._a_max = self._accel_limits(limits)
        self._a1, self._b1 = position_command_model(s.sample_time_s, d)
        # the state the vehicles will be in when this step's command takes effect (docstring)
        self._delay_ab = [
            zoh(*continuous_model([loop]), delay) if delay > 0.0 else (np.eye(2), np.zeros((2, 1)))
            for loop, delay in zip(
                [PX4_HORIZONTAL, PX4_HORIZONTAL, PX4_VERTICAL][:d],
                [s.model_delay_s[0], s.model_delay_s[0], s.model_delay_s[1]][:d],
                strict=True,
            )
        ]
        loops = [PX4_HORIZONTAL] * 2 + [PX4_VERTICAL]
        self._lag_s = np.array([2.0 * lp.zeta / lp.omega_radps for lp in loops[:d]])
        self._k_track, self._margin = self._tracking_law()
        self._pairs = [(i, j) for i in range(m) for j in range(i + 1, m)]
        self._build_qp()
        self._structures: dict[tuple, _Structure] = {}
        self._structure: _Structure | None = None
        self._good: tuple | None = None  # (t_s, inputs (N, nu), states (N+1, nx)) of the last good plan
        self._commands: dict[str, SetpointCommand] = {}  # last command per vehicle (held)
        self._x_last = np.zeros(self._nx)  # last valid observation per vehicle
        self._down_meas = np.full(m, np.nan)  # last measured down per vehicle (2-D fallbacks)
        self._down_cmd = np.full(m, np.nan)  # altitude (down) command per vehicle in 2-D
        self._v_ref = np.zeros((m, d))
        self._pair_last: dict[int, tuple[int, float]] = {}
        self._detours = np.zeros((m, d))
        self._update_ms = 0.0

    def _tracking_law(self) -> tuple[np.ndarray, np.ndarray]:
        """Per axis the gain K (d, 2) of u = u_plan + K (x - x_plan) that pulls a vehicle back
        onto its plan (the candidate, step), the single-quad LQR with Q = I, R = TRACK_R, and
        the tightening margin[t, axis] of a position row at point t: the support of the reach
        set of the error e+ = (A + B K) e + w, |w| <= disturbance (gcs.planners.tightening)."""
        s, d = self.settings, self._d
        k = np.zeros((d, 2))
        margin = np.zeros((self._n + 1, d))
        for ax in range(d):
            a2 = self._a1[np.ix_([ax, d + ax], [ax, d + ax])]
            b2 = self._b1[[ax, d + ax], ax][:, None]
            k[ax] = dlqr(a2, b2, np.eye(2), np.array([[TRACK_R]]))[0][0]
            a_cl = a2 + b2 @ k[ax][None, :]
            margin[:, ax] = tightening_margins([[1.0, 0.0]], a_cl, np.eye(2), s.disturbance, self._n)[:, 0]
        # held from TIGHTEN_STEPS on (module docstring, item 3)
        margin[TIGHTEN_STEPS + 1 :] = margin[min(TIGHTEN_STEPS, self._n)]
        return k, margin

    def _accel_limits(self, limits) -> np.ndarray:
        """Per-axis acceleration bound (d,): accel_fraction g tan(max tilt) horizontally (0.4: room
        for the real quad's attitude lag, drag and velocity integrator, module docstring), 0.5 g
        vertically (project choice: the thrust margin of a hovering quad either way). The tilt is
        the fleet's (limits) or PX4's default 45 deg. The model is linear only while the tilt
        does not saturate."""
        tilt = getattr(limits, "max_tilt_rad", None) if limits is not None else None
        if not (isinstance(tilt, int | float) and 0.0 < tilt < math.pi / 2):
            tilt = _ONBOARD.max_tilt_rad
        horizontal = self.settings.accel_fraction * GRAVITY_MPS2 * math.tan(tilt)
        return np.array([horizontal, horizontal, 0.5 * GRAVITY_MPS2][: self._d])

    def _limit_speeds(self, limits) -> dict[int, float]:
        """Speed caps from `limits`: a dict id -> VehicleLimits-like, or one fleet-wide object
        (gcs.mission.vehicle_config.FleetLimits) with max_speed_mps; None or missing = none."""
        if limits is None:
            return {}
        items = limits.items() if hasattr(limits, "items") else [(v, limits) for v in self.vehicle_ids]
        out = {}
        for vid, lim in items:
            speed = getattr(lim, "max_speed_mps", None)
            if vid in self._index and isinstance(speed, int | float) and math.isfinite(speed) and speed > 0:
                out[self._index[vid]] = float(speed)
        return out

    @classmethod
    def from_config(cls, vehicle_ids: list[str], config, limits=None) -> CentralMpcPlanner:
        names = (
            "rate_hz sample_time_s horizon_steps target_weight formation_weight input_weight "
            "max_speed_mps d_safe_m dims max_obstacles constraint_margin_m pair_range_m "
            "model_delay_s disturbance accel_fraction accel_rows"
        ).split()
        kwargs = {n: getattr(config, n) for n in names if getattr(config, n, None) is not None}
        for n in ("model_delay_s", "disturbance"):  # YAML lists -> tuples
            if n in kwargs:
                kwargs[n] = tuple(kwargs[n])
        return cls(vehicle_ids, CentralMpcSettings(**kwargs), limits=limits)

    # -----------------------------------------------------------------------------------------
    # QP layout: z = [x_0 .. x_N, u_0 .. u_{N-1}], x_t = [p_1 v_1 .. p_M v_M], u_t = [u_1 .. u_M]

    def _xi(self, t: int, i: int, comp: int) -> int:
        return t * self._nx + i * self._ns + comp

    def _ui(self, t: int, i: int, axis: int) -> int:
        return (self._n + 1) * self._nx + t * self._nu + i * self._d + axis

    def _build_qp(self) -> None:
        s, m, d, n_h, nx, nu = self.settings, self._m, self._d, self._n, self._nx, self._nu
        nz = (n_h + 1) * nx + n_h * nu
        self._nz = nz
        # P pattern: every vehicle pair per state component for stages 1..N-1; per axis every
        # (p, v) x (p, v) pair for the terminal weight; R on the inputs (_p_values_coo).
        rows, cols = [], []
        comp_pairs = [(i, j) for i in range(m) for j in range(m)]
        for t in range(1, n_h):
            for c in range(self._ns):
                for i, j in comp_pairs:
                    rows.append(self._xi(t, i, c))
                    cols.append(self._xi(t, j, c))
        for a in range(d):
            comps = (a, d + a)
            for i, j in comp_pairs:
                for ci in comps:
                    for cj in comps:
                        rows.append(self._xi(n_h, i, ci))
                        cols.append(self._xi(n_h, j, cj))
        for t in range(n_h):
            for k in range(nu):
                rows.append(self._ui(t, k // d, k % d))
                cols.append(rows[-1])
        rows, cols = np.array(rows), np.array(cols)
        upper = rows <= cols
        self._p_rows, self._p_cols = rows[upper], cols[upper]
        p0 = sp.csc_matrix((np.ones(len(self._p_rows)), (self._p_rows, self._p_cols)), shape=(nz, nz))
        if p0.nnz != len(self._p_rows):
            raise AssertionError("duplicate entries in the cost pattern")
        order = np.lexsort((self._p_rows, self._p_cols))  # CSC data order: by column, then row
        self._p_order = order
        # initial values: the whole fleet as one group behind the virtual leader
        init = self._weights_for(((None, tuple(self.vehicle_ids)),), list(range(m)))
        p0 = sp.csc_matrix(
            (self._p_values_coo(init, self._terminal(init)[0]), (self._p_rows, self._p_cols)), shape=(nz, nz)
        )
        # Constraint rows.
        a_rows, a_cols, a_vals = [], [], []
        r = 0
        # x_0 = measured state
        for k in range(nx):
            a_rows.append(r + k)
            a_cols.append(k)
            a_vals.append(1.0)
        r += nx
        # dynamics: x_{t+1} - A x_t - B u_t = 0
        a1, b1 = self._a1, self._b1
        for t in range(n_h):
            for i in range(m):
                for c in range(self._ns):
                    row = r + i * self._ns + c
                    a_rows.append(row)
                    a_cols.append(self._xi(t + 1, i, c))
                    a_vals.append(1.0)
                    for c2 in range(self._ns):
                        if a1[c, c2] != 0.0:
                            a_rows.append(row)
                            a_cols.append(self._xi(t, i, c2))
                            a_vals.append(-a1[c, c2])
                    for ax in range(d):
                        if b1[c, ax] != 0.0:
                            a_rows.append(row)
                            a_cols.append(self._ui(t, i, ax))
                            a_vals.append(-b1[c, ax])
            r += nx
        self._eq_rows = r
        # velocity box at t = 1..N
        self._vel_row0 = r
        for t in range(1, n_h + 1):
            for i in range(m):
                for ax in range(d):
                    a_rows.append(r)
                    a_cols.append(self._xi(t, i, d + ax))
                    a_vals.append(1.0)
                    r += 1
        # acceleration (Zhao (4.5)) as the position loop's command at the start of each step,
        # omega^2 (u_t - p_t) - 2 zeta omega v_t, t = 0..N-1: what the onboard pid asks its tilt for
        self._acc_row0 = r
        loops = [PX4_HORIZONTAL, PX4_HORIZONTAL, PX4_VERTICAL][:d]
        for t in range(n_h):
            for i in range(m):
                for ax in range(d):
                    if s.accel_rows == "step":  # the velocity change over the step, per second
                        a_rows += [r, r]
                        a_cols += [self._xi(t + 1, i, d + ax), self._xi(t, i, d + ax)]
                        a_vals += [1.0 / s.sample_time_s, -1.0 / s.sample_time_s]
                    else:
                        w2, c = loops[ax].omega_radps ** 2, 2.0 * loops[ax].zeta * loops[ax].omega_radps
                        a_rows += [r, r, r]
                        a_cols += [self._ui(t, i, ax), self._xi(t, i, ax), self._xi(t, i, d + ax)]
                        a_vals += [w2, -w2, -c]
                    r += 1
        # pair axis rows: p_i[a] - p_j[a], t = 1..N
        self._pair_row0 = r
        for _i, _j in self._pairs:
            for t in range(1, n_h + 1):
                for ax in range(d):
                    a_rows += [r, r]
                    a_cols += [self._xi(t, _i, ax), self._xi(t, _j, ax)]
                    a_vals += [1.0, -1.0]
                    r += 1
        # obstacle rows: slot k, vehicle i, step s, end e in {0, 1} -> point s + e; d coefficients
        self._obs_row0 = r
        obs_entries = []
        for _k in range(s.max_obstacles):
            for i in range(m):
                for st in range(n_h):
                    for e in (0, 1):
                        for ax in range(d):
                            a_rows.append(r)
                            a_cols.append(self._xi(st + e, i, ax))
                            a_vals.append(1.0 if ax == 0 else 0.0)  # placeholder, replaced per step
                            obs_entries.append(len(a_rows) - 1)
                        r += 1
        self._n_rows = r
        a_mat = sp.csc_matrix((a_vals, (a_rows, a_cols)), shape=(r, nz))
        if a_mat.nnz != len(a_vals):
            raise AssertionError("duplicate entries in the constraint pattern")
        # position of each COO entry in the CSC data
        order = np.lexsort((np.array(a_rows), np.array(a_cols)))
        pos = np.empty(len(a_vals), dtype=np.int64)
        pos[order] = np.arange(len(a_vals))
        self._obs_data_idx = (
            pos[np.array(obs_entries, dtype=np.int64)].reshape(s.max_obstacles, m, n_h, 2, d)
            if s.max_obstacles
            else np.zeros((0, m, n_h, 2, d), dtype=np.int64)
        )
        self._ax = a_mat.data.copy()
        self._a_indices, self._a_indptr = a_mat.indices.copy(), a_mat.indptr.copy()
        # rows _relax_to_reference may move: all inequalities but the obstacle rows on x_0
        self._relaxable = np.zeros(r, dtype=bool)
        self._relaxable[self._eq_rows :] = True
        x0_rows = self._obs_row0 + np.arange(s.max_obstacles * m) * n_h * 2
        self._relaxable[x0_rows] = False
        self._l = np.zeros(r)
        self._u = np.zeros(r)
        self._l[self._eq_rows :] = -FREE
        self._u[self._eq_rows :] = FREE
        self._q = np.zeros(nz)
        self._qp = SparseQp(p0, self._q, a_mat, self._l, self._u, time_limit_s=s.time_limit_s, **s.osqp)
        if self._qp.P.nnz != p0.nnz:
            raise AssertionError("OSQP's P pattern differs from the planner's")

    # -----------------------------------------------------------------------------------------
    # cost

    def _weights_for(self, groups: tuple, flown: list[int]) -> np.ndarray:
        """W (M, M): target indicators + the complete-graph Laplacian of each group (docstring)."""
        s, m = self.settings, self._m
        w = np.zeros((m, m))
        flown_set = set(flown)
        for leader_id, member_ids in groups:
            members = [self._index[v] for v in member_ids if v in self._index and self._index[v] in flown_set]
            if leader_id is None:
                for i in members:
                    w[i, i] += s.target_weight
            elif self._index.get(leader_id) in flown_set:
                w[self._index[leader_id], self._index[leader_id]] += s.target_weight
            if len(members) > 1:
                we = s.formation_weight / (len(members) - 1)
                for a_, i in enumerate(members):
                    for j in members[a_ + 1 :]:
                        w[i, i] += we
                        w[j, j] += we
                        w[i, j] -= we
                        w[j, i] -= we
        return w

    def _structure_for(self, groups: tuple, flown: list[int]) -> _Structure:
        key = (groups, tuple(flown))
        cached = self._structures.get(key)
        if cached is not None:
            return cached
        w = self._weights_for(groups, flown)
        p_term, k_term = self._terminal(w)
        st = _Structure(key, w, p_term, k_term)
        if len(self._structures) > 64:
            self._structures.clear()
        self._structures[key] = st
        return st

    def _terminal(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-axis DARE of the stacked error system, assembled into the stacked ordering."""
        m, d, r_w = self._m, self._d, self.settings.input_weight
        p_full = np.zeros((self._nx, self._nx))
        k_full = np.zeros((self._nu, self._nx))
        eye = np.eye(m)
        for ax in range(d):
            a2 = self._a1[np.ix_([ax, d + ax], [ax, d + ax])]
            b2 = self._b1[[ax, d + ax], ax]
            a_ax = np.kron(a2, eye)
            b_ax = np.kron(b2[:, None], eye)
            q_ax = np.kron(np.eye(2), w)
            r_ax = r_w * eye
            k_ax, p_ax = dlqr(a_ax, b_ax, q_ax, r_ax)
            idx = np.concatenate([np.arange(m) * self._ns + ax, np.arange(m) * self._ns + d + ax])
            p_full[np.ix_(idx, idx)] = p_ax
            k_full[np.ix_(np.arange(m) * d + ax, idx)] = k_ax
        return p_full, k_full

    def _stage_q(self, weights: np.ndarray) -> np.ndarray:
        """Stage weight on the stacked state: W (x) I_2d (Zhao's outputs are the whole state)."""
        return np.kron(weights, np.eye(self._ns))

    def _p_values_coo(self, weights: np.ndarray, p_terminal: np.ndarray) -> np.ndarray:
        """Values of the P pattern (upper triangle) in the order of (_p_rows, _p_cols)."""
        rows, cols, n_x = self._p_rows, self._p_cols, self._nx
        vals = np.full(len(rows), self.settings.input_weight)
        is_x = rows < (self._n + 1) * n_x
        t = rows[is_x] // n_x
        lr, lc = rows[is_x] % n_x, cols[is_x] % n_x
        q_stage = self._stage_q(weights)
        vals[is_x] = np.where(t < self._n, q_stage[lr, lc], p_terminal[lr, lc])
        return vals

    # -----------------------------------------------------------------------------------------
    # one step

    def step(
        self,
        t_s: float,
        observations: dict[str, VehicleObservation],
        reference: FormationReference,
    ) -> dict[str, SetpointCommand]:
        s, m, d, n_h, ns = self.settings, self._m, self._d, self._n, self._ns
        extra: dict = {}
        self._update_ms = 0.0
        x0, flown, bad = self._measured_state(observations)
        x0 = self._delay_compensated(x0)
        missing = [vid for k, vid in enumerate(self.vehicle_ids) if k not in set(flown)]
        extra.update(missing=missing, bad_observations=bad)
        if not flown:
            self.last_info = PlannerStepInfo(0.0, extra)
            return self._held_commands(set())
        ref = self._equilibrium(reference, flown)
        if ref is None:
            extra["status"] = "bad reference"
            return self._fallback(t_s, x0, flown, None, reference, extra, 0.0)
        xe, ue, groups, down_cmd = ref
        st = self._structure_for(groups, flown)
        if self._structure is None or st.key != self._structure.key:
            self._update(Px=self._p_values_coo(st.weights, st.p_terminal)[self._p_order])
            self._structure = st
            extra["cost_updated"] = True
        self._down_cmd = down_cmd
        # Solve in coordinates centred on the fleet (the model is translation invariant): OSQP's
        # relative tolerances then act on metres of formation, not on distance from the origin.
        origin = x0.reshape(m, ns)[flown, :d].mean(axis=0)
        o_x = np.tile(np.concatenate([origin, np.zeros(d)]), m)
        o_u = np.tile(origin, m)
        x0_abs, xe_abs, ue_abs = x0, xe, ue
        x0, xe, ue = x0 - o_x, xe - o_x, ue - o_u
        self._v_ref = xe[n_h].reshape(m, ns)[:, d:]  # (M, d) reference velocity

        # Warm start and reference path: the last good plan's inputs shifted, rolled out from the
        # measured state, the tail (and the whole path at the first step) HOLDING position. The
        # plan ends at rest (terminal_rest), and at rest holding keeps it there, so the shifted
        # plan is feasible again: the sides and faces picked from it are consistent (recursive
        # feasibility, to the solver's tolerance). The terminal law would not be: it ignores
        # the obstacles and the other vehicles.
        u_guess = self._shifted_inputs(t_s, x0, xe, ue, st, o_u)
        x_guess = self._rollout(x0, u_guess)
        pos = x_guess.reshape(n_h + 1, m, ns)[:, :, :d]  # (N+1, M, d)

        # cost vector
        q = np.zeros(self._nz)
        q_stage = self._stage_q(st.weights)
        nxs = self._nx
        q[nxs : n_h * nxs] = -(xe[1:n_h] @ q_stage).ravel()
        q[n_h * nxs : (n_h + 1) * nxs] = -st.p_terminal @ xe[n_h]
        q[(n_h + 1) * nxs :] = -s.input_weight * ue.ravel()

        l, u = self._l, self._u
        l[:nxs] = u[:nxs] = x0
        flown_mask = np.zeros(m, dtype=bool)
        flown_mask[flown] = True
        fixed = np.repeat(flown_mask, d)
        v_lo = np.where(fixed, VELOCITY_FRACTION * self._v_lo.ravel(), -FREE)
        v_hi = np.where(fixed, VELOCITY_FRACTION * self._v_hi.ravel(), FREE)
        r_v = self._vel_row0
        l[r_v : r_v + n_h * m * d] = np.tile(v_lo, n_h)
        u[r_v : r_v + n_h * m * d] = np.tile(v_hi, n_h)
        r_a = self._acc_row0
        a_box = np.where(fixed, np.tile(self._a_max, m), FREE)
        l[r_a : r_a + n_h * m * d] = -np.tile(a_box, n_h)
        u[r_a : r_a + n_h * m * d] = np.tile(a_box, n_h)
        if s.terminal_rest:  # x_N moves with the reference: v_N = v^e_N (rest for a fixed target)
            v_end = np.clip(self._v_ref.ravel(), v_lo, v_hi)
            r_end = r_v + (n_h - 1) * m * d
            l[r_end : r_end + m * d] = np.where(fixed, v_end, v_lo)
            u[r_end : r_end + m * d] = np.where(fixed, v_end, v_hi)
        active = np.array([flown_mask[i] and flown_mask[j] for i, j in self._pairs], dtype=bool)
        near = active & (self._pair_min_sep(pos) <= s.d_safe_m + s.pair_range)
        if self._good is None:  # no plan yet: the hold reference says nothing of where they go
            near = active.copy()
        r0 = self._pair_row0
        self._l[r0 : self._obs_row0] = -FREE
        self._u[r0 : self._obs_row0] = FREE
        self._pair_last = {}
        self._set_pair_bounds(pos, near)
        goals = xe[n_h].reshape(m, ns)[:, :d]
        obs_info = self._set_obstacle_rows(reference, pos, flown, goals, origin)
        extra.update(obs_info)
        self._add_detour_forces(q, goals, pos[-1], st)
        extra["pair_pushes"] = self._add_pair_pushes(q, goals, pos[-1], st)
        if not (np.all(np.isfinite(q)) and np.all(l <= u)):
            extra["status"] = "bad problem data"
            return self._fallback(t_s, x0_abs, flown, st, reference, extra, self._update_ms, xe_abs, ue_abs)

        z_ref = np.concatenate([x_guess.ravel(), u_guess.ravel()])
        extra["relaxed_rows"] = self._relax_to_reference(z_ref)
        self._update(q=q, l=l, u=u)
        self._qp.warm_start(z_ref)
        qp_ms, resolves, iters = 0.0, 0, 0
        # pairs the reference itself brings inside d_safe (tracking error): their rows are relaxed
        # to what the reference keeps (recovery), so the plan is only checked to be no worse
        recovering = self._pairs_violated(pos, s.d_safe_m - 1e-3)
        first = self._good is None
        while True:
            res = self._qp.solve()
            qp_ms += res.solve_ms
            iters += res.iterations
            if not res.ok and first and "time limit" in res.status:
                # the first solve (every pair active, a cold factorisation) may take a second time
                # limit: the fleet hovers on its takeoff setpoints meanwhile (OSQP goes on from
                # where it stopped); seen over MAVLink on the loaded 2-core machine
                first = False
                continue
            if not res.ok:
                break
            plan_pos = res.x[: (n_h + 1) * nxs].reshape(n_h + 1, m, ns)[:, :, :d]
            close = active & ~recovering & self._pairs_violated(plan_pos, s.d_safe_m - 1e-3)
            newly = close & ~near
            if not newly.any() or resolves >= MAX_RESOLVES:
                extra["pair_violations"] = int(close.sum())
                if close.any():  # d_safe not kept on every step: not flown (fallback)
                    res = replace(res, ok=False, status="pair separation violated")
                break
            near |= newly
            self._set_pair_bounds(pos, newly)  # sides from the (pair-safe) reference, not this plan
            self._relax_to_reference(z_ref)
            self._update(l=l, u=u)
            self._qp.warm_start(res.x)
            resolves += 1
        extra["recovering_pairs"] = int((active & recovering).sum())
        solve_ms = qp_ms + self._update_ms
        extra.update(status=res.status, iterations=iters, resolves=resolves, active_pairs=int(near.sum()))
        if not res.ok:
            return self._fallback(t_s, x0_abs, flown, st, reference, extra, solve_ms, xe_abs, ue_abs)

        z = res.x
        xs = z[: (n_h + 1) * nxs].reshape(n_h + 1, nxs) + o_x
        us = z[(n_h + 1) * nxs :].reshape(n_h, self._nu) + o_u
        self._good = (float(t_s), us.copy(), xs.copy())
        yaw = _finite_or_none(getattr(reference, "leader_yaw_rad", None))
        commands, predicted = {}, {}
        for k in flown:
            vid = self.vehicle_ids[k]
            commands[vid] = SetpointCommand(
                position_ned_m=self._to_ned(us[0, k * d : (k + 1) * d], k), yaw_rad=yaw
            )
            predicted[vid] = np.array(
                [self._to_ned(xs[t, k * ns : k * ns + d], k) for t in range(1, n_h + 1)]
            )
        self._commands.update(commands)
        self.last_info = PlannerStepInfo(solve_ms, extra, predicted_ned_m=predicted, fallbacks={})
        return self._held_commands(set(commands)) | commands

    # -----------------------------------------------------------------------------------------
    # helpers of step

    def _measured_state(self, observations) -> tuple[np.ndarray, list[int], list[str]]:
        d, ns = self._d, self._ns
        x0 = self._x_last.copy()
        flown, bad = [], []
        for k, vid in enumerate(self.vehicle_ids):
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
            self._down_meas[k] = p[2]
            flown.append(k)
        self._x_last = x0.copy()
        return x0, flown, bad

    def _equilibrium(self, reference: FormationReference, flown: list[int]):
        """x^e (N+1, nx), u^e (N, nu), the group key and each vehicle's down command (2-D);
        None when the reference is malformed or not finite for a flown vehicle."""
        try:
            return self._equilibrium_of(reference, flown)
        except (AttributeError, TypeError, ValueError, KeyError):
            return None

    def _equilibrium_of(self, reference: FormationReference, flown: list[int]):
        s, m, d, n_h, ns = self.settings, self._m, self._d, self._n, self._ns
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
            members = tuple(v for v in g.member_ids if v in self._index)
            keyed.append((g.leader_id, members))
            target = np.asarray(g.target_ned_m, dtype=float).reshape(3)
            moving = g.leader_id is None and np.allclose(target, leader_pos)
            origin = slots.get(g.leader_id) if g.leader_id is not None else leader_slot
            for vid in members:
                seen.add(vid)
                slot = slots.get(vid)
                if slot is None or origin is None:
                    continue
                anchor[self._index[vid]] = target + np.asarray(slot, float) - np.asarray(origin, float)
                assigned[self._index[vid]] = True
                if moving:
                    vel[self._index[vid]] = lead_vel
        # vehicles in no group: each its own group behind the virtual leader
        for vid in self.vehicle_ids:
            if vid in seen:
                continue
            keyed.append((None, (vid,)))
            slot = slots.get(vid)
            if slot is not None:
                anchor[self._index[vid]] = leader_pos + np.asarray(slot, float) - leader_slot
                assigned[self._index[vid]] = True
                vel[self._index[vid]] = lead_vel
        x_last = self._x_last.reshape(m, ns)
        for k in range(m):
            if not assigned[k]:  # no slot (or its group leader has none): hold where it is
                anchor[k, :d] = x_last[k, :d]
                anchor[k, d:] = self._down_meas[k] if np.isfinite(self._down_meas[k]) else 0.0
                vel[k] = 0.0
        if not np.all(np.isfinite(anchor[flown])):
            return None
        steps = np.arange(n_h + 1)[:, None, None] * s.sample_time_s
        p_e = anchor[None, :, :d] + steps * vel[None, :, :d]  # (N+1, M, d)
        xe = np.concatenate([p_e, np.broadcast_to(vel[None, :, :d], p_e.shape)], axis=2).reshape(n_h + 1, -1)
        ue = (p_e[:n_h] + self._lag_s * vel[None, :, :d]).reshape(n_h, -1)
        down = anchor[:, 2] + 0.0
        return xe, ue, tuple(keyed), down

    def _delay_compensated(self, x0: np.ndarray) -> np.ndarray:
        """The measured state carried forward by the model delay under the command each vehicle
        flies now (the last one sent; before any, the steady command p + lag v): the state from
        which this step's command acts (module docstring)."""
        m, d, ns = self._m, self._d, self._ns
        xm = x0.reshape(m, ns).copy()
        u_prev = xm[:, :d] + self._lag_s * xm[:, d:]
        for k, vid in enumerate(self.vehicle_ids):
            cmd = self._commands.get(vid)
            if cmd is not None and cmd.position_ned_m is not None:
                u_prev[k] = np.asarray(cmd.position_ned_m, dtype=float)[:d]
        for ax, (a_d, b_d) in enumerate(self._delay_ab):
            pv = xm[:, [ax, d + ax]] @ a_d.T + u_prev[:, ax : ax + 1] @ b_d.T
            xm[:, ax], xm[:, d + ax] = pv[:, 0], pv[:, 1]
        return xm.ravel()

    def _to_ned(self, p: np.ndarray, k: int) -> np.ndarray:
        if self._d == 3:
            return np.array(p, dtype=float)
        return np.array([p[0], p[1], self._down_cmd[k]])

    def _rollout(self, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
        m, ns, d = self._m, self._ns, self._d
        a1t, b1t = self._a1.T, self._b1.T
        xs = np.empty((self._n + 1, m, ns))
        xs[0] = x0.reshape(m, ns)
        for t in range(self._n):
            xs[t + 1] = xs[t] @ a1t + us[t].reshape(m, d) @ b1t
        return xs.reshape(self._n + 1, -1)

    def _terminal_input(self, x: np.ndarray, xe: np.ndarray, ue: np.ndarray, st: _Structure) -> np.ndarray:
        """u = u^e + K (x - x^e), with the command offset u - p clipped per axis so that the
        model's steady speed (omega / (2 zeta)) |u - p| stays at 0.9 max_speed: the unconstrained
        law would command positions tens of metres away (and speeds far past the limit)."""
        u = ue + st.k_terminal @ (x - xe)
        p = x.reshape(self._m, self._ns)[:, : self._d]
        reach = 0.9 * self._vmax[:, None] * self._lag_s[None, :]
        off = np.clip(u.reshape(self._m, self._d) - p, -reach, reach)
        return (p + off).ravel()

    def _shifted_inputs(self, t_s, x0, xe, ue, st, o_u) -> np.ndarray:
        n_h, m, d, ns = self._n, self._m, self._d, self._ns
        us = np.empty((n_h, self._nu))
        start = 0
        good = getattr(self, "_good", None)
        if good is not None:
            shift = int(round((t_s - good[0]) / self.settings.sample_time_s))
            shift = max(shift, 0)
            keep = max(0, n_h - shift)
            us[:keep] = good[1][shift : shift + keep] - o_u
            start = keep
        x = x0
        if start > 0:  # the old plan's inputs with the tracking law on the error from its states
            xs_old = good[2][shift : shift + start] - np.tile(np.concatenate([o_u[:d], np.zeros(d)]), m)
            xm = x0.reshape(m, ns)
            for t in range(start):
                xo = xs_old[t].reshape(m, ns)
                e = xm - xo
                corr = e[:, :d] * self._k_track[:, 0] + e[:, d:] * self._k_track[:, 1]
                us[t] = (us[t].reshape(m, d) + corr).ravel()
                xm = xm @ self._a1.T + us[t].reshape(m, d) @ self._b1.T
            x = xm.ravel()
        steady = (self._lag_s * self._v_ref).ravel()  # the command that keeps v = v^e
        for t in range(start, n_h):
            us[t] = x.reshape(self._m, self._ns)[:, : self._d].ravel() + steady  # see step
            x = (
                x.reshape(self._m, self._ns) @ self._a1.T + us[t].reshape(self._m, self._d) @ self._b1.T
            ).ravel()
        return us

    def _pair_min_sep(self, pos: np.ndarray) -> np.ndarray:
        """min over the path of |p_i - p_j|_inf, per pair."""
        i, j = self._pair_arrays()
        rel = pos[:, i, :] - pos[:, j, :]
        return np.abs(rel).max(axis=2).min(axis=0)

    def _pair_arrays(self):
        arr = getattr(self, "_pair_ij", None)
        if arr is None:
            arr = (
                np.array([p[0] for p in self._pairs], dtype=int),
                np.array([p[1] for p in self._pairs], dtype=int),
            )
            self._pair_ij = arr
        return arr

    def _set_pair_bounds(self, pos: np.ndarray, near: np.ndarray) -> None:
        """Bounds of the fixed pair rows from the reference path `pos` (N+1, M, d)."""
        s, n_h, d = self.settings, self._n, self._d
        npairs = len(self._pairs)
        r0 = self._pair_row0
        lo = self._l[r0 : r0 + npairs * n_h * d].reshape(npairs, n_h, d)  # views: written in place
        hi = self._u[r0 : r0 + npairs * n_h * d].reshape(npairs, n_h, d)
        d_row = s.d_safe_m + s.constraint_margin_m
        d_tight = d_row + 2.0 * self._margin[1:]  # (N, d): row t is point t + 1; both vehicles err
        last = self._pair_last
        for k in np.nonzero(near)[0]:
            i, j = self._pairs[k]
            rel = pos[:, i, :] - pos[:, j, :]
            g, _ = pair_separation_rows(rel, d_row)
            axis = np.argmax(np.abs(g), axis=1)
            sign = g[np.arange(n_h), axis]
            # step 0: only a side the current relative position already keeps (module docstring)
            now = np.concatenate([rel[0], -rel[0]])
            ok = now >= s.d_safe_m
            if ok.any() and not ok[axis[0] + (0 if sign[0] > 0 else d)]:
                nxt = np.concatenate([rel[1], -rel[1]])
                score = np.where(ok, np.minimum(now, nxt), -np.inf)
                best = int(np.argmax(score))
                axis[0], sign[0] = best % d, (1.0 if best < d else -1.0)
            last[k] = (axis[-1], sign[-1])
            # end of step t -> point t+1 (row index t); start of step t >= 1 -> point t (row t-1)
            pts = [(np.arange(n_h), axis, sign)]
            if n_h > 1:
                a_s, s_s = axis[1:], sign[1:]
                clash = (a_s == axis[:-1]) & (s_s != sign[:-1])
                keep = ~clash
                pts.append((np.arange(n_h - 1)[keep], a_s[keep], s_s[keep]))
            for rows_t, ax, sg in pts:
                plus = sg > 0
                lo[k, rows_t[plus], ax[plus]] = d_tight[rows_t[plus], ax[plus]]
                hi[k, rows_t[~plus], ax[~plus]] = -d_tight[rows_t[~plus], ax[~plus]]

    def _relax_to_reference(self, z_ref: np.ndarray) -> int:
        """Feasibility by construction (module docstring): every inequality row the reference
        z_ref (the shifted plan rolled out from the measured state, which meets the dynamics
        exactly) violates is relaxed to the reference's own value, so z_ref is a feasible point
        of the QP. The x_0 obstacle rows are kept: a vehicle inside an obstacle itself is a
        solver failure (contract). Returns the number of rows relaxed."""
        a_mat = sp.csc_matrix((self._ax, self._a_indices, self._a_indptr), shape=(self._n_rows, self._nz))
        val = a_mat @ z_ref
        lo, hi = self._l, self._u
        low = self._relaxable & (val < lo)
        high = self._relaxable & (val > hi)
        lo[low] = val[low] - RELAX_SLACK
        hi[high] = val[high] + RELAX_SLACK
        return int(low.sum() + high.sum())

    def _pairs_violated(self, pos: np.ndarray, dist: float, from_step: int = 0) -> np.ndarray:
        """Per pair: does a straight step (from from_step on) of the relative path enter the open
        box |r|_inf < dist?"""
        i, j = self._pair_arrays()
        rel = pos[:, i, :] - pos[:, j, :]  # (N+1, P, d)
        r0, dr = rel[:-1], rel[1:] - rel[:-1]
        with np.errstate(divide="ignore", invalid="ignore"):
            s1 = (-dist - r0) / dr
            s2 = (dist - r0) / dr
        lo_a = np.where(dr != 0, np.minimum(s1, s2), np.where(np.abs(r0) < dist, -np.inf, np.inf))
        hi_a = np.where(dr != 0, np.maximum(s1, s2), np.where(np.abs(r0) < dist, np.inf, -np.inf))
        lo = np.maximum(lo_a.max(axis=2), 0.0)
        hi = np.minimum(hi_a.min(axis=2), 1.0)
        return np.any((hi - lo > 1e-9)[from_step:], axis=0)

    def _obstacle_shapes(self, reference: FormationReference, pos0: np.ndarray, flown: list[int]):
        shapes = []
        obstacles = tuple(getattr(reference, "obstacles", ()) or ())
        for ob in obstacles:
            try:
                shape = ob.shape.inflated(float(ob.margin_m))
            except (AttributeError, TypeError, ValueError):
                continue
            dist = 0.0
            if len(obstacles) > self.settings.max_obstacles:  # only then is "nearest" needed
                dist = min(shape.horizontal_distance_m(np.r_[pos0[k, :2], 0.0]) for k in flown)
            shapes.append((dist, ob.id, shape, ob.shape))
        shapes.sort(key=lambda e: e[0])
        return shapes

    def _set_obstacle_rows(self, reference, pos, flown: list[int], goals, origin) -> dict:
        """Rows of the obstacles nearest the fleet; pos, goals are relative to origin."""
        s, n_h, d = self.settings, self._n, self._d
        shapes = self._obstacle_shapes(reference, pos[0] + origin, flown)
        used = shapes[: s.max_obstacles]
        r0 = self._obs_row0
        nrow = self._m * n_h * 2
        self._l[r0 : r0 + s.max_obstacles * nrow] = -FREE
        self._u[r0 : r0 + s.max_obstacles * nrow] = FREE
        ax_new = self._ax.copy()
        reach = 1.2 * 2.0 * math.sqrt(d) * float(self._vmax.max()) * n_h * s.sample_time_s
        detours = np.zeros((self._m, d))
        recovering = []
        for slot, (_, ob_id, shape, raw) in enumerate(used):
            a, b = shape.halfspaces() if d == 3 else shape.halfspaces_2d()
            b = b - a @ origin
            footprint = (shape if hasattr(shape, "vertices_ne_m") else shape.as_prism()).footprint_ne_m()
            footprint = footprint - origin[:2]
            for i in flown:
                g, h = segment_halfspaces(a, b, pos[:, i, :], active_within_m=reach)
                push = self._detour_direction(
                    a, b, g, footprint, pos[:, i, :], goals[i], self._margin, s.constraint_margin_m
                )
                if push is not None:
                    detours[i] += push
                on = np.isfinite(h)
                idx = self._obs_data_idx[slot, i]  # (N, 2, d)
                ax_new[idx[on]] = np.repeat(g[on][:, None, :], 2, axis=1)
                base = r0 + (slot * self._m + i) * n_h * 2
                lrow = np.repeat(h + s.constraint_margin_m, 2).reshape(n_h, 2)
                ga = np.abs(np.nan_to_num(g))  # |a|_1-weighted reach of the error at each point
                lrow += np.stack([(ga * self._margin[:-1]).sum(1), (ga * self._margin[1:]).sum(1)], axis=1)
                lrow[0, 0] = h[0]  # the measured point: the face itself, untightened
                rows = base + np.arange(n_h * 2).reshape(n_h, 2)
                if self._in_margin(shape, raw, pos[0, i] + origin, i):
                    # inside the inflation but not the obstacle (tracking error): get out by
                    # x_2 instead of failing (x_0 and x_1 rows off); inside the obstacle
                    # itself the x_0 row stays and the QP is infeasible (contract)
                    on[0] = False
                    lrow[1, :] = -FREE
                    recovering.append(f"{self.vehicle_ids[i]}:{ob_id}")
                self._l[rows[on]] = lrow[on]
        changed = not np.array_equal(ax_new, self._ax)
        if changed:
            self._ax = ax_new
            self._update(Ax=ax_new)
        self._detours = detours
        return {
            "recovering": recovering,
            "detours": int(np.count_nonzero(np.any(detours != 0.0, axis=1))),
            "obstacles_used": [e[1] for e in used],
            "obstacles_dropped": len(shapes) - len(used),
            "constraints_changed": changed,
        }

    def _in_margin(self, inflated, raw, p: np.ndarray, k: int) -> bool:
        """Is the point inside the inflated obstacle but outside the obstacle itself? (2-D: the
        footprints, at the vehicle's measured altitude ignored.)"""
        if self._d == 3:
            return bool(inflated.contains(p) and not raw.contains(p))
        q = np.r_[p, 0.0]
        return inflated.horizontal_distance_m(q) == 0.0 and raw.horizontal_distance_m(q) > 0.0

    @staticmethod
    def _detour_direction(a, b, g, footprint, path, goal, margin, constraint_m) -> np.ndarray | None:
        """Deadlock breaker (project choice). The faces follow the reference path, so a plan
        pressed against a side face with its goal behind that face stays there for ever (the
        goal's pull is normal to the face, and the plan keeps putting the way round off until
        later). For the earliest step whose face the reference presses against (end point within
        UNBLOCK_M of the plane) while the goal lies behind that plane, the vehicle is pushed along
        the face towards the face's end vertex with the shorter detour |p - v| + |v - goal|:
        the unit direction (horizontal) is returned, the caller scales it. Top and bottom faces
        are left alone."""
        k = len(footprint)
        finite = np.all(np.isfinite(g), axis=1)
        face = np.argmax(np.where(finite[:, None], np.nan_to_num(g) @ a.T, -np.inf), axis=1)
        # the rows are tightened by the constraint margin and the error reach (|a|_1 margin[t])
        tight = constraint_m + np.einsum("td,td->t", np.abs(a[face]), margin[1:])
        pressed = np.einsum("td,td->t", a[face], path[1:]) - b[face] <= UNBLOCK_M + tight
        behind = a[face] @ goal - b[face] < 0.0
        hits = np.nonzero(finite & (face < k) & pressed & behind)[0]
        if len(hits) == 0:
            return None
        j, end = int(face[hits[0]]), path[hits[0] + 1]
        lengths = [
            np.hypot(*(v - end[:2])) + np.hypot(*(goal[:2] - v))
            for v in (footprint[j], footprint[(j + 1) % k])
        ]
        best = footprint[j] if lengths[0] <= lengths[1] else footprint[(j + 1) % k]
        tangent = np.array([-a[j, 1], a[j, 0]])  # along the face
        if tangent @ (best - end[:2]) < 0.0:
            tangent = -tangent
        out = np.zeros(len(end))
        out[:2] = tangent
        return out

    def _add_detour_forces(self, q: np.ndarray, goals: np.ndarray, ends: np.ndarray, st: _Structure) -> None:
        """A linear cost -F dir . p_t on every predicted point of a blocked vehicle, F larger than
        the goal's pull along the face (weight x (tangential distance + 1 m)): the plan slides
        along the face."""
        n_h, d, ns, nxs = self._n, self._d, self._ns, self._nx
        for i in np.nonzero(np.any(self._detours != 0.0, axis=1))[0]:
            direction = self._detours[i] / np.linalg.norm(self._detours[i])
            # beat the goal's pull along the face (its tangential part) by a 1 m spring
            reach = abs(float((goals[i] - ends[i]) @ direction)) + 1.0
            w_stage = st.weights[i, i]
            w_term = st.p_terminal[i * ns, i * ns]
            for t in range(1, n_h + 1):
                w = w_stage if t < n_h else w_term
                q[t * nxs + i * ns : t * nxs + i * ns + d] -= w * reach * direction

    def _add_pair_pushes(self, q: np.ndarray, goals: np.ndarray, ends: np.ndarray, st: _Structure) -> int:
        """Deadlock breaker for pairs (project choice): the sides follow the reference, so two
        vehicles whose goals lie the other way round along the axis that separates them (e.g.
        two groups splitting across each other) would stay pressed together for ever. When the
        reference end keeps them within UNBLOCK_M of d_safe on that axis and their goals are
        on opposite sides of it, they are pushed apart along the other axis on which they are
        farthest apart (a linear cost, as for obstacles, of (d_safe + 1 m) x their weight):
        once that axis separates them more, the helper picks it and they can pass."""
        s, n_h, d, ns, nxs = self.settings, self._n, self._d, self._ns, self._nx
        pushes = 0
        for k, (axis, sign) in self._pair_last.items():
            i, j = self._pairs[k]
            rel_end = ends[i] - ends[j]
            rel_goal = goals[i] - goals[j]
            tight = 2.0 * self._margin[-1, axis]  # the rows at the horizon end are tightened by it
            if sign * rel_end[axis] > s.d_safe_m + s.constraint_margin_m + tight + UNBLOCK_M:
                continue
            if sign * rel_goal[axis] >= s.d_safe_m or np.max(np.abs(rel_goal)) < s.d_safe_m:
                continue  # not in each other's way, or goals that conflict anyway
            others = [a for a in range(d) if a != axis]
            alt = max(others, key=lambda a: abs(rel_end[a]))
            side = 1.0 if rel_end[alt] >= 0.0 else -1.0
            for t in range(1, n_h + 1):
                for v, sgn in ((i, side), (j, -side)):
                    w = st.weights[v, v] if t < n_h else st.p_terminal[v * ns, v * ns]
                    q[t * nxs + v * ns + alt] -= sgn * w * (s.d_safe_m + 1.0)
            pushes += 1
        return pushes

    def _update(self, **data) -> None:
        """SparseQp.update, timed: a new matrix value makes OSQP refactor its KKT matrix there,
        which is solver time (counted in solve_ms)."""
        t0 = time.perf_counter()
        self._qp.update(**data)
        self._update_ms += (time.perf_counter() - t0) * 1e3

    def _held_commands(self, exclude: set) -> dict[str, SetpointCommand]:
        return {vid: c for vid, c in self._commands.items() if vid not in exclude}

    # -----------------------------------------------------------------------------------------
    # fallbacks

    def _fallback(self, t_s, x0, flown, st, reference, extra, solve_ms, xe=None, ue=None):
        m, d, ns, n_h = self._m, self._d, self._ns, self._n
        kinds: dict[str, str] = {}
        u_cmd = np.empty((m, d))
        xm = x0.reshape(m, ns)
        good = getattr(self, "_good", None)
        shift = None
        if good is not None:
            shift = int(round((t_s - good[0]) / self.settings.sample_time_s))
        plan_ok = good is not None and 1 <= shift <= n_h - 1
        if plan_ok:
            u_cmd[:] = good[1][shift].reshape(m, d)
            for k in flown:
                kinds[self.vehicle_ids[k]] = "previous_plan"
        else:
            if st is not None and xe is not None:
                u_cmd[:] = self._terminal_input(x0, xe[0], ue[0], st).reshape(m, d)
                law = "terminal_law"
            else:
                u_cmd[:] = xm[:, :d]
                law = "hold"
            if law == "terminal_law":
                unsafe = self._unsafe_step(xm, u_cmd, reference, flown)
                u_cmd[unsafe] = xm[unsafe, :d]
            else:
                unsafe = np.ones(m, dtype=bool)
            for k in flown:
                kinds[self.vehicle_ids[k]] = "hold" if unsafe[k] else law
        if not np.all(np.isfinite(u_cmd[flown])):
            u_cmd[flown] = xm[flown, :d]
            for k in flown:
                kinds[self.vehicle_ids[k]] = "hold"
        if d == 2:
            for k in flown:  # a 2-D plan keeps the last altitude command, else the measured one
                prev = self._commands.get(self.vehicle_ids[k])
                if not math.isfinite(self._down_cmd[k]):
                    self._down_cmd[k] = prev.position_ned_m[2] if prev is not None else self._down_meas[k]
        if plan_ok:  # the rest of the plan being flown, its last state repeated
            rest = good[2][shift:]
            xs = np.vstack([rest, np.repeat(rest[-1:], n_h + 1 - len(rest), axis=0)]).reshape(n_h + 1, m, ns)
        else:  # the model under the (held) command
            xs = self._rollout(x0, np.tile(u_cmd.ravel(), (n_h, 1))).reshape(n_h + 1, m, ns)
        yaw = _finite_or_none(getattr(reference, "leader_yaw_rad", None))
        commands, predicted = {}, {}
        for k in flown:
            vid = self.vehicle_ids[k]
            commands[vid] = SetpointCommand(position_ned_m=self._to_ned(u_cmd[k], k), yaw_rad=yaw)
            predicted[vid] = np.array([self._to_ned(xs[t, k, :d], k) for t in range(1, n_h + 1)])
        self._commands.update(commands)
        extra["fallback"] = True
        self.last_info = PlannerStepInfo(solve_ms, extra, predicted_ned_m=predicted, fallbacks=kinds)
        return self._held_commands(set(commands)) | commands

    def _unsafe_step(self, xm: np.ndarray, u_cmd: np.ndarray, reference, flown: list[int]) -> np.ndarray:
        """Per vehicle: does its next model step under u_cmd cross an obstacle or come within
        d_safe of another's next step?"""
        m, d = self._m, self._d
        x1 = xm @ self._a1.T + u_cmd @ self._b1.T
        p0, p1 = xm[:, :d], x1[:, :d]
        unsafe = np.zeros(m, dtype=bool)
        flown_mask = np.zeros(m, dtype=bool)
        flown_mask[flown] = True
        for _, _, shape, _ in self._obstacle_shapes(reference, p0, flown):
            for k in flown:
                a3 = np.r_[p0[k], 0.0] if d == 2 else p0[k]
                b3 = np.r_[p1[k], 0.0] if d == 2 else p1[k]
                if d == 2:
                    a3[2] = b3[2] = -0.5 * (shape.alt_min_m + shape.alt_max_m)  # footprint at any altitude
                if shape.segment_intersects(a3, b3):
                    unsafe[k] = True
        close = self._pairs_violated(np.stack([p0, p1]), self.settings.d_safe_m)
        for c, (i, j) in zip(close, self._pairs, strict=True):
            if c and flown_mask[i] and flown_mask[j]:
                unsafe[i] = unsafe[j] = True
        return unsafe
