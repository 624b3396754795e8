"""Friction potential from a window of traction samples: brush model with parabolic pressure.

F/F_z = mu (1 - (1 - x)^3), x = C |kappa - delta| / (3 mu), and F/F_z = mu for x >= 1
(sign of kappa - delta). mu, C and the slip offset delta are fitted jointly by bounded least
squares (:mod:`.trust_region`); mu's variance comes from the curvature (Gauss-Newton J^T J) of the
fit, inflated for correlated residuals. A fit that is not identifiable says so: the caller then
reports only the utilised friction as a lower bound.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .combined_slip import longitudinal_share
from .stepwise import Steps, run_to_end
from .trust_region import least_squares_bounded_steps

FIT_REJECTIONS = ('failed', 'no_force_span', 'mu_at_bound', 'variance', 'stiffness_undetermined', 'saturated_plateau',
                  'misfit', 'profile_low', 'profile_high', 'lateral_model')
# a window whose lateral share reaches this fraction of mu is also fitted without the friction
# circle (a share of 0.1 moves the longitudinal capacity by 0.5 %)
LATERAL_MODEL_SHARE = 0.1


class BrushCurve:
    """The brush curve over a window's slips at one (mu, C, delta), with the pieces its force, slope
    and their derivatives share (s = kappa - delta, |s|, x = C |s| / (3 mu) held at 1 on the plateau).
    mu and C may be arrays that broadcast against the slips (e.g. (k, 1, 1) and (1, m, 1)): then
    it is k x m curves at once.

    No branch for the plateau: there 1 - x is 0, which makes the slope and every derivative but
    d F / d mu (= sign s) vanish by itself."""

    def __init__(self, slip, mu, stiffness, offset=0.0):
        self.slip = np.asarray(slip, dtype=float) - offset             # s
        self.mu, self.stiffness = mu, stiffness
        self.sign = np.sign(self.slip)
        self.x = np.minimum((self.sign * self.slip) * (stiffness / (3.0 * mu)), 1.0)
        self.one_minus = 1.0 - self.x
        self.one_minus_sq = self.one_minus * self.one_minus

    def force(self):
        """Normalised force F / F_z."""
        return (self.sign * self.mu) * (1.0 - self.one_minus_sq * self.one_minus)

    def slope(self):
        """d F / d kappa (zero on the plateau)."""
        return self.stiffness * self.one_minus_sq

    def force_derivatives(self, force, slope):
        """d F / d mu, d F / d C, d F / d delta, given this curve's force() and slope():
        F = sign mu (1 - (1 - x)^3) gives (F - F' s) / mu, (1 - x)^2 s and -F'."""
        return (force - slope * self.slip) / self.mu, self.one_minus_sq * self.slip, -slope

    def slope_derivatives(self):
        """d F' / d mu, d F' / d C, d F' / d delta of the slope F' = C (1 - x)^2 (zero on the plateau)."""
        c, mu = self.stiffness, self.mu
        om_x = self.one_minus * self.x
        return ((2.0 * c / mu) * om_x, self.one_minus_sq - 2.0 * om_x,
                (2.0 * c * c / (3.0 * mu)) * (self.one_minus * self.sign))


def brush_force(slip, mu, stiffness, offset=0.0):
    """Normalised force of the brush model with parabolic pressure distribution."""
    return BrushCurve(slip, mu, stiffness, offset).force()


def brush_slope(slip, mu, stiffness, offset):
    """d F / d kappa of the brush model (zero on the plateau)."""
    return BrushCurve(slip, mu, stiffness, offset).slope()


def brush_slope_jacobian(slip, mu, stiffness, offset):
    """d (dF/dkappa) / d (mu, C, delta), columns in that order (zero on the plateau)."""
    return np.column_stack(BrushCurve(slip, mu, stiffness, offset).slope_derivatives())


def brush_jacobian(slip, mu, stiffness, offset):
    """d F / d (mu, C, delta), columns in that order."""
    curve = BrushCurve(slip, mu, stiffness, offset)
    return np.column_stack(curve.force_derivatives(curve.force(), curve.slope()))


class _Point:
    """What the residuals and the Jacobian share at one theta: the curve, the share of the
    friction circle and the weights."""

    def __init__(self, cost, mu, c, delta):
        self.curve = BrushCurve(cost.slip, mu, c, delta)
        self.share, self.d_share = cost._share(mu)
        self.force = self.curve.force()
        self.slope = self.curve.slope()
        self.share_slope = self.share * self.slope
        self.weights = 1.0 / np.sqrt(cost.force_var + self.share_slope * self.share_slope * cost.slip_var)
        self.misfit = self.share * self.force - cost.force       # model minus data, unweighted


class BrushCost:
    """Residuals of one window, each divided by its effective standard deviation
    sqrt(sigma_F^2 + (dF/dkappa sigma_kappa)^2), plus the slip offset's prior; and their exact
    Jacobian, weights included (they depend on theta through the slope): the fit then stops
    at the minimum of this cost, not at the fixed point of a reweighting that holds them constant.

    Combined slip: a sample whose front tyres carry the lateral share f_y (``lateral``; 0 or None:
    straight) keeps the share s(mu) = sqrt(1 - (f_y / mu)^2) of the curve, F = s brush(kappa)
    (:mod:`.combined_slip`); with f_y = 0 every figure is exactly the pure-slip one.

    The residuals and the Jacobian at one theta share one evaluation (the fit asks for both at
    each accepted step); :meth:`grid_costs` evaluates many (mu, C) at once."""

    def __init__(self, slip, force, slip_var, force_var, offset_prior, offset_prior_std, lateral=None):
        self.slip, self.force = slip, force
        self.slip_var, self.force_var = slip_var, force_var
        self.offset_prior, self.offset_prior_std = offset_prior, offset_prior_std
        self.lateral = None if lateral is None or not np.any(lateral) else np.asarray(lateral, dtype=float)
        self._last = (None, None)                 # (theta, _Point) of the latest evaluation
        self._last_share = (None, None)           # (mu, (share, d share / d mu)) of the latest mu

    def _share(self, mu):
        if self.lateral is None:
            return 1.0, 0.0
        if isinstance(mu, np.ndarray):
            return longitudinal_share(self.lateral, mu)
        if self._last_share[0] != mu:                # a profile refit holds mu: one share for all
            self._last_share = (mu, longitudinal_share(self.lateral, mu))
        return self._last_share[1]

    def _point(self, theta) -> _Point:
        key = tuple(float(v) for v in theta)
        if self._last[0] != key:
            self._last = (key, _Point(self, *key))
        return self._last[1]

    def _prior_residual(self, delta):
        return (delta - self.offset_prior) / self.offset_prior_std

    def weights(self, theta):
        return self._point(theta).weights

    def residuals(self, theta):
        point = self._point(theta)
        r = np.empty(self.slip.size + 1)
        np.multiply(point.misfit, point.weights, out=r[:-1])
        r[-1] = self._prior_residual(theta[2])
        return r

    def jacobian(self, theta, mu_held: bool = False):
        """d residuals / d (mu, C, delta), or d / d (C, delta) with ``mu_held`` (a profile refit):
        r = (M - F) w with the model M = share g and the weight w = (sigma_F^2 + S^2 sigma_k^2)^-1/2
        of the slope S = share g', so dr = w dM + (M - F) dw = w dM + b dS, b = -(M - F) w^3 S sigma_k^2."""
        point = self._point(theta)
        curve, w, share = point.curve, point.weights, point.share
        b = point.misfit * (-(w * w * w) * point.share_slope * self.slip_var)
        w_share, b_share = (w * share, b * share) if self.lateral is not None else (w, b)
        first = 1 if mu_held else 0
        d_model = curve.force_derivatives(point.force, point.slope)[first:]
        d_slope = curve.slope_derivatives()[first:]
        J = np.empty((3 - first, self.slip.size + 1))     # one row per parameter, transposed on return
        for row, dm, ds in zip(J, d_model, d_slope):
            np.add(w_share * dm, b_share * ds, out=row[:-1])
        if self.lateral is not None and not mu_held:   # the share depends on mu: d(s g)/dmu = s dg/dmu + g ds/dmu
            J[0, :-1] += point.d_share * (w * point.force + b * point.slope)
        J[:-1, -1] = 0.0                                   # the offset prior's residual
        J[-1, -1] = 1.0 / self.offset_prior_std
        return J.T

    def grid_costs(self, mu, c, delta):
        """sum(residuals^2) at every (mu[i], c[j], delta), shape (len(mu), len(c)), a pass per mu.

        The figures of residuals() to rounding (a few 1e-16 relative), without the square root of
        the weights. Equal points (a grid value twice, a window all on the plateau) stay equal."""
        c = np.asarray(c, dtype=float)[:, None]
        return np.array([self._grid_row(float(m), c, delta) for m in mu])

    def _grid_row(self, mu: float, c, delta):
        curve = BrushCurve(self.slip, mu, c, delta)                     # (C, sample)
        share, _ = self._share(mu)
        misfit = share * curve.force() - self.force
        slope = share * curve.slope()
        variance = self.force_var + slope * slope * self.slip_var
        return np.sum(misfit * misfit / variance, axis=-1) + self._prior_residual(delta) ** 2


@dataclass
class BrushFit:
    mu: float
    stiffness: float
    offset: float
    mu_variance: float
    stiffness_variance: float
    samples: int
    identifiable: bool
    reason: str          # why it is not identifiable ('' when it is)
    residual_scale: float = 1.0          # variance inflation from the residuals (>= 1)
    profile_rise_low: float = float('nan')   # cost rise with mu held lower by the step [sigma^2]
    profile_rise_high: float = float('nan')  # cost rise with mu held higher by the step [sigma^2]
    lateral_model_variance: float = 0.0      # (mu - mu without the friction circle)^2, in mu_variance


def fit_brush(slip, force, slip_noise, force_noise, offset_prior: float, offset_prior_std: float,
              mu_upper: float, mu_relative_std_max: float, **options) -> BrushFit:
    """:func:`fit_brush_steps` run at once: the BrushFit of one window."""
    return run_to_end(fit_brush_steps(slip, force, slip_noise, force_noise, offset_prior, offset_prior_std,
                                      mu_upper, mu_relative_std_max, **options))


def fit_brush_steps(slip, force, slip_noise, force_noise, offset_prior: float, offset_prior_std: float,
                    mu_upper: float, mu_relative_std_max: float, stiffness_guess: float = 20.0,
                    stiffness_relative_std_max: float = 0.3, saturated_fraction_max: float = 0.1,
                    force_span: float = 0.5, residual_scale_max: float = 1.5, lateral=None) -> Steps:
    """Fit (mu, C, delta) to one window; decide identifiability from mu's variance. A computation
    in slices (stepwise.py): it yields after each row of the start grid and after each evaluation
    of the trust-region fit and of the two profile refits, and returns the BrushFit.

    Both coordinates are noisy: the slip carries the wheel-speed noise (``slip_noise`` per sample,
    large at low speed), the force the torque noise and model error (``force_noise``, per sample
    or one value). Plain least squares in F would flatten the curve (errors-in-variables attenuation: a lower C, hence a higher mu, the
    dangerous direction), so each residual is divided by its effective standard deviation
    sqrt(sigma_F^2 + (dF/dkappa sigma_kappa)^2).

    The slip offset has a Gaussian prior (from the rolling-radius identification); mu and C have
    none, so a high slip stiffness can never raise mu by itself. mu at its upper bound, or a
    standard deviation over ``mu_relative_std_max`` of mu (relative: an absolute variance would be
    +-6 % on dry and +-70 % on ice), means the data bound mu only from below. So does a fit
    that leaves C undetermined or puts many samples on the plateau: one cluster of samples at
    constant torque is matched exactly by 'mu = that force' (x >= 1), whose local curvature
    looks sharp but whose shape was never observed.

    ``lateral`` (per sample, optional): the front axle's lateral share f_y of a sample in a curve;
    the model is then the friction circle's F = sqrt(1 - (f_y / mu)^2) brush(kappa), and mu is at
    least the peak resultant utilisation sqrt(F^2 + f_y^2) (:mod:`.combined_slip`).

    How a tyre shares its friction between the lateral and the longitudinal force is not known:
    a circle takes the most from the longitudinal force, a tyre whose limits are independent
    none. Where the lateral share reaches ``LATERAL_MODEL_SHARE`` of mu, the window is also fitted
    without the circle; unless the data reject that fit (a misfit), the square of the difference
    of the two mu is added to mu's variance (``lateral_model_variance``): the spread of mu over the
    models the data cannot tell apart. A
    window the two models read far apart (traction control holding one slip while the lateral
    share changes: the circle then explains a constant force by a higher mu) is not identifiable
    ('lateral_model') when that spread takes mu's standard deviation over ``mu_relative_std_max``.
    """
    slip = np.asarray(slip, dtype=float)
    force = np.asarray(force, dtype=float)
    slip_var = np.asarray(slip_noise, dtype=float) ** 2
    force_var = np.asarray(force_noise, dtype=float) ** 2
    n = slip.size
    nan = float('nan')
    if n < 4 or not (np.all(np.isfinite(slip)) and np.all(np.isfinite(force)) and np.all(np.isfinite(slip_var))
                     and np.all(np.isfinite(force_var)) and np.all(force_var > 0)):
        # an ill-posed window is a counted invalid fit, never an exception or a NaN downstream
        return BrushFit(nan, nan, nan, float('inf'), float('inf'), n, False, 'failed')
    if lateral is not None:
        lateral = np.abs(np.asarray(lateral, dtype=float))
        if lateral.shape != slip.shape or not np.all(np.isfinite(lateral)):
            return BrushFit(nan, nan, nan, float('inf'), float('inf'), n, False, 'failed')
    peak = float(np.max(np.abs(force)))
    resultant = peak if lateral is None else float(np.max(np.hypot(force, lateral)))
    mu_lower = max(resultant, 0.02)

    cost = BrushCost(slip, force, slip_var, force_var, offset_prior, offset_prior_std, lateral)
    residuals, jacobian = cost.residuals, cost.jacobian

    lower = np.array([0.05, 1.0, offset_prior - 5 * offset_prior_std])
    upper = np.array([mu_upper, 200.0, offset_prior + 5 * offset_prior_std])
    # the cost has local minima along the (mu, C) ridge of two-cluster data: start from the best
    # point of a coarse grid (mu from just above the peak force to the bound, C log-spaced)
    mu_grid = np.unique(np.clip(mu_lower * np.array([1.02, 1.1, 1.25, 1.5, 2.0, 3.0, 5.0]), 0.05, mu_upper))
    c_grid = np.append(np.geomspace(2.0, 100.0, 12), stiffness_guess)
    x0 = yield from grid_start_steps(cost, mu_grid, c_grid, offset_prior)
    if x0 is None:
        return BrushFit(nan, nan, nan, float('inf'), float('inf'), n, False, 'failed')
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    try:
        best = yield from least_squares_bounded_steps(residuals, jacobian, x0, lower, upper,
                                                      x_scale=[0.1, 5.0, 0.002], max_nfev=200)
    except (ValueError, np.linalg.LinAlgError):
        return BrushFit(nan, nan, nan, float('inf'), float('inf'), n, False, 'failed')
    mu, c, delta = (float(v) for v in best.x)
    J = best.jac
    r = best.fun[:-1]
    dof = max(n - 3, 1)
    # residuals wider than the noise model widen the error; narrower ones never shrink it
    scale = max(float(np.sum(r ** 2)) / dof, 1.0)
    if n > 2:
        r0, r1 = r[:-1], r[1:]
        rho = float(np.dot(r0, r1) / max(np.dot(r, r), 1e-12))
        rho = min(max(rho, 0.0), 0.95)
        scale *= (1 + rho) / (1 - rho)  # effective sample size of AR(1) residuals
    try:
        cov = np.linalg.inv(J.T @ J) * scale
        mu_var, c_var = float(cov[0, 0]), float(cov[1, 1])
    except np.linalg.LinAlgError:
        mu_var = c_var = float('inf')
    if not np.isfinite(mu_var) or mu_var < 0:
        mu_var = float('inf')
    if not np.isfinite(c_var) or c_var < 0:
        c_var = float('inf')
    saturated = float(np.mean(c * np.abs(slip - delta) >= 3.0 * mu))
    reason = ''
    if float(np.min(np.abs(force))) > force_span * peak:
        reason = 'no_force_span'     # a cluster: the curve between low slip and the peak is unseen
    elif mu >= 0.98 * mu_upper or mu <= 1.02 * lower[0]:
        reason = 'mu_at_bound'
    elif mu_var > (mu_relative_std_max * mu) ** 2:
        reason = 'variance'
    elif not c_var ** 0.5 <= stiffness_relative_std_max * c:
        reason = 'stiffness_undetermined'
    elif saturated > saturated_fraction_max:
        reason = 'saturated_plateau'
    elif scale > residual_scale_max:
        reason = 'misfit'            # residuals too wide or correlated: e.g. two surfaces in one window
    rise_low = rise_high = float('nan')
    if not reason:
        rise_low, rise_high = yield from profile_rises_steps(cost, best.cost, lower, upper, mu, delta, mu_lower,
                                                             2.0 * mu_relative_std_max * mu, scale, c_grid)
        if rise_low < 4.0:
            reason = 'profile_low'
        elif rise_high < 4.0:
            reason = 'profile_high'
    spread = 0.0
    if not reason and lateral is not None and float(np.max(lateral)) >= LATERAL_MODEL_SHARE * mu:
        independent = yield from fit_brush_steps(slip, force, slip_noise, force_noise, offset_prior, offset_prior_std,
                                                 mu_upper, mu_relative_std_max, stiffness_guess,
                                                 stiffness_relative_std_max, saturated_fraction_max, force_span,
                                                 residual_scale_max, lateral=None)
        # only a model the data do not reject counts: one they misfit is told apart already
        if np.isfinite(independent.mu) and independent.residual_scale <= residual_scale_max:
            spread = (mu - independent.mu) ** 2
            mu_var += spread
            if mu_var > (mu_relative_std_max * mu) ** 2:
                reason = 'lateral_model'
    return BrushFit(mu, c, delta, mu_var, c_var, n, reason == '', reason, scale, rise_low, rise_high, spread)


def grid_start(cost: BrushCost, mu_grid, c_grid, delta):
    """(mu, C, delta) of the lowest cost on the grid mu_grid x c_grid (the first of equal ones, mu
    before C, as a loop over mu then C would pick); None when no cost is finite."""
    return run_to_end(grid_start_steps(cost, mu_grid, c_grid, delta))


def grid_start_steps(cost: BrushCost, mu_grid, c_grid, delta) -> Steps:
    """:func:`grid_start` in slices (stepwise.py): it yields after each mu's row of costs."""
    rows = []
    for mu in mu_grid:
        rows.append(cost.grid_costs([mu], c_grid, delta)[0])
        yield
    costs = np.array(rows)
    finite = costs < np.inf                  # the loop's `cost < best_cost` from best_cost = inf
    if not np.any(finite):
        return None
    i, j = np.unravel_index(np.argmin(np.where(finite, costs, np.inf)), costs.shape)
    return mu_grid[i], c_grid[j], delta


def profile_rises_steps(cost: BrushCost, best_cost, lower, upper, mu, delta, mu_lower, step, scale, c_grid) -> Steps:
    """Cost rise (in sigma^2) when mu is held at mu - step and at mu + step and C, delta refitted:
    in slices (stepwise.py), the two refits' evaluations; returns (rise low, rise high).

    The variance is a local (linearised) figure at the optimum; this checks it over a finite
    step. A rise under 4 (2 sigma) means the data do not exclude that mu. A held mu below the
    utilised friction is excluded physically (rise inf). Each refit starts from the best C of
    the grid: a refit stuck far from its minimum would overstate the rise, i.e. the certainty.
    """
    rises = []
    for mu_test in (mu - step, mu + step):
        if mu_test < mu_lower or mu_test <= lower[0]:
            rises.append(float('inf'))
            continue
        if mu_test >= upper[0]:
            rises.append(0.0)     # the data cannot exclude friction beyond the bound
            continue

        def held(theta2, mu_test=mu_test):
            return cost.residuals((mu_test, theta2[0], theta2[1]))

        def held_jacobian(theta2, mu_test=mu_test):
            return cost.jacobian((mu_test, theta2[0], theta2[1]), mu_held=True)
        c0 = _profile_start(cost, mu_test, c_grid, delta)
        start = np.clip([c0, delta], lower[1:] + 1e-9, upper[1:] - 1e-9)
        res = yield from least_squares_bounded_steps(held, held_jacobian, start, lower[1:], upper[1:],
                                                     x_scale=[5.0, 0.002], max_nfev=100)
        rises.append((2.0 * res.cost - 2.0 * best_cost) / scale)
    return rises[0], rises[1]


def _profile_start(cost: BrushCost, mu_test, c_grid, delta):
    """The grid's C of the lowest cost with mu held at mu_test (the first of equal ones)."""
    costs = cost.grid_costs([mu_test], c_grid, delta)[0]
    return c_grid[int(np.argmin(costs))]
