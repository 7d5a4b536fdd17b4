"""The safe maneuver envelope of one solve (thesis 6.4.5, Fig. 6.6 steps 1-4).

Over the envelope states z = (v_N, v_E, pitch, roll) of the linear model (model.py; the
subsystem is closed: it does not depend on position), in coordinates normalised by their
nominal bounds (so the safe set's box is the unit box and the ellipsoid's axes compare
states of different units):
1. forwards N-step reachable set of the current state: A^N z0 (+) sum_k A^k B U (a zonotope);
2. backwards N-step reachable set of the safe set S: {z in S | A^N z in S (+) (-sum_k A^k B U)}
   (the state-constrained set: a safe state is itself in S);
   both as template polyhedra (support functions, exact in each template direction: the unit
   axes and every +-e_i +- e_j), the way MPT's polytopic sets are outer-approximated;
3. their intersection Omega, its vertices (scipy's Qhull halfspace intersection from a
   Chebyshev centre found by scipy linprog) and the minimum-volume ellipsoid covering them,
   min log det A^-1 s.t. ||A x_i + b|| <= 1 (6.15), by Khachiyan's algorithm (written here: no
   maintained Python library computes a Loewner-John ellipsoid without a conic solver);
4. SVD of A: semi-axes 1/s_k; the bound of the state i to modify is scaled by lambda_i /
   lambda_max (6.17), lambda_i the semi-axis most aligned with state i.
S: |v| <= max_speed, |angle| <= max_tilt and |pitch| + |roll| <= tilt_sum_max (the coupled
dynamic envelope). A failure (empty Omega, a flat or degenerate ellipsoid) raises
ReachFailure; the planner then flies the nominal bounds and counts it ("reach_failed").
Method note: docs/methods/zhao2012_ch6_reach.md.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

from gcs.planners.reach_mpc.model import discrete

ENV = (3, 4, 6, 7)  # v_N, v_E, pitch, roll in the model's state
PITCH, ROLL = 2, 3  # their places in z


MIN_DEPTH = 0.02  # normalised units: a reused interior point must be this deep inside Omega


class ReachFailure(Exception):
    """The envelope could not be computed (the reason is the message)."""


@dataclass(frozen=True, slots=True)
class Envelope:
    scale: np.ndarray  # (2,) factors <= 1 of the pitch and roll bounds (6.17)
    semi_axes: np.ndarray  # of the ellipsoid, normalised units, descending
    vertices: int  # of Omega


def template_directions(n: int) -> np.ndarray:
    rows = [s * np.eye(n)[i] for i in range(n) for s in (1.0, -1.0)]
    for i, j in itertools.combinations(range(n), 2):
        for si, sj in itertools.product((1.0, -1.0), repeat=2):
            d = np.zeros(n)
            d[i], d[j] = si, sj
            rows.append(d / np.sqrt(2.0))
    return np.array(rows)


class ReachabilityEnvelope:
    """Steps 1-4 for one vehicle model; built once (the set maps), evaluated every solve."""

    def __init__(self, tau_s: float, step_s: float, steps: int, max_speed_mps: float,
                 max_tilt_rad: float, tilt_sum_max_rad: float) -> None:  # fmt: skip
        a, b = discrete(tau_s, step_s)
        idx = np.array(ENV)
        scale = np.array([max_speed_mps, max_speed_mps, max_tilt_rad, max_tilt_rad])
        d_inv = np.diag(1.0 / scale)
        az = d_inv @ a[np.ix_(idx, idx)] @ np.diag(scale)  # normalised z' = D^-1 z
        bz = d_inv @ b[idx][:, :2] * max_tilt_rad  # inputs normalised to [-1, 1]
        self.scale = scale
        self.dirs = template_directions(4)
        self.a_n = np.linalg.matrix_power(az, steps)
        gens = np.hstack([np.linalg.matrix_power(az, k) @ bz for k in range(steps)])  # (4, 2N)
        self.h_inputs = np.abs(self.dirs @ gens).sum(axis=1)  # support of sum A^k B U
        # The safe set S (normalised): unit box and the diamond |pitch| + |roll| <= s.
        s = tilt_sum_max_rad / max_tilt_rad
        rows = [np.eye(4)[i] * sg for i in range(4) for sg in (1.0, -1.0)]
        offs = [1.0] * 8
        for sp, sr in itertools.product((1.0, -1.0), repeat=2):
            rows.append(np.array([0.0, 0.0, sp, sr]))
            offs.append(s)
        self.safe_h, self.safe_k = np.array(rows), np.array(offs)
        h_safe = np.array([_support(self.safe_h, self.safe_k, d) for d in self.dirs])
        # Backwards set: d . (A^N z) <= h_S(d) + h_R(d) for every template d.
        # ... and inside S itself (a safe state is in S: the state-constrained backwards set is a
        # subset of S, so S's halfspaces are part of its outer approximation).
        self.back_h = np.vstack([self.dirs @ self.a_n, self.safe_h])
        self.back_k = np.concatenate([h_safe + self.h_inputs, self.safe_k])
        self._interior: np.ndarray | None = None  # the last Omega's interior point (reused when inside)

    def envelope(self, z0: np.ndarray) -> Envelope:
        """Steps 1-4 from the (physical) envelope state z0 = (v_N, v_E, pitch, roll)."""
        zn = np.asarray(z0, float) / self.scale
        fwd_k = self.dirs @ (self.a_n @ zn) + self.h_inputs
        h = np.vstack([self.dirs, self.back_h])
        k = np.concatenate([fwd_k, self.back_k])
        vertices, self._interior = _vertices(h, k, self._interior)
        p, _ = min_volume_ellipsoid(vertices)
        a_mat = _sqrtm_spd(p)  # E = {z | ||A (z - c)|| <= 1}, A = P^(1/2)
        u, sv, vt = np.linalg.svd(a_mat)
        if not np.all(np.isfinite(sv)) or sv.min() <= 0.0 or sv.max() / sv.min() > 1e6:
            raise ReachFailure("degenerate ellipsoid")
        axes = 1.0 / sv  # semi-axes, ascending in sv -> descending here
        lam_max = axes.max()
        out = np.ones(2)
        for n, i in enumerate((PITCH, ROLL)):
            k_star = int(np.argmax(np.abs(vt[:, i])))  # the axis most aligned with state i
            out[n] = axes[k_star] / lam_max
        return Envelope(out, np.sort(axes)[::-1], len(vertices))


def _support(h: np.ndarray, k: np.ndarray, d: np.ndarray) -> float:
    r = linprog(-d, A_ub=h, b_ub=k, bounds=[(None, None)] * len(d), method="highs")
    if r.status != 0:
        raise ValueError("the safe set is empty or unbounded")
    return float(-r.fun)


def _vertices(h: np.ndarray, k: np.ndarray, hint: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of {z | h z <= k} and the interior point used; ReachFailure when it is empty or
    flat. `hint` (the last step's point) is reused when it is still well inside (every
    halfspace at least MIN_DEPTH away), which spares the Chebyshev-centre LP on most steps."""
    n = h.shape[1]
    norms = np.linalg.norm(h, axis=1)
    if hint is not None and np.min((k - h @ hint) / norms) > MIN_DEPTH:
        inside = hint
    else:
        c = np.zeros(n + 1)
        c[-1] = -1.0  # maximise the Chebyshev radius
        r = linprog(c, A_ub=np.hstack([h, norms[:, None]]), b_ub=k,
                    bounds=[(None, None)] * n + [(0.0, None)], method="highs")  # fmt: skip
        if r.status != 0 or r.x[-1] < 1e-6:
            raise ReachFailure("empty intersection of the forwards and backwards reachable sets")
        inside = r.x[:n]
    try:
        hs = HalfspaceIntersection(np.hstack([h, -k[:, None]]), inside)
    except Exception as err:  # Qhull: a flat or otherwise degenerate polytope
        raise ReachFailure(f"degenerate safe set ({type(err).__name__})") from None
    pts = hs.intersections[np.all(np.isfinite(hs.intersections), axis=1)]
    pts = np.unique(np.round(pts, 9), axis=0)
    if len(pts) <= n:
        raise ReachFailure("degenerate safe set (too few vertices)")
    return pts, inside


