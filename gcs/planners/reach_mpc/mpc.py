"""reach_mpc's QP: track the slot over the horizon with Euler-angle and thrust commands.

min sum_k (x_k - r_k)' Q (x_k - r_k) + u_k' R u_k  s.t.  x_{k+1} = A x_k + B u_k, x_0 given,
|pitch_cmd| <= b_pitch, |roll_cmd| <= b_roll (nominal or tightened by the envelope, 6.17),
a_T within the thrust bounds. Sparse, built once (gcs/planners/qp.py), only l, u and q change.
Method note: docs/methods/zhao2012_ch6_reach.md.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from gcs.planners.qp import QpResult, SparseQp
from gcs.planners.reach_mpc.config import ReachMpcConfig
from gcs.planners.reach_mpc.model import NU, NX, discrete


class AttitudeMpc:
    def __init__(self, cfg: ReachMpcConfig, thrust_bounds_mps2: tuple[float, float]) -> None:
        h = cfg.horizon_steps
        self.h = h
        a, b = discrete(cfg.attitude_lag_s, cfg.step_s)
        self.b_dyn = b
        q = np.diag([cfg.q_position] * 3 + [cfg.q_velocity] * 3 + [cfg.q_angle] * 2)
        r = np.diag([cfg.r_angle, cfg.r_angle, cfg.r_thrust])
        self.q = q
        nxv, nuv = NX * h, NU * h  # x_1..x_H, u_0..u_{H-1}
        self.nxv = nxv
        p = sp.block_diag([sp.kron(sp.eye(h), q), sp.kron(sp.eye(h), r)], format="csc")
        # Dynamics: x_{k+1} - A x_k - B u_k = 0 (x_0 moves to the right-hand side).
        ax = sp.kron(sp.eye(h), -sp.eye(NX)) + sp.kron(sp.eye(h, k=-1), a)
        bu = sp.kron(sp.eye(h), b)
        eq = sp.hstack([ax, bu])
        ineq = sp.hstack([sp.csc_matrix((nuv, nxv)), sp.eye(nuv)])
        self.a_mat = sp.vstack([eq, ineq], format="csc")
        self.a_dyn = a
        self.lo_t, self.hi_t = thrust_bounds_mps2
        zeros = np.zeros(nxv + nuv)
        lo, hi = self._bounds(np.zeros(NX), cfg.max_tilt_rad, cfg.max_tilt_rad)
        self.qp = SparseQp(p, zeros, self.a_mat, lo, hi, max_iter=4000)

    def _bounds(self, x0: np.ndarray, b_pitch: float, b_roll: float):
        eq = np.zeros(NX * self.h)
        eq[:NX] = -self.a_dyn @ x0
        ub = np.tile([b_pitch, b_roll, self.hi_t], self.h)
        lb = np.tile([-b_pitch, -b_roll, self.lo_t], self.h)
        return np.concatenate([eq, lb]), np.concatenate([eq, ub])

    def solve(self, x0: np.ndarray, refs: np.ndarray, b_pitch: float, b_roll: float) -> QpResult:
        """refs (H, NX): the state reference at steps 1..H."""
        lo, hi = self._bounds(x0, b_pitch, b_roll)
        lin = np.concatenate([-(refs @ self.q).ravel(), np.zeros(NU * self.h)])
        self.qp.update(q=lin, l=lo, u=hi)
        return self.qp.solve()

    def first_input(self, res: QpResult) -> np.ndarray:
        assert res.x is not None
        return res.x[self.nxv : self.nxv + NU]

    def states(self, res: QpResult) -> np.ndarray:
        assert res.x is not None
        return res.x[: self.nxv].reshape(self.h, NX)
