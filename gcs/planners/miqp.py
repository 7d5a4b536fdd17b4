"""Exact mixed-integer obstacle avoidance for the MPC planners (`obstacle_method: miqp`).

Zhao 2012 §4.5 (and §5.4 for the chapter-5 MPC) keeps a predicted point x out of a convex
obstacle {x : a_j.x < b_j for all j} with one binary per face, written with a big M:

    a_j.x >= b_j - M_j (1 - beta_j),   sum_j beta_j >= 1,   beta_j in {0, 1},

M_j from explicit bounds on the predicted positions (4.19). The planners' QP (built for OSQP,
gcs.planners.qp.SparseQp) is solved again here with its convexified obstacle rows (faces fixed
from the shifted plan, gcs.planners.obstacle_constraints) replaced by those rows. One binary
vector per SEGMENT t (x_t -> x_{t+1}), imposed at both ends (project choice: the same number of
binaries as the thesis's one per point, and like the convexified rows it keeps the whole segment
outside, so the two methods differ only in who chooses the face: the solver, or the shifted plan).

Solver: DAQP (dual active-set QP solver for MPC, PyPI `daqp`) solves every relaxation, dense and
warm-started from its parent's active set; the branch and bound over the binaries is this module's
(depth first, most fractional binary, the child agreeing with the incumbent first). DAQP's own
branch and bound is as fast but stops only on wall time, and a lockstep flight must not depend on
the machine: here `max_nodes` is the deterministic limit, `time_limit_s` (real-time flights only)
the wall one. The incumbent is the convexified QP's plan (the previous plan's binaries): the tree
only looks for better, and a limit that stops the search flies the best found so far (the
convexified plan at worst), counted as a time-out. Method note: docs/methods/zhao2012_mpc_ch1-4.md
section 3.8.2 and "Exact mixed-integer obstacles".
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

_INF = 1e30  # DAQP's infinity
_FEAS_TOL = 1e-6
_INT_TOL = 1e-6
_EQ = 5  # DAQP's sense of an equality row
# Strict convexity: the binaries have no cost (DAQP's dual active set needs H > 0; at 1e-6 it
# wrongly reports the mmpc relaxations infeasible, at 1e-4 not: measured), the plan a tiny one.
_BETA_REG = 1e-4
_X_REG = 1e-8


@dataclass(frozen=True)
class Disjunction:
    """Points (point k's position = maps[k] @ x) that must all lie on the safe side of one
    common face among the eligible ones: normal_j . p_k >= lower[k, j]."""

    maps: tuple[np.ndarray, ...]  # each (d, n): the point's position as a linear map of x
    normals: np.ndarray  # (F, d) unit outward normals
    lower: np.ndarray  # (points, F) right-hand sides, margins included
    eligible: np.ndarray  # (F,) bool: faces that may be chosen (e.g. the current position is outside)
    box_lo: np.ndarray  # (points, d) bounds of each point's position (4.19): the big M
    box_hi: np.ndarray


@dataclass(slots=True)
class MiqpResult:
    ok: bool
    x: np.ndarray | None
    status: str  # "optimal" | "node limit" | "time limit" | "infeasible" | "no incumbent"
    solve_ms: float
    nodes: int
    improved: bool  # better than the incumbent it started from
    objective: float

    @property
    def timed_out(self) -> bool:
        return self.status in ("node limit", "time limit")


def solve_miqp(
    P: sp.spmatrix,
    q: np.ndarray,
    A: sp.spmatrix,
    l: np.ndarray,
    u: np.ndarray,
    drop_rows: np.ndarray,
    disjunctions: list[Disjunction],
    incumbent: np.ndarray | None,
    max_nodes: int,
    time_limit_s: float | None = None,
) -> MiqpResult:
    """min 1/2 x'Px + q'x s.t. l <= Ax <= u (rows `drop_rows` removed) and the disjunctions.

    P: the upper triangle (OSQP's form). incumbent: a feasible x (the convexified plan) or None.
    The search stops after max_nodes relaxations, or time_limit_s of wall time when given."""
    import daqp  # here, not at import: a convexified flight does not need it

    t0 = time.perf_counter()
    prob = _Dense.build(P, q, A, l, u, drop_rows, disjunctions)
    best_x, best_f = None, math.inf
    start_beta = None
    if incumbent is not None:
        beta = prob.beta_of(incumbent)
        if beta is not None:
            z = np.concatenate([incumbent, beta])
            best_x, best_f = z, prob.objective(z)
            start_beta = beta
    f_incumbent = best_f
    # depth-first over bound vectors of the binaries: (lo, hi) arrays
    stack = [(np.zeros(prob.nb), np.ones(prob.nb))]
    nodes, status = 0, "optimal"
    model = daqp.Model()
    first = True
    while stack:
        if nodes >= max_nodes:
            status = "node limit"
            break
        if time_limit_s is not None and time.perf_counter() - t0 > time_limit_s:
            status = "time limit"
            break
        lo_b, hi_b = stack.pop()
        nodes += 1
        blo, bhi = prob.bounds(lo_b, hi_b)
        if first:
            model.setup(prob.H, prob.f, prob.A, bhi, blo, prob.sense)
            first = False
        else:
            model.update(bupper=bhi, blower=blo)
        z, fval, flag, _info = model.solve()
        if flag != 1 or fval >= best_f - 1e-9 * max(1.0, abs(best_f)):
            continue  # infeasible, or no better than the incumbent: prune
        beta = z[prob.n :]
        frac = np.abs(beta - np.round(beta))
        k = int(np.argmax(frac)) if prob.nb else 0
        if prob.nb == 0 or frac[k] <= _INT_TOL:
            best_x, best_f = np.asarray(z, dtype=float).copy(), float(fval)
            continue
        up = (lo_b.copy(), hi_b.copy())
        up[0][k] = 1.0
        down = (lo_b.copy(), hi_b.copy())
        down[1][k] = 0.0
        prefer_up = start_beta[k] > 0.5 if start_beta is not None else beta[k] >= 0.5
        stack.extend([down, up] if prefer_up else [up, down])  # the preferred child is popped first
    ms = (time.perf_counter() - t0) * 1e3
    if best_x is None:
        return MiqpResult(
            False, None, "infeasible" if status == "optimal" else status, ms, nodes, False, math.nan
        )
    improved = best_f < f_incumbent - 1e-9 * max(1.0, abs(best_f))
    return MiqpResult(True, best_x[: prob.n].copy(), status, ms, nodes, improved, best_f)


@dataclass
class _Dense:
    """The dense problem DAQP solves: variables [x (n); beta (nb)], every variable bounded first
    (DAQP's simple bounds), then the kept rows, the big-M rows and the sum-of-binaries rows."""

    n: int
    nb: int
    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    lo: np.ndarray  # rows' bounds (after the simple bounds)
    hi: np.ndarray
    sense: np.ndarray
    disj: list[tuple[Disjunction, int]]  # each disjunction and its first binary's index in beta

    @classmethod
    def build(cls, P, q, A, l, u, drop_rows, disjunctions) -> _Dense:
        n = P.shape[0]
        pu = sp.csc_matrix(P).toarray()
        hx = pu + pu.T - np.diag(np.diag(pu))
        keep = np.ones(A.shape[0], dtype=bool)
        keep[np.asarray(drop_rows, dtype=int)] = False
        keep &= np.isfinite(l) | np.isfinite(u)
        nb = sum(len(d.normals) for d in disjunctions)
        a_keep = sp.csr_matrix(A)[keep].toarray()
        rows = [np.hstack([a_keep, np.zeros((a_keep.shape[0], nb))])]
        lo = [np.where(np.isfinite(l[keep]), l[keep], -_INF)]
        hi = [np.where(np.isfinite(u[keep]), u[keep], _INF)]
        sense = [np.where(np.isclose(l[keep], u[keep]), _EQ, 0)]
        disj, col = [], 0
        for d in disjunctions:
            nf, dims = len(d.normals), d.normals.shape[1]
            disj.append((d, col))
            for k, pmap in enumerate(d.maps):
                box_min = _box_min(d.normals, d.box_lo[k], d.box_hi[k])  # (F,) min of a_j.p over the box
                big_m = np.maximum(0.0, d.lower[k] - box_min)  # (F,)
                block = np.zeros((nf + dims, n + nb))
                block[:nf, :n] = d.normals @ pmap
                block[np.arange(nf), n + col + np.arange(nf)] = -big_m
                block[nf:, :n] = pmap  # (4.19): the bounds M relies on
                rows.append(block)
                lo.append(np.concatenate([d.lower[k] - big_m, d.box_lo[k]]))
                hi.append(np.concatenate([np.full(nf, _INF), d.box_hi[k]]))
                sense.append(np.zeros(nf + dims))
            total = np.zeros((1, n + nb))
            total[0, n + col : n + col + nf] = d.eligible.astype(float)
            rows.append(total)
            lo.append(np.ones(1))
            hi.append(np.full(1, _INF))
            sense.append(np.zeros(1))
            col += nf
        h = np.zeros((n + nb, n + nb))
        h[:n, :n] = hx
        h += np.diag(np.concatenate([np.full(n, _X_REG), np.full(nb, _BETA_REG)]))
        f = np.concatenate([np.asarray(q, dtype=float), np.zeros(nb)])
        # the simple bounds of every variable come first in DAQP's bound vectors
        sen = np.concatenate([np.zeros(n + nb)] + sense).astype(np.int32)
        return cls(n, nb, h, f, np.vstack(rows), np.concatenate(lo), np.concatenate(hi), sen, disj)

    def bounds(self, lo_b: np.ndarray, hi_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        blo = np.concatenate([np.full(self.n, -_INF), lo_b, self.lo])
        bhi = np.concatenate([np.full(self.n, _INF), hi_b, self.hi])
        return blo, bhi

    def objective(self, z: np.ndarray) -> float:
        return float(0.5 * z @ self.H @ z + self.f @ z)

    def beta_of(self, x: np.ndarray) -> np.ndarray | None:
        """The binaries of a plan: one eligible face every point of each disjunction is outside
        of (the one with the most room); None when the plan meets no face for some disjunction
        or leaves its box (it cannot be the incumbent)."""
        beta = np.zeros(self.nb)
        for d, col in self.disj:
            pts = np.array([m @ x for m in d.maps])
            if np.any(pts < d.box_lo - _FEAS_TOL) or np.any(pts > d.box_hi + _FEAS_TOL):
                return None
            room = np.min(pts @ d.normals.T - d.lower, axis=0)  # (F,)
            room[~d.eligible] = -np.inf
            j = int(np.argmax(room))
            if room[j] < -1e-5:
                return None
            beta[col + j] = 1.0
        return beta


def _box_min(normals: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min over the box [lo, hi] of normal_j . x, for each face j."""
    return np.sum(np.where(normals > 0, normals * lo, normals * hi), axis=1)
