"""One OSQP problem with a fixed sparsity pattern, set up once and updated every solve.

Every MPC planner builds its QP once (matrices in CSC form with every entry that can ever be
nonzero present, zeros included) and then only updates vectors (q, l, u) and, where the model
changes, the values of P and A. OSQP then reuses its factorisation pattern and warm-starts from
the previous solution, which is what keeps a solve well under a millisecond.

`solve` never raises on a bad problem: it returns a QpResult whose `ok` says whether the
solution can be flown. Planners fall back on their own (previous plan, terminal law, hold).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import ArrayLike

_SOLVED = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}

# Defaults for MPC: tight enough that constraints hold to 1e-4 (the tests check limits to 1e-3),
# polished so active constraints are met exactly when polishing succeeds.
DEFAULT_SETTINGS = dict(
    verbose=False,
    eps_abs=1e-5,
    eps_rel=1e-5,
    max_iter=20000,
    polishing=True,
    warm_starting=True,
    adaptive_rho=True,
)


@dataclass(slots=True)
class QpResult:
    ok: bool
    x: np.ndarray | None  # primal solution (None when not ok)
    status: str  # OSQP's status text ("solved", "primal infeasible", "time limit reached", ...)
    solve_ms: float  # wall time of the solve call
    iterations: int
    objective: float
    y: np.ndarray | None = None  # dual solution (None when not ok): a warm start for the next solve


class SparseQp:
    """min 1/2 x'Px + q'x  s.t.  l <= Ax <= u, with P and A patterns fixed at construction."""

    def __init__(
        self,
        P: ArrayLike | sp.spmatrix,
        q: ArrayLike,
        A: ArrayLike | sp.spmatrix,
        l: ArrayLike,
        u: ArrayLike,
        time_limit_s: float | None = None,
        **settings: Any,
    ) -> None:
        self.P = sp.triu(sp.csc_matrix(P), format="csc")  # OSQP reads the upper triangle
        self.A = sp.csc_matrix(A)
        self.n, self.m = self.P.shape[0], self.A.shape[0]
        self.q = np.asarray(q, dtype=float).copy()
        self.l = np.asarray(l, dtype=float).copy()
        self.u = np.asarray(u, dtype=float).copy()
        opts = dict(DEFAULT_SETTINGS)
        opts.update(settings)
        if time_limit_s is not None:
            opts["time_limit"] = float(time_limit_s)
        self._polishing = bool(opts.get("polishing"))
        self._solver = osqp.OSQP()
        self._solver.setup(self.P, self.q, self.A, self.l, self.u, **opts)

    def update(
        self,
        q: ArrayLike | None = None,
        l: ArrayLike | None = None,
        u: ArrayLike | None = None,
        Px: ArrayLike | None = None,
        Ax: ArrayLike | None = None,
    ) -> None:
        """New vectors, or new values of P (upper triangle) / A in their CSC data order."""
        kwargs = {}
        if q is not None:
            self.q = np.asarray(q, dtype=float)
            kwargs["q"] = self.q
        if l is not None:
            self.l = np.asarray(l, dtype=float)
            kwargs["l"] = self.l
        if u is not None:
            self.u = np.asarray(u, dtype=float)
            kwargs["u"] = self.u
        if Px is not None:
            kwargs["Px"] = np.asarray(Px, dtype=float)
            self.P.data[:] = kwargs["Px"]  # kept in step: data() hands the current problem on
        if Ax is not None:
            kwargs["Ax"] = np.asarray(Ax, dtype=float)
            self.A.data[:] = kwargs["Ax"]
        if kwargs:
            self._solver.update(**kwargs)

    def data(self) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
        """The problem as last loaded (P upper triangle, q, A, l, u): for gcs.planners.miqp,
        which solves it again with mixed-integer rows in place of some of its rows."""
        return self.P, self.q, self.A, self.l, self.u

    def warm_start(self, x: np.ndarray, y: np.ndarray | None = None) -> None:
        """Primal (and dual) starting point of the next solve."""
        if y is None:
            self._solver.warm_start(x=np.asarray(x, dtype=float))
        else:
            self._solver.warm_start(x=np.asarray(x, dtype=float), y=np.asarray(y, dtype=float))

    def set_max_iter(self, max_iter: int) -> None:
        """Cap the iterations of the next solves (a search can give up early on a candidate)."""
        self._solver.update_settings(max_iter=int(max_iter))

    def solve(self) -> QpResult:
        t0 = time.perf_counter()
        try:
            if self._polishing:
                with _c_stdout_silenced():
                    r = self._solver.solve(raise_error=False)
            else:
                r = self._solver.solve(raise_error=False)
        except ValueError as err:  # OSQP refuses e.g. l > u outright
            return QpResult(False, None, f"refused: {err}", (time.perf_counter() - t0) * 1e3, 0, np.nan)
        ms = (time.perf_counter() - t0) * 1e3
        ok = r.info.status_val in _SOLVED and r.x is not None and bool(np.all(np.isfinite(r.x)))
        x = r.x.copy() if ok else None
        y = r.y.copy() if ok and r.y is not None else None
        return QpResult(ok, x, r.info.status, ms, int(r.info.iter), float(r.info.obj_val), y)


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """OSQP 1.1 prints "Polishing not needed ..." from C even with verbose=False; a live GCS
    would print it at every solve. Point file descriptor 1 at /dev/null for the call (about
    10 us; Python's own sys.stdout is flushed first so nothing of ours is lost)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(_DEVNULL_FD, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


_DEVNULL_FD = os.open(os.devnull, os.O_WRONLY)


def csc_pattern_index(matrix: sp.csc_matrix, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Positions in matrix.data of the entries (rows[k], cols[k]) (which must be in the pattern),
    for writing new values with SparseQp.update(Ax=...)."""
    m = sp.csc_matrix(matrix)
    index = np.empty(len(rows), dtype=int)
    for k, (r, c) in enumerate(zip(rows, cols, strict=True)):
        start, end = m.indptr[c], m.indptr[c + 1]
        hit = np.nonzero(m.indices[start:end] == r)[0]
        if len(hit) == 0:
            raise KeyError(f"entry ({r}, {c}) is not in the sparsity pattern")
        index[k] = start + hit[0]
    return index
