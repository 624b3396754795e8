"""Bounded nonlinear least squares for a handful of parameters: a trust-region Gauss-Newton
(Levenberg-Marquardt) method in scaled parameters, built for the brush fit.

scipy.optimize.least_squares solves the same problem, but its per-iteration bookkeeping (an SVD
per step and many small array calls; general for any size) cost about 1 ms per iteration here,
more than the brush model itself; the fit has 2 or 3 parameters, so the step is the exact
solution of a 3 x 3 trust-region problem from one eigen-decomposition.

Method: at x, with residuals r and Jacobian J in scaled parameters z = x / x_scale, the step p
minimises the Gauss-Newton model |r + J p|^2 / 2 within |p| <= radius (Levenberg-Marquardt:
p = -(J^T J + lambda I)^-1 J^T r, lambda >= 0 the smallest that keeps p in the region). A
parameter on a bound whose gradient pushes it outwards is held there; the step is clipped to the
bounds. A step is taken if the cost falls by a fair share of what the model predicted; the radius
shrinks after a poor prediction and grows after a good one that reached the region's edge.
It stops when a taken step lowers the cost by less than ``ftol`` of it, or moves the parameters
by less than ``xtol`` (relative, scaled), or when no step within a vanishing radius lowers it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .stepwise import Steps, run_to_end


@dataclass
class Solution:
    x: np.ndarray          # the parameters at the minimum found
    fun: np.ndarray        # residuals there
    jac: np.ndarray        # Jacobian there (unscaled)
    cost: float            # sum(fun^2) / 2
    nfev: int              # residual evaluations
    converged: bool        # a tolerance was met (not the evaluation budget)


def region_step(gradient: list, hessian, radius: float) -> list:
    """argmin_p g.p + p.H.p / 2 subject to |p| <= radius, H symmetric positive semi-definite.

    In H's eigenbasis the Levenberg-Marquardt step is p_i = -a_i / (e_i + lambda); |p| falls with
    lambda, and lambda solves |p(lambda)| = radius (Newton on 1/|p| - 1/radius, which is nearly
    linear in lambda) unless the Gauss-Newton step (lambda = 0) is already inside. Two or three
    parameters: the scalar work is plain Python, cheaper than array calls of that size."""
    e, vectors = np.linalg.eigh(hessian)
    a = (vectors.T @ np.asarray(gradient)).tolist()
    e = [max(v, 0.0) for v in e.tolist()]    # rounding can leave a tiny negative eigenvalue
    lam = 0.0
    if not (e[0] > 0.0 and math.sqrt(sum((ai / ei) ** 2 for ai, ei in zip(a, e))) <= radius):
        # |p(lambda)| <= |a| / lambda: lambda = |a| / radius is inside the region, a start from above
        lam_low, lam = 0.0, math.sqrt(sum(ai * ai for ai in a)) / radius
        for _ in range(50):
            q = [ai / (ei + lam) for ai, ei in zip(a, e)]
            norm = math.sqrt(sum(qi * qi for qi in q))
            if abs(norm - radius) <= 1e-3 * radius:
                break
            if norm > radius:
                lam_low = lam                    # lambda* is above
            # Newton on phi = 1/radius - 1/|p|, with d|p|/dlambda = -sum(q^2 / (e + lambda)) / |p|
            d_norm = -sum(qi * qi / (ei + lam) for qi, ei in zip(q, e)) / norm
            lam_next = lam - (1.0 / radius - 1.0 / norm) * norm * norm / d_norm
            lam = lam_next if lam_next > lam_low else 0.5 * (lam_low + lam)
    return (vectors @ np.array([-ai / (ei + lam) for ai, ei in zip(a, e)])).tolist()


def least_squares_bounded(fun, jac, x0, lower, upper, x_scale, max_nfev: int = 200, ftol: float = 1e-12,
                          xtol: float = 1e-10) -> Solution:
    """Minimise sum(fun(x)^2) / 2 over lower <= x <= upper from x0 (module docstring).

    ``fun(x)`` returns the residuals, ``jac(x)`` their Jacobian (arrays; x is a list of floats);
    ``x_scale`` the typical change of each parameter (the trust region is round in x / x_scale).
    Raises ValueError if the residuals are not finite at x0."""
    return run_to_end(least_squares_bounded_steps(fun, jac, x0, lower, upper, x_scale, max_nfev, ftol, xtol))


def least_squares_bounded_steps(fun, jac, x0, lower, upper, x_scale, max_nfev: int = 200, ftol: float = 1e-12,
                                xtol: float = 1e-10) -> Steps:
    """:func:`least_squares_bounded` in slices (stepwise.py): it yields after the start's
    evaluation and after each iteration (one evaluation of the residuals, and of the Jacobian
    when the step is taken), and returns the Solution."""
    scale = [float(v) for v in x_scale]
    low, high = [float(v) for v in lower], [float(v) for v in upper]
    k = len(scale)
    x = [min(max(float(v), lo), hi) for v, lo, hi in zip(x0, low, high)]
    r = fun(x)
    cost = 0.5 * float(r @ r)
    if not math.isfinite(cost):
        raise ValueError('residuals are not finite at the start')
    J = jac(x)
    nfev = 1
    radius = math.sqrt(sum((xi / si) ** 2 for xi, si in zip(x, scale))) or 1.0
    while nfev < max_nfev:
        yield
        # gradient and Gauss-Newton Hessian in the scaled parameters z = x / scale
        g = (J.T @ r).tolist()
        H = (J.T @ J).tolist()
        gradient = [gi * si for gi, si in zip(g, scale)]
        hessian = [[H[i][j] * scale[i] * scale[j] for j in range(k)] for i in range(k)]
        # a parameter on a bound that the gradient pushes outwards stays there
        free = [i for i in range(k) if not ((x[i] <= low[i] and gradient[i] > 0.0)
                                            or (x[i] >= high[i] and gradient[i] < 0.0))]
        if not free or not any(gradient[i] for i in free):
            return _solution(x, r, J, cost, nfev, True)
        step = region_step([gradient[i] for i in free], [[hessian[i][j] for j in free] for i in free], radius)
        p = [0.0] * k
        for i, pi in zip(free, step):
            p[i] = pi
        x_new = [min(max(xi + pi * si, lo), hi) for xi, pi, si, lo, hi in zip(x, p, scale, low, high)]
        p = [(xn - xi) / si for xn, xi, si in zip(x_new, x, scale)]      # the step actually taken, clipped
        predicted = -sum(gi * pi for gi, pi in zip(gradient, p)) - 0.5 * sum(
            p[i] * hessian[i][j] * p[j] for i in range(k) for j in range(k))
        r_new = fun(x_new)
        nfev += 1
        cost_new = 0.5 * float(r_new @ r_new)
        if not math.isfinite(cost_new):
            cost_new = math.inf
        reduction = cost - cost_new
        ratio = reduction / predicted if predicted > 0.0 else -1.0
        length = math.sqrt(sum(pi * pi for pi in p))
        if ratio < 0.25:
            radius = 0.25 * length
        elif ratio > 0.75 and length >= 0.95 * radius:
            radius = 2.0 * radius
        size = 1.0 + math.sqrt(sum((xi / si) ** 2 for xi, si in zip(x_new, scale)))
        if ratio > 1e-4 and reduction > 0.0:
            x, r, cost = x_new, r_new, cost_new
            J = jac(x)
            if reduction <= ftol * cost or length <= xtol * size:
                return _solution(x, r, J, cost, nfev, True)
        elif radius <= 1e-15 * size:
            return _solution(x, r, J, cost, nfev, True)
    return _solution(x, r, J, cost, nfev, False)


def _solution(x, r, J, cost, nfev, converged) -> Solution:
    return Solution(np.array(x), r, J, cost, nfev, converged)
