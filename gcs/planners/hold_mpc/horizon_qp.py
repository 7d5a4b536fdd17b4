"""The QP of one horizon H of hold_mpc: its layout, its sparse matrices, its per-update data.

Method note: docs/methods/zhao2012_mpc_ch5-7.md §2.2 (input hold), §10.2 (the QP condensed within
each hold block) and §10.7 (warm start, OSQP settings). Variables [U_0..U_{H-1}; X_0..X_H]: the
held input and block-start state of every block, X_0 = x0 as an equality row; the fine state j
steps into block b is x_{b,j} = A^j X_b + G_j U_b, so every fine-step row (speed, tilt,
obstacles, all tightened) is a row on (X_b, U_b) and a block's stage cost a constant quadratic
form on them. N = 1 (the conventional MPC) gives the usual sparse QP with a state at every Td.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from gcs.planners.hold_mpc.config import HoldMpcConfig
from gcs.planners.hold_mpc.constraints import TERMINAL_INDEX, TightenedConstraints
from gcs.planners.hold_mpc.model import NU, NX, POS, HoldModel
from gcs.planners.qp import SparseQp

# OSQP accuracy 1e-3 (m, m/s, rad): ten times below the tightening margins after the first steps
# (0.008 m, 0.067 m/s at step 5); polishing rarely pays here; scaling=25 Ruiz passes (the states
# and inputs span 4 decades). max_iter is set per QP (the search's iteration caps).
# adaptive_rho_interval fixed at 50 iterations: OSQP's default picks it from the measured setup
# time, which would make a plan depend on the machine's load.
QP_SETTINGS = dict(
    eps_abs=1e-3, eps_rel=1e-3, polishing=False, max_iter=1000, scaling=25, adaptive_rho_interval=50
)

# What a row of the QP means, to carry duals from one QP to a shifted one: ("x0", i),
# ("dyn", block, i), ("state", fine step, i), ("input", block, i), ("term", i),
# ("obs", obstacle, fine step, segment).
RowKey = tuple


@dataclass
class ObstacleRows:
    """One obstacle's rows of one kind (inner fine steps, or block ends): for each row its segment t,
    its fine step k, where its coefficients sit in A.data, and the map from the face normal to
    them (the position of x_k as a function of the row's variables)."""

    rows: np.ndarray
    segments: np.ndarray
    steps: np.ndarray
    data_index: np.ndarray
    maps: np.ndarray


@dataclass(frozen=True)
class HorizonSolution:
    """One QP solve: the fine states (T+1, 12) and held inputs (H, 4), None unless solved."""

    states: np.ndarray | None
    inputs: np.ndarray | None
    solve_ms: float
    status: str
    iterations: int


@dataclass
class _Triplets:
    """A sparse matrix under construction (COO)."""

    rows: list[int] = field(default_factory=list)
    cols: list[int] = field(default_factory=list)
    vals: list[float] = field(default_factory=list)

    def put(self, r0: int, c0: int, m: np.ndarray) -> None:
        rr, cc = np.nonzero(m)
        self.rows.extend((r0 + rr).tolist())
        self.cols.extend((c0 + cc).tolist())
        self.vals.extend(m[rr, cc].tolist())


@dataclass(frozen=True)
class _ObstacleEntry:
    row: int
    segment: int
    step: int
    j: int  # fine step within its block (1..nb; nb: the block's end)
    cols: np.ndarray


class HorizonQp:
    """The QP for `blocks` hold blocks and `n_obstacles` obstacles, set up once (OSQP) and
    updated per MPC update (linear cost, bounds, obstacle coefficients)."""

    def __init__(
        self,
        model: HoldModel,
        limits: TightenedConstraints,
        config: HoldMpcConfig,
        blocks: int,
        n_obstacles: int,
    ) -> None:
        nb = self.nb = config.block_steps
        self.blocks = blocks
        self.t_steps = blocks * nb
        self.n_obs = n_obstacles
        self.nu = NU * blocks
        self.nvar = self.nu + NX * (blocks + 1)
        self.apow, self.gsum = model.apow, model.gsum  # A^j, G_j for j = 0..nb
        self.p_terminal = model.p_terminal
        self.conventional = config.conventional

        coo = _Triplets()
        self.n_eq = self._equality_rows(coo)
        self.r_state = self.n_eq
        self.r_input = self._state_rows(coo, self.r_state, limits.state_rows)
        self.r_term = self._input_rows(coo, self.r_input)
        self.r_obs = self._terminal_rows(coo, self.r_term)
        entries, self.m = self._obstacle_placeholders(coo, self.r_obs)
        self.row_keys = self._row_keys(len(limits.state_rows), entries)
        self.row_of = {key: i for i, key in enumerate(self.row_keys)}
        self._dual_maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        amat = sp.csc_matrix((coo.vals, (coo.rows, coo.cols)), shape=(self.m, self.nvar))
        amat.sort_indices()
        self.amat = amat
        self.ax = amat.data.copy()
        self.obs = self._obstacle_rows(amat, entries) if n_obstacles else []
        self.pmat = self._cost_matrix(model)
        self.block_q = model.block_linear  # (nb, 16, 12): -2 M_j' Q, stage reference -> q on z_b
        self.l0, self.u0 = self._fixed_bounds(limits)
        self.terminal_box = None if config.conventional else limits.terminal_box(self.t_steps)
        self.qp = SparseQp(self.pmat, np.zeros(self.nvar), self.amat, self.l0, self.u0, **QP_SETTINGS)
        self.max_iter = QP_SETTINGS["max_iter"]
        self.last_x: np.ndarray | None = None
        self.last_y: np.ndarray | None = None

    # layout ----------------------------------------------------------------------------------
    def xcol(self, b: int) -> int:
        """The first column of X_b, b = 0..H."""
        return self.nu + NX * b

    def _put_point(self, coo: _Triplets, r0: int, k: int, c: np.ndarray) -> None:
        """Rows c x_k on fine step k = b nb + j (1 <= j <= nb): on X_{b+1} at the block's end,
        else c A^j on X_b and c G_j on U_b."""
        b, j = divmod(k - 1, self.nb)
        j += 1
        if j == self.nb:
            coo.put(r0, self.xcol(b + 1), c)
        else:
            coo.put(r0, self.xcol(b), c @ self.apow[j])
            coo.put(r0, NU * b, c @ self.gsum[j])

    def _equality_rows(self, coo: _Triplets) -> int:
        """X_0 = x0, then the dynamics per block: -X_{b+1} + A^nb X_b + G_nb U_b = 0."""
        coo.put(0, self.xcol(0), np.eye(NX))
        r = NX
        for b in range(self.blocks):
            coo.put(r, self.xcol(b + 1), -np.eye(NX))
            coo.put(r, self.xcol(b), self.apow[self.nb])
            coo.put(r, NU * b, self.gsum[self.nb])
            r += NX
        return r

    def _state_rows(self, coo: _Triplets, r: int, srows: np.ndarray) -> int:
        """The speed and tilt rows at every fine step k = 1..T."""
        for k in range(1, self.t_steps + 1):
            self._put_point(coo, r, k, srows)
            r += len(srows)
        return r

    def _input_rows(self, coo: _Triplets, r: int) -> int:
        for i in range(self.blocks):
            coo.put(r, NU * i, np.eye(NU))
            r += NU
        return r

    def _terminal_rows(self, coo: _Triplets, r: int) -> int:
        """The target set's rows on X_H (variable horizon only)."""
        if self.conventional:
            return r
        coo.put(r, self.xcol(self.blocks), np.eye(NX)[TERMINAL_INDEX])
        return r + len(TERMINAL_INDEX)

    def _inner_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """The columns of X_b and of U_b the position of an inner fine step can depend on."""
        nb = self.nb
        if nb <= 1:
            return np.zeros(0, int), np.zeros(0, int)
        cols_x = np.nonzero(np.any(np.abs(np.array(self.apow[1:nb])[:, POS]) > 0, axis=(0, 1)))[0]
        cols_u = np.nonzero(np.any(np.abs(np.array(self.gsum[1:nb])[:, POS]) > 0, axis=(0, 1)))[0]
        return cols_x, cols_u

    def _obstacle_placeholders(self, coo: _Triplets, r: int) -> tuple[list[list[_ObstacleEntry]], int]:
        """Per obstacle, for k = 1..T the row of segment k-1 and (k <= T-1) of segment k, on the
        position of x_k. Pattern: every column the position of an inner fine step can depend on
        (placeholder 1.0), or X_{b+1}'s position at a block's end."""
        inner_x, inner_u = self._inner_columns()
        out = []
        for _ in range(self.n_obs):
            entries = []
            for k in range(1, self.t_steps + 1):
                b, j = divmod(k - 1, self.nb)
                j += 1
                for t in (k - 1, k):
                    if t > self.t_steps - 1:
                        continue
                    if j == self.nb:
                        cc = self.xcol(b + 1) + np.arange(3)
                    else:
                        cc = np.concatenate([self.xcol(b) + inner_x, NU * b + inner_u])
                    coo.rows.extend([r] * len(cc))
                    coo.cols.extend(cc.tolist())
                    coo.vals.extend([1.0] * len(cc))
                    entries.append(_ObstacleEntry(r, t, k, j, cc))
                    r += 1
            out.append(entries)
        return out, r

    def _row_keys(self, n_state_rows: int, entries: list[list[_ObstacleEntry]]) -> list[RowKey]:
        keys: list[RowKey] = [("x0", i) for i in range(NX)]
        keys += [("dyn", b, i) for b in range(self.blocks) for i in range(NX)]
        keys += [("state", k, i) for k in range(1, self.t_steps + 1) for i in range(n_state_rows)]
        keys += [("input", b, i) for b in range(self.blocks) for i in range(NU)]
        keys += [("term", i) for i in range(self.r_obs - self.r_term)]
        keys += [("obs", o, e.step, e.segment) for o, obstacle in enumerate(entries) for e in obstacle]
        return keys

    def _obstacle_rows(
        self, amat: sp.csc_matrix, entries: list[list[_ObstacleEntry]]
    ) -> list[list[ObstacleRows]]:
        """Per obstacle its rows grouped by kind (inner fine step / block end), with where their
        coefficients sit in A.data."""
        lookup = {}
        for c in range(self.nvar):
            for p in range(amat.indptr[c], amat.indptr[c + 1]):
                lookup[(int(amat.indices[p]), c)] = p
        inner_x, inner_u = self._inner_columns()
        maps_inner = [
            np.hstack([self.apow[j][POS][:, inner_x], self.gsum[j][POS][:, inner_u]]) for j in range(self.nb)
        ]
        out = []
        for obstacle in entries:
            groups: dict[bool, tuple[list, list, list, list, list]] = {}
            for e in obstacle:
                g = groups.setdefault(e.j == self.nb, ([], [], [], [], []))
                g[0].append(e.row)
                g[1].append(e.segment)
                g[2].append(e.step)
                g[3].append([lookup[(e.row, int(c))] for c in e.cols])
                g[4].append(np.eye(3) if e.j == self.nb else maps_inner[e.j])
            out.append([ObstacleRows(*(np.array(part) for part in g)) for g in groups.values()])
        return out

    def _cost_matrix(self, model: HoldModel) -> sp.csc_matrix:
        """Per block the fine-step stage cost on z_b = [X_b; U_b] (times 2: OSQP's 1/2 z'Pz); X_H:
        2 P_term (conventional) or nothing."""
        blk = model.block_hessian  # (16, 16) on [X_b; U_b]
        rr, cc = np.nonzero(blk)
        prow, pcol, pval = [], [], []
        for b in range(self.blocks):
            zc = np.concatenate([self.xcol(b) + np.arange(NX), NU * b + np.arange(NU)])
            prow.append(zc[rr])
            pcol.append(zc[cc])
            pval.append(blk[rr, cc])
        if self.conventional:
            c_t = self.xcol(self.blocks)
            pt = 2.0 * model.p_terminal
            tr, tc = np.nonzero(pt)
            prow.append(c_t + tr)
            pcol.append(c_t + tc)
            pval.append(pt[tr, tc])
        return sp.csc_matrix(
            (np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))), shape=(self.nvar, self.nvar)
        )

    def _fixed_bounds(self, limits: TightenedConstraints) -> tuple[np.ndarray, np.ndarray]:
        """The state and input limits with their margins; obstacle rows start switched off."""
        lo = np.full(self.m, -np.inf)
        up = np.full(self.m, np.inf)
        lo[: self.n_eq] = 0.0
        up[: self.n_eq] = 0.0
        lim = limits.state_limits
        for k in range(1, self.t_steps + 1):
            rr = self.r_state + (k - 1) * len(lim)
            bound = lim - limits.state_margin(k)
            lo[rr : rr + len(lim)] = -bound
            up[rr : rr + len(lim)] = bound
        for i in range(self.blocks):
            rr = self.r_input + NU * i
            bound = limits.input_limits - limits.input_margin(i * self.nb)
            lo[rr : rr + NU] = -bound
            up[rr : rr + NU] = bound
        return lo, up

    # warm start ------------------------------------------------------------------------------
    def dual_map(self, old: HorizonQp, shift_blocks: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows of this QP and the rows of `old` that mean the same constraint shifted by
        shift_blocks blocks (cached)."""
        key = (id(old), shift_blocks)
        hit = self._dual_maps.get(key)
        if hit is None:
            new_rows, old_rows = [], []
            for i, row in enumerate(self.row_keys):
                shifted = _shifted_row(row, shift_blocks, shift_blocks * self.nb)
                j = old.row_of.get(shifted) if shifted is not None else None
                if j is not None:
                    new_rows.append(i)
                    old_rows.append(j)
            hit = self._dual_maps[key] = (np.array(new_rows, int), np.array(old_rows, int))
        return hit

    # per update ------------------------------------------------------------------------------
    def set_max_iter(self, max_iter: int) -> None:
        if max_iter != self.max_iter:
            self.qp.set_max_iter(max_iter)
            self.max_iter = max_iter

    def _linear_cost(self, refs: np.ndarray) -> np.ndarray:
        """q from the stage references (and the terminal cost on the error, conventional)."""
        t_steps, nb, blocks = self.t_steps, self.nb, self.blocks
        zq = np.einsum("jcn,bjn->bc", self.block_q, refs[:t_steps].reshape(blocks, nb, NX))
        q = np.empty(self.nvar)
        q[: self.nu] = zq[:, NX:].ravel()
        q[self.nu : self.nu + NX * blocks] = zq[:, :NX].ravel()
        q[self.nu + NX * blocks :] = 0.0
        if self.terminal_box is None:  # conventional: terminal cost on the error
            q[self.xcol(blocks) :] = -2.0 * self.p_terminal @ refs[-1]
        return q

    def _bounds(self, x0: np.ndarray, refs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fixed bounds with X_0 = x0 and the target set around the last reference."""
        lo, up = self.l0.copy(), self.u0.copy()
        lo[:NX] = x0
        up[:NX] = x0
        if self.terminal_box is not None:
            r = self.r_term
            tgt = refs[-1, TERMINAL_INDEX]
            lo[r : r + len(tgt)] = tgt - self.terminal_box
            up[r : r + len(tgt)] = tgt + self.terminal_box
        return lo, up

    def _obstacle_coefficients(self, obstacles: list, lo: np.ndarray) -> np.ndarray | None:
        """A.data with this update's obstacle faces; their lower bounds written into lo."""
        if not self.n_obs:
            return None
        ax = self.ax.copy()
        for groups, (g, h, marg) in zip(self.obs, obstacles, strict=True):
            for part in groups:
                gt, ht = g[part.segments], h[part.segments]
                on = np.isfinite(ht)
                gt = np.where(on[:, None], gt, 0.0)
                ax[part.data_index] = np.einsum("ed,edw->ew", gt, part.maps)
                lo[part.rows] = np.where(on, ht + np.sum(np.abs(gt) * marg[part.steps], axis=1), -np.inf)
        return ax

    def solve(
        self,
        x0: np.ndarray,
        refs: np.ndarray,
        obstacles: list,
        warm: tuple[np.ndarray, np.ndarray | None] | None,
    ) -> HorizonSolution:
        """refs (T+1, 12) reference states; obstacles: list of (G (T,3), h (T,), margins (T+1,3));
        warm: the primal and (when known) dual warm start."""
        q = self._linear_cost(refs)
        lo, up = self._bounds(x0, refs)
        ax = self._obstacle_coefficients(obstacles, lo)
        self.qp.update(q=q, l=lo, u=up, Ax=ax)
        if warm is not None:
            x_warm, y_warm = warm
            if y_warm is None:
                y_warm = np.zeros(self.m)
            self.qp.warm_start(x_warm, y_warm)
        res = self.qp.solve()
        z = res.x
        if not res.ok or res.status != "solved" or z is None:
            return HorizonSolution(None, None, res.solve_ms, res.status, res.iterations)
        self.last_y = res.y if res.y is not None and len(res.y) == self.m else None
        xs, u = self.trajectory(z, x0)
        self.last_x = z
        return HorizonSolution(xs, u, res.solve_ms, res.status, res.iterations)

    def trajectory(self, z: np.ndarray, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fine states (T+1, 12) and held inputs (H, 4) of a solution z."""
        nb, u, xb = self.nb, z[: self.nu].reshape(self.blocks, NU), z[self.nu :].reshape(self.blocks + 1, NX)
        fine = np.einsum("jmn,bn->bjm", self.apow[:nb], xb[:-1]) + np.einsum("jmn,bn->bjm", self.gsum[:nb], u)
        xs = np.vstack([fine.reshape(self.t_steps, NX), xb[-1:]])
        xs[0] = x0
        return xs, u


def _shifted_row(row: RowKey, blocks: int, steps: int) -> RowKey | None:
    """The key of the same constraint `blocks` blocks (`steps` fine steps) later; None for X_0."""
    kind = row[0]
    if kind in ("dyn", "input"):
        return (kind, row[1] + blocks, row[2])
    if kind == "state":
        return (kind, row[1] + steps, row[2])
    if kind == "obs":
        return (kind, row[1], row[2] + steps, row[3] + steps)
    if kind == "term":
        return row
    return None
