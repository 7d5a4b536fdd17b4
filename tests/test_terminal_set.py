"""The terminal set (4.9) of Zhao 2012 ch. 4 (gcs.planners.terminal_set) as mmpc builds it.

Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.4 (the maximal positively invariant set of the
terminal law) and §3.7 condition 3 (the terminal set is positively invariant under the local
controller). Checked on the mmpc roles of Case 3 (|w| <= 1 m on the command, the robust set).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.planners.mmpc.config import MmpcConfig
from gcs.planners.mmpc.model import PredictionModel, build_roles, disturbance_bound, disturbance_input
from gcs.planners.terminal_set import TerminalSet, maximal_invariant_set

CASE3 = MmpcConfig(type="mmpc", disturbance_m=1.0, disturbance_channel="command")


def _roles(config=CASE3):
    model = PredictionModel(config)
    roles, _rho = build_roles(model, disturbance_bound(config))
    return model, roles


def _sample_inside(o_set: TerminalSet, rng, count: int) -> np.ndarray:
    """Points of the set: uniform in its bounding box, kept when inside (boundary points too:
    each point pushed to the boundary along a random ray)."""
    n = o_set.h.shape[1]
    hi = np.array([o_set.support(np.eye(n)[k]) for k in range(n)])
    lo = np.array([-o_set.support(-np.eye(n)[k]) for k in range(n)])
    pts = rng.uniform(lo, hi, size=(20 * count, n))
    pts = pts[np.all(pts @ o_set.h.T <= o_set.b, axis=1)][:count]
    dirs = rng.normal(size=pts.shape)
    # the largest s with h (p + s d) <= b: the boundary along d
    hd = dirs @ o_set.h.T
    slack = o_set.b - pts @ o_set.h.T
    s = np.min(np.where(hd > 1e-12, slack / np.where(hd > 1e-12, hd, 1.0), np.inf), axis=1)
    return np.vstack([pts, pts + s[:, None] * dirs])


def _successors(model, role, config, e: np.ndarray) -> np.ndarray:
    """A_K e + L_N D w for every vertex w of the disturbance box (what the set must absorb)."""
    acl = model.a + model.b @ role.k
    g = np.linalg.matrix_power(acl, config.horizon_steps) @ disturbance_input(model)
    w = disturbance_bound(config)
    vertices = np.array(list(itertools.product(*[(-x, x) for x in w])))
    return (e @ acl.T)[:, None, :] + (vertices @ g.T)[None, :, :]


@pytest.mark.parametrize("role_key", [0, 1, 2])
def test_terminal_set_is_robustly_invariant_under_the_terminal_law(role_key):
    model, roles = _roles()
    role = roles[role_key]
    o_set = role.terminal_set
    e = _sample_inside(o_set, np.random.default_rng(role_key), 400)
    nxt = _successors(model, role, CASE3, e).reshape(-1, e.shape[1])
    assert np.all(nxt @ o_set.h.T <= o_set.b + 1e-9)  # every successor stays in the set
    # and inside the set the terminal law keeps the tightened speed box (no constraint active)
    d = CASE3.dims
    assert np.max(np.abs(e[:, d:])) <= CASE3.max_speed_mps - role.margin_v[-1] + 1e-9


def test_the_speed_box_alone_is_not_invariant_so_the_invariance_test_can_fail():
    """The guard of the test above: the first iterate (the tightened speed box with no closed-loop
    rows) lets the terminal law's next state leave it, so the recursion is what makes (4.9)."""
    model, roles = _roles()
    role = roles[0]
    d = CASE3.dims
    vel = np.hstack([np.zeros((d, d)), np.eye(d)])
    box = TerminalSet(np.vstack([vel, -vel]), np.full(2 * d, CASE3.max_speed_mps - role.margin_v[-1]), 0)
    bounded = TerminalSet(
        np.vstack([box.h, np.eye(2 * d), -np.eye(2 * d)]), np.r_[box.b, np.full(4 * d, 20.0)], 0
    )
    e = _sample_inside(bounded, np.random.default_rng(0), 400)
    nxt = _successors(model, role, CASE3, e).reshape(-1, e.shape[1])
    assert np.any(nxt @ box.h.T > box.b + 1e-6)
    assert role.terminal_set.steps >= 1 and len(role.terminal_set.b) > len(box.b)


def test_terminal_set_shape_what_it_constrains():
    """Measured: the set bounds the position error (|p - p_e| <= ~6.4 m for Case 3's leader), and
    its projection on the velocity is the whole tightened speed box: an equilibrium free to move
    (the plan's own end point) makes (4.9) no tighter than the speed box at x_N (see the method
    note, 'Terminal set')."""
    _model, roles = _roles()
    o_set, d = roles[0].terminal_set, CASE3.dims
    p_extent = o_set.support(np.eye(2 * d)[0])
    assert 3.0 < p_extent < 10.0
    v_extent = o_set.support(np.eye(2 * d)[d])
    assert v_extent == pytest.approx(CASE3.max_speed_mps - roles[0].margin_v[-1], abs=1e-6)
    assert o_set.contains(np.zeros(2 * d))


def test_a_disturbance_larger_than_the_constraints_is_a_clear_error():
    a = np.array([[0.5]])
    with pytest.raises(ValueError, match="empty"):
        maximal_invariant_set(a, np.array([[1.0], [-1.0]]), np.array([1.0, 1.0]), np.array([[1.0]]), [0.8])
    with pytest.raises(ValueError, match="stable"):
        maximal_invariant_set(np.array([[1.1]]), np.array([[1.0], [-1.0]]), np.array([1.0, 1.0]), max_steps=5)
