"""Periodic LQ (Zhao 2012 App. B) and constraint tightening (Richards & How, Zhao (5.11)-(5.12))."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from gcs.planners.tightening import tightening_margins


def _reach_support_mc(rows, a_cl, d, w_bound, t, rng, samples=4000):
    """Largest h'e over sampled disturbance sequences (vertices of the box) after t steps."""
    n = a_cl.shape[0]
    best = np.full(rows.shape[0], -np.inf)
    for _ in range(samples):
        e = np.zeros(n)
        for _j in range(t):
            w = w_bound * rng.choice([-1.0, 1.0], size=w_bound.shape)
            e = a_cl @ e + d @ w
        best = np.maximum(best, rows @ e)
    return best


def test_tightening_margins_bound_the_reach_set_and_are_tight():
    rng = np.random.default_rng(3)
    a_cl = np.array([[0.9, 0.2], [-0.1, 0.7]])
    d = np.eye(2)
    w = np.array([0.1, 0.05])
    rows = np.array([[1.0, 0.0], [0.0, -1.0], [1.0, 1.0]])
    m = tightening_margins(rows, a_cl, d, w, 3)
    assert m.shape == (4, 3)
    assert np.all(m[0] == 0.0)
    # One step: the box support |h| . w exactly.
    assert np.allclose(m[1], np.abs(rows) @ w)
    # Monotone, and every sampled reach point lies within the margin; the worst vertex sequence hits it.
    assert np.all(np.diff(m, axis=0) >= 0)
    for t in (2, 3):
        mc = _reach_support_mc(rows, a_cl, d, w, t, rng, samples=3000)
        assert np.all(mc <= m[t] + 1e-12)
        assert np.all(mc >= m[t] - 1e-9)  # 2^(2t) vertex sequences, 3000 draws cover them all


def test_tightening_rejects_bad_input():
    with pytest.raises(ValueError):
        tightening_margins(np.eye(2), np.eye(3), np.eye(3), np.ones(3), 2)
    with pytest.raises(ValueError):
        tightening_margins(np.eye(2), np.eye(2), np.eye(2), np.array([0.1, -1.0]), 2)
    with pytest.raises(ValueError):
        tightening_margins(np.eye(2), np.eye(2), np.eye(2), np.array([0.1, np.nan]), 2)


# ---------------------------------------------------------------------------------------------
# Periodic LQ, Zhao App. B: claims 6 and 7 of the spec.

from gcs.planners.periodic_lq import (  # noqa: E402
    dlqr,
    fleet_cost,
    fleet_model,
    fleet_periodic_lq,
    monodromy,
    perturbed_fleet_a,
    robust_spectral_radius,
    spectral_radius,
    vehicle_lq,
)
from gcs.planners.quad_model import position_command_model  # noqa: E402

SLOT_S, SAMPLE_S = 0.1, 0.3
LEADERS, EDGES = (0,), ((1, 0), (2, 1), (2, 0))  # W1 -> L, W2 -> W1 and L (two closest neighbours)


@pytest.mark.parametrize("schedule", [(0, 1, 2), (0, 1, 0, 2)])
def test_periodic_lq_stabilises_the_multiplexed_fleet(schedule):
    a, b = position_command_model(SLOT_S, dims=2)
    model = fleet_model(a, b, 3)
    lq = fleet_periodic_lq(model, schedule, LEADERS, EDGES)
    assert len(lq.k) == len(schedule) and lq.k[0].shape == (2, model.a.shape[0])
    # Periodic fixed point: one backward (B-2) step from P_1 with phase 0's channel reproduces P_0.
    b0 = model.b[schedule[0]]
    p1 = lq.p[1 % len(schedule)]
    q = fleet_cost(model, LEADERS, EDGES, 1.0, 1.0, 0.1)
    gain = 0.1 * np.eye(2) + b0.T @ p1 @ b0
    p0 = q + model.a.T @ p1 @ model.a - model.a.T @ p1 @ b0 @ np.linalg.solve(gain, b0.T @ p1 @ model.a)
    assert np.allclose(p0, lq.p[0], rtol=1e-8, atol=1e-8)
    assert lq.spectral_radius < 0.999
    assert spectral_radius(monodromy(model.a, list(model.b), lq)) == pytest.approx(lq.spectral_radius)
    # Remark 4 on the fleet: the same gains keep the periodic loop stable for A(1 +- 10 %).
    for s in (0.9, 1.1):
        big_a = perturbed_fleet_a(model, s * a)
        assert spectral_radius(monodromy(big_a, list(model.b), lq)) < 1.0
    # Cyclic permutation of the phases leaves the monodromy spectrum unchanged (B-5).
    shifted = fleet_periodic_lq(model, schedule[1:] + schedule[:1], LEADERS, EDGES)
    assert shifted.spectral_radius == pytest.approx(lq.spectral_radius, rel=1e-6)