def min_volume_ellipsoid(points: np.ndarray, tol: float = 1e-2, max_iter: int = 2000):
    """Khachiyan's algorithm with Todd and Yildirim's away steps (the Wolfe-Atwood variant):
    (P, c) with {z | (z-c)' P (z-c) <= 1} the minimum-volume ellipsoid covering `points`
    (m, n) (the solution of 6.15). Stops when every point's Mahalanobis value M_j is within
    (1 +- tol)(n + 1) (the optimality conditions; the ellipsoid grown by tol covers every point),
    which the away steps reach in a few dozen iterations where plain Khachiyan took thousands."""
    m, n = points.shape
    d = n + 1.0
    q = np.vstack([points.T, np.ones(m)])  # (n+1, m)
    u = np.full(m, 1.0 / m)
    xinv = mvals = None
    for it in range(max_iter):
        if it % 50 == 0:  # exact (X^-1, M) now and then; rank-one updates in between
            try:
                xinv = np.linalg.inv(q @ (u[:, None] * q.T))
            except np.linalg.LinAlgError:
                raise ReachFailure("degenerate ellipsoid (flat vertex set)") from None
            mvals = np.einsum("ij,jk,ki->i", q.T, xinv, q)
        assert xinv is not None and mvals is not None
        j = int(np.argmax(mvals))
        support = np.flatnonzero(u > 0.0)
        i = int(support[np.argmin(mvals[support])])
        up, down = mvals[j] / d - 1.0, 1.0 - mvals[i] / d
        if max(up, down) <= tol:
            break
        if up >= down:  # towards the point farthest outside: X' = (1-s) X + s q_j q_j'
            step = (mvals[j] - d) / (d * (mvals[j] - 1.0))
            a, k, sign = step / (1.0 - step), j, 1.0
            u *= 1.0 - step
            u[j] += step
            scale = 1.0 / (1.0 - step)
        else:  # away from the point deepest inside: X' = (1+s) X - s q_i q_i'
            step = min((d - mvals[i]) / (d * (mvals[i] - 1.0)), u[i] / (1.0 - u[i]))
            a, k, sign = step / (1.0 + step), i, -1.0
            u *= 1.0 + step
            u[i] = max(u[i] - step, 0.0)
            scale = 1.0 / (1.0 + step)
        # Sherman-Morrison: (X + sign a q_k q_k')^-1, then the common factor.
        hk = xinv @ q[:, k]
        g = q.T @ hk
        denom = 1.0 + sign * a * mvals[k]
        if denom <= 1e-12:
            raise ReachFailure("degenerate ellipsoid (flat vertex set)")
        xinv = scale * (xinv - (sign * a / denom) * np.outer(hk, hk))
        mvals = scale * (mvals - (sign * a / denom) * g * g)
    c = points.T @ u
    cov = points.T @ (u[:, None] * points) - np.outer(c, c)
    try:
        p = np.linalg.inv(cov) / n
    except np.linalg.LinAlgError:
        raise ReachFailure("degenerate ellipsoid (singular shape matrix)") from None
    if not np.all(np.isfinite(p)):
        raise ReachFailure("degenerate ellipsoid (non-finite shape matrix)")
    return p, c


def _sqrtm_spd(p: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh((p + p.T) / 2.0)
    if w.min() <= 0.0:
        raise ReachFailure("degenerate ellipsoid (shape matrix not positive definite)")
    return (v * np.sqrt(w)) @ v.T
