"""Terminal set (4.9) of Zhao 2012 ch. 4: the maximal (robust) positively invariant set of the
terminal law.

Under the terminal law u = u_e + K (x - x_e) the error e = x - x_e obeys e+ = A_K e + G w with
A_K = A + B K and |w| <= w_bound (a box). The terminal set is the largest set of errors from which
that closed loop keeps the constraints H e <= b at every future step for every disturbance
sequence: O = {e : H A_K^j e <= b - m_j, j = 0, 1, ...}, m_j the support of the j-step reach set
(gcs.planners.tightening.tightening_margins). It is finitely determined when A_K is stable and O
is bounded in the constrained directions: the rows of step J + 1 are redundant once the LP
max over O_J of h' A_K^(J+1) e stays within its bound for every row (Gilbert and Tan 1991, the
robust version of Kolmanovsky and Gilbert 1998). Method note: docs/methods/zhao2012_mpc_ch1-4.md
sections 3.4 and 10 ("Terminal set").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog

from gcs.planners.tightening import tightening_margins

REDUNDANCY_TOL = 1e-9
_CACHE: dict[bytes, TerminalSet] = {}  # planners are built often with the same model (LPs: ~10 ms each)


@dataclass(frozen=True)
class TerminalSet:
    """{e : h e <= b}, and how many closed-loop steps determined it."""

    h: np.ndarray  # (r, n)
    b: np.ndarray  # (r,)
    steps: int

    def contains(self, e: ArrayLike, tol: float = 1e-9) -> bool:
        return bool(np.all(self.h @ np.asarray(e, dtype=float) <= self.b + tol))

    def support(self, c: ArrayLike) -> float:
        """max c' e over the set (inf if unbounded in c)."""
        return _lp_max(np.asarray(c, dtype=float), self.h, self.b)


def _lp_max(c: np.ndarray, h: np.ndarray, b: np.ndarray) -> float:
    res = linprog(-c, A_ub=h, b_ub=b, bounds=[(None, None)] * len(c), method="highs")
    if res.status == 3:
        return float("inf")
    if res.status != 0:
        raise ValueError(f"terminal set: LP failed ({res.message})")
    return float(-res.fun)


def maximal_invariant_set(
    a_cl: ArrayLike,
    h: ArrayLike,
    b: ArrayLike,
    g: ArrayLike | None = None,
    w_bound: ArrayLike | None = None,
    max_steps: int = 200,
) -> TerminalSet:
    """The maximal robust positively invariant set of e+ = a_cl e + g w, |w| <= w_bound, inside
    h e <= b. ValueError if it is empty (the disturbance's reach outgrows the constraints) or not
    determined within max_steps (a_cl not stable, or the set unbounded along a_cl's slow modes)."""
    a = np.asarray(a_cl, dtype=float)
    h0 = np.atleast_2d(np.asarray(h, dtype=float))
    b0 = np.asarray(b, dtype=float)
    n = a.shape[0]
    if g is None or w_bound is None:
        g_m, w = np.zeros((n, 1)), np.zeros(1)
    else:
        g_m = np.asarray(g, dtype=float).reshape(n, -1)
        w = np.atleast_1d(np.asarray(w_bound, dtype=float))
    key = b"|".join(x.tobytes() for x in (a, h0, b0, g_m, w)) + str(max_steps).encode()
    if key not in _CACHE:
        _CACHE[key] = _build(a, h0, b0, g_m, w, max_steps)
    return _CACHE[key]


def _build(
    a: np.ndarray, h0: np.ndarray, b0: np.ndarray, g_m: np.ndarray, w: np.ndarray, max_steps: int
) -> TerminalSet:
    margins = tightening_margins(h0, a, g_m, w, max_steps + 1)
    rows, bounds = [h0], [b0 - margins[0]]
    hj = h0
    for j in range(1, max_steps + 1):
        bj = b0 - margins[j]
        if np.any(bj < 0.0):
            raise ValueError(
                f"terminal set is empty: the disturbance's {j}-step reach exceeds the constraints"
            )
        hj = hj @ a
        hs, bs = np.vstack(rows), np.concatenate(bounds)
        if all(_lp_max(hj[i], hs, bs) <= bj[i] + REDUNDANCY_TOL for i in range(len(bj))):
            return TerminalSet(hs, bs, j - 1)
        rows.append(hj)
        bounds.append(bj)
    raise ValueError(f"terminal set not determined within {max_steps} steps (is the closed loop stable?)")
