"""Constraint tightening for robust MPC (Richards & How; Zhao 2012 (5.11)-(5.12) and ch. 4 §4.4).

A linear system x+ = A x + B u + D w with bounded disturbance |w_k| <= w_bound (componentwise, a box
W) is planned with the nominal model and stabilised between re-plans by the feedback u = K x (so the
prediction error e obeys e+ = (A + B K) e + D w = a_cl e + D w). After t steps the error lies in
the reach set R_t = (+)_{j<t} L_j D W, L_0 = I, L_{j+1} = a_cl L_j (Minkowski sum). A constraint
row h' x <= b held by the nominal plan at step t is therefore held by the true state if it is
tightened to h' x <= b - margin[t], margin[t] = max_{e in R_t} h' e = sum_{j<t} |h' L_j D| w_bound
(the support function of a box is |.|_1 weighted by its half-widths). margin[0] = 0: the first
predicted point is the measured state. Zhao writes the same thing as X_t = X (-) R_t, U_t = U (-) K R_t
(Pontryagin difference); for input rows pass rows = h' K.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def tightening_margins(
    rows: ArrayLike, a_cl: ArrayLike, d: ArrayLike, w_bound: ArrayLike, steps: int
) -> np.ndarray:
    """margin[t, i] = sum_{j<t} |rows[i] @ L_j @ d| @ w_bound, t = 0..steps; shape (steps+1, r).

    rows (r, n): constraint normals h'; a_cl (n, n): closed loop A + B K; d (n, q): disturbance
    input; w_bound (q,): componentwise bound (>= 0) of w.
    """
    h = np.atleast_2d(np.asarray(rows, dtype=float))
    a = np.asarray(a_cl, dtype=float)
    dm = np.asarray(d, dtype=float)
    if dm.ndim == 1:
        dm = dm[:, None]
    w = np.atleast_1d(np.asarray(w_bound, dtype=float))
    n = a.shape[0]
    if a.shape != (n, n) or h.shape[1] != n or dm.shape[0] != n or w.shape != (dm.shape[1],):
        raise ValueError(f"shape mismatch: rows {h.shape}, a_cl {a.shape}, d {dm.shape}, w_bound {w.shape}")
    if steps < 0:
        raise ValueError("steps must be >= 0")
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(a)) and np.all(np.isfinite(dm))):
        raise ValueError("rows, a_cl and d must be finite")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("w_bound must be finite and >= 0")
    margin = np.zeros((steps + 1, h.shape[0]))
    hl = h.copy()  # rows @ L_j
    for t in range(1, steps + 1):
        margin[t] = margin[t - 1] + np.abs(hl @ dm) @ w
        hl = hl @ a
    return margin