def test_uncontrolled_hold_is_not_asymptotically_stable_so_the_check_can_fail():
    # Zero gains: the held commands are pure integrators, rho = 1 (the check is not vacuous).
    a, b = position_command_model(SLOT_S, dims=2)
    model = fleet_model(a, b, 3)
    lq = fleet_periodic_lq(model, (0, 1, 2), LEADERS, EDGES)
    zero = type(lq)(lq.schedule, lq.p, tuple(np.zeros_like(k) for k in lq.k), lq.monodromy, 0.0, 0)
    assert spectral_radius(monodromy(model.a, list(model.b), zero)) >= 1.0 - 1e-9


def test_vehicle_terminal_law_is_robust_to_ten_percent():
    a, b = position_command_model(SAMPLE_S, dims=3)
    p, k = vehicle_lq(a, b, np.eye(6), 0.1 * np.eye(3))
    assert np.all(np.linalg.eigvalsh(p) > 0)
    # The 1-periodic recursion is the plain discrete LQR: same P as SciPy's DARE solver.
    np.testing.assert_allclose(p, solve_discrete_are(a, b, np.eye(6), 0.1 * np.eye(3)), rtol=1e-8, atol=1e-8)
    k_dare, p_dare = dlqr(a, b, np.eye(6), 0.1 * np.eye(3))  # the law hold_mpc and central_mpc use
    np.testing.assert_allclose(p_dare, p, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(k_dare, k, rtol=1e-6, atol=1e-8)
    assert spectral_radius(a + b @ k) < 0.8
    assert robust_spectral_radius(a, b, k, 0.1) < 0.85
    # An unstable open loop with a bad gain fails the check.
    assert robust_spectral_radius(np.array([[1.2]]), np.array([[1.0]]), np.array([[0.0]]), 0.1) > 1.0


@pytest.mark.parametrize("schedule", [(0, 1, 2), (0, 1, 0, 2)])
def test_terminal_cost_decreases_by_the_stage_cost(schedule):
    """Zhao §4.4.1 condition (4): F(x_{k+1}) - F(x_k) = -(x'Qx + u'Ru) under the periodic LQ law."""
    a, b = position_command_model(SLOT_S, dims=2)
    model = fleet_model(a, b, 3)
    lq = fleet_periodic_lq(model, schedule, LEADERS, EDGES)
    q = fleet_cost(model, LEADERS, EDGES, 1.0, 1.0, 0.1)
    r = 0.1 * np.eye(2)
    rng = np.random.default_rng(7)
    z = rng.normal(size=model.a.shape[0]) * 3.0
    period = len(schedule)
    f0 = z @ lq.p[0] @ z
    for k in range(3 * period):
        j = k % period
        v = lq.k[j] @ z
        z_next = model.a @ z + model.b[schedule[j]] @ v
        f, f_next = z @ lq.p[j] @ z, z_next @ lq.p[(j + 1) % period] @ z_next
        stage = z @ q @ z + v @ r @ v
        assert f_next - f == pytest.approx(-stage, rel=1e-7, abs=1e-9)
        assert stage > 0
        z = z_next
    assert z @ lq.p[0] @ z < 0.5 * f0
