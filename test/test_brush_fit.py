"""The brush fit's cheap parts: the vectorised start grid picks what a loop over the
residuals picks, and the trust-region least squares reaches the minimum scipy's reaches."""
import numpy as np
import pytest
from scipy.optimize import least_squares

from vehicle_dynamics_estimator.brush_fit import BrushCost, brush_force, fit_brush, grid_start
from vehicle_dynamics_estimator.trust_region import least_squares_bounded, region_step


def window(seed, mu=0.8, stiffness=25.0, lateral=False, n=300):
    """A seeded traction window: slips up to 60 % utilisation and beyond, noisy in both axes."""
    rng = np.random.default_rng(seed)
    slip_true = np.concatenate([rng.uniform(0.0, 0.004, n // 2), rng.uniform(0.004, 0.05, n - n // 2)])
    lat = rng.uniform(0.0, 0.3, n) if lateral else np.zeros(n)
    share = np.sqrt(1.0 - (lat / mu) ** 2)
    force = share * brush_force(slip_true, mu, stiffness) + rng.normal(0.0, 0.005, n)
    slip = slip_true + rng.normal(0.0, 0.0005, n)
    cost = BrushCost(slip, force, np.full(n, 0.0005 ** 2), np.full(n, 0.005 ** 2), 0.0, 0.001,
                     lat if lateral else None)
    return cost, slip, force, lat


def loop_start(cost, mu_grid, c_grid, delta):
    """The start as fit_brush picked it before: one residuals() call per grid point."""
    best, start = np.inf, None
    for mu in mu_grid:
        for c in c_grid:
            value = float(np.sum(cost.residuals((mu, c, delta)) ** 2))
            if value < best:
                best, start = value, (mu, c, delta)
    return start


@pytest.mark.parametrize('seed, lateral', [(0, False), (1, False), (2, True), (3, True), (4, False)])
def test_the_vectorised_grid_picks_the_loop_s_start(seed, lateral):
    cost, _, force, lat = window(seed, lateral=lateral)
    mu_lower = float(np.max(np.hypot(force, lat)))
    mu_grid = np.unique(np.clip(mu_lower * np.array([1.02, 1.1, 1.25, 1.5, 2.0, 3.0, 5.0]), 0.05, 2.0))
    c_grid = np.append(np.geomspace(2.0, 100.0, 12), 2.0)         # a grid value twice: a tie
    for delta in (0.0, 0.0007):
        assert grid_start(cost, mu_grid, c_grid, delta) == loop_start(cost, mu_grid, c_grid, delta)
        costs = cost.grid_costs(mu_grid, c_grid, delta)
        looped = [[float(np.sum(cost.residuals((m, c, delta)) ** 2)) for c in c_grid] for m in mu_grid]
        np.testing.assert_allclose(costs, looped, rtol=1e-12)


def test_a_window_all_on_the_plateau_ties_every_stiffness_and_takes_the_first():
    slip = np.linspace(0.05, 0.08, 40)
    cost = BrushCost(slip, np.full(40, 0.3), np.full(40, 1e-6), np.full(40, 1e-4), 0.0, 0.001)
    mu_grid, c_grid = np.array([0.31, 0.4]), np.array([50.0, 80.0, 120.0])
    costs = cost.grid_costs(mu_grid, c_grid, 0.0)
    assert np.all(costs[:, 0] == costs[:, 1]) and np.all(costs[:, 1] == costs[:, 2])
    assert grid_start(cost, mu_grid, c_grid, 0.0) == loop_start(cost, mu_grid, c_grid, 0.0) == (0.31, 50.0, 0.0)


@pytest.mark.parametrize('seed, lateral', [(0, False), (2, True), (5, False)])
def test_the_trust_region_reaches_scipy_s_minimum(seed, lateral):
    cost, *_ = window(seed, lateral=lateral)
    lower, upper = np.array([0.05, 1.0, -0.005]), np.array([2.0, 200.0, 0.005])
    x0 = (1.0, 15.0, 0.0)
    ours = least_squares_bounded(cost.residuals, cost.jacobian, x0, lower, upper, [0.1, 5.0, 0.002])
    scipy = least_squares(cost.residuals, x0, jac=cost.jacobian, bounds=(lower, upper), method='trf',
                          x_scale=[0.1, 5.0, 0.002], ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=2000)
    assert ours.converged
    np.testing.assert_allclose(ours.x, scipy.x, rtol=1e-6, atol=1e-9)
    assert ours.cost <= scipy.cost * (1 + 1e-12)
    np.testing.assert_allclose(ours.fun, cost.residuals(ours.x))
    np.testing.assert_allclose(ours.jac, cost.jacobian(ours.x))


def test_a_minimum_beyond_a_bound_is_held_on_the_bound():
    # least squares of (x0 - 3, x1 - 1): x0 is bounded at 2, x1 free
    def fun(x):
        return np.array([x[0] - 3.0, x[1] - 1.0, 0.1 * (x[0] - x[1])])

    def jac(x):
        return np.array([[1.0, 0.0], [0.0, 1.0], [0.1, -0.1]])
    ours = least_squares_bounded(fun, jac, [0.0, 0.0], [-5.0, -5.0], [2.0, 5.0], [1.0, 1.0])
    scipy = least_squares(fun, [0.0, 0.0], jac=jac, bounds=([-5.0, -5.0], [2.0, 5.0]), ftol=1e-15, xtol=1e-15,
                          gtol=1e-15)
    assert ours.x[0] == 2.0
    assert ours.x[1] == pytest.approx(scipy.x[1], abs=1e-7)


def test_the_region_step_is_gauss_newton_inside_and_on_the_edge_outside():
    hessian = np.array([[4.0, 1.0], [1.0, 2.0]])
    gradient = [1.0, -2.0]
    newton = -np.linalg.solve(hessian, gradient)
    np.testing.assert_allclose(region_step(gradient, hessian, 10.0), newton, rtol=1e-12)
    for radius in (0.5, 0.1, 1e-4):
        p = np.array(region_step(gradient, hessian, radius))
        assert np.linalg.norm(p) == pytest.approx(radius, rel=2e-3)
        # on the edge, the step is (H + lambda I)^-1 (-g) for some lambda >= 0: parallel to it
        lam = -(p @ (hessian @ p + gradient)) / (p @ p)
        assert lam >= 0.0
        np.testing.assert_allclose(p, -np.linalg.solve(hessian + lam * np.eye(2), gradient), rtol=1e-9, atol=1e-15)


def test_an_ill_posed_window_still_fails_cleanly():
    slip = np.linspace(0.0, 0.05, 50)
    fit = fit_brush(slip, np.full(50, np.nan), np.full(50, 0.002), 0.004, 0.0, 0.001, 2.0, 0.1)
    assert fit.reason == 'failed' and not fit.identifiable
    with pytest.raises(ValueError):
        least_squares_bounded(lambda x: np.array([np.nan]), lambda x: np.ones((1, 1)), [0.0], [-1.0], [1.0], [1.0])


def test_the_held_jacobian_is_the_full_one_without_mu():
    cost, *_ = window(2, lateral=True)
    theta = (0.9, 20.0, 0.0004)
    np.testing.assert_array_equal(cost.jacobian(theta, mu_held=True), cost.jacobian(theta)[:, 1:])
