"""VP-STO against hand-computed durations and the limits it must respect."""
import numpy as np
import pytest

from maniskill_tooluse.planning.vpsto import VPSTO, spline_basis


def run(n_via, iterations=300, seed=0):
    v = VPSTO([0.0], [1.0], v_max=0.5, a_max=1e6, n_via=n_via, n_eval=401, pop_size=30, sigma0=0.5, seed=seed)
    best, _ = v.optimize(lambda t: t.T, iterations)
    return best


def test_single_cubic_rest_to_rest_takes_three_seconds():
    # q(s) = 3 s² - 2 s³ peaks at q'(1/2) = 1.5, so T = 1.5 / v_max = 3.0
    assert run(1).T[0] == pytest.approx(3.0, rel=1e-3)


def test_one_interior_via_point_cannot_beat_the_cubic():
    # With two segments the symmetric optimum is again the single cubic (knot slope 1.5).
    assert run(2).T[0] == pytest.approx(3.0, rel=2e-3)


def test_five_via_points_reach_2_31():
    # The paper's 5 via-points: ≈ 2.31 s (the bang-bang bound is 2.0 s).
    for seed in (0, 1):
        assert run(5, seed=seed).T[0] == pytest.approx(2.31, abs=0.01)


def test_limits_hold_at_every_point_and_duration_is_tight():
    rng = np.random.default_rng(0)
    v = VPSTO(rng.normal(size=3), rng.normal(size=3), qd0=[0.2, -0.1, 0.0], qdT=[0.0, 0.3, -0.2],
              v_max=[0.8, 1.0, 0.6], a_max=[2.0, 1.5, 3.0], n_via=5, n_eval=200, pop_size=20, sigma0=1.0)
    traj = v.ask()
    assert (np.abs(traj.qd) <= v.v_max + 1e-9).all()
    assert (np.abs(traj.qdd) <= v.a_max + 1e-9).all()
    # Each duration is the smallest feasible one: some limit is active (within 0.1 %).
    ratio = np.maximum((np.abs(traj.qd) / v.v_max).max(axis=(1, 2)), (np.abs(traj.qdd) / v.a_max).max(axis=(1, 2)))
    assert np.all(ratio > 0.999)
    # Boundary conditions.
    np.testing.assert_allclose(traj.q[:, 0], np.broadcast_to(v.q0, traj.q[:, 0].shape), atol=1e-12)
    np.testing.assert_allclose(traj.q[:, -1], np.broadcast_to(v.qT, traj.q[:, -1].shape), atol=1e-12)
    np.testing.assert_allclose(traj.qd[:, 0], np.broadcast_to(v.qd0, traj.qd[:, 0].shape), atol=1e-9)
    np.testing.assert_allclose(traj.qd[:, -1], np.broadcast_to(v.qdT, traj.qd[:, -1].shape), atol=1e-9)


def test_spline_is_c2_and_interpolates_the_knots():
    n = 5
    rng = np.random.default_rng(1)
    w = rng.normal(size=n + 3)
    knots = np.arange(n + 1) / n
    P, _, _ = spline_basis(n, knots)
    np.testing.assert_allclose(P @ w, w[: n + 1], atol=1e-12)
    eps = 1e-12  # evaluate each knot from both neighbouring segments
    for k in knots[1:-1]:
        _, d1, a1 = spline_basis(n, np.array([k - eps]))
        _, d2, a2 = spline_basis(n, np.array([k + eps]))
        assert (d1 @ w)[0] == pytest.approx((d2 @ w)[0], abs=1e-6)
        assert (a1 @ w)[0] == pytest.approx((a2 @ w)[0], abs=1e-6)


def test_minimum_acceleration_mean_is_the_cubic_for_rest_to_rest():
    # The minimizer of ∫ q''² with q(0) = 0, q(1) = 1, q'(0) = q'(1) = 0 is q = 3 s² - 2 s³.
    v = VPSTO([0.0], [1.0], v_max=1.0, a_max=1.0, n_via=5, n_eval=301)
    s = np.arange(1, 5) / 5
    np.testing.assert_allclose(v.mu[:, 0], 3 * s**2 - 2 * s**3, atol=1e-6)


def test_free_end_point_is_optimized_toward_a_goal_cost():
    target = np.array([0.7, -0.2])
    v = VPSTO([0.0, 0.0], [0.3, 0.3], v_max=1.0, a_max=2.0, n_via=3, free_end=True, n_eval=60, pop_size=24,
              sigma0=0.5, seed=0)
    best, hist = v.optimize(lambda t: np.linalg.norm(t.q[:, -1] - target, axis=1) + 0.01 * t.T, 80)
    np.testing.assert_allclose(best.q[0, -1], target, atol=0.01)
    np.testing.assert_allclose(best.q[0, 0], [0.0, 0.0], atol=1e-12)  # the start stays fixed
    assert hist[-1] <= hist[0]
