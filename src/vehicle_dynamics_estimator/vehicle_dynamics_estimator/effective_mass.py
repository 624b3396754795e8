"""On-line effective mass: the car as it is today (passengers, luggage, a torque map a few % off).

Why one number is enough. With the CAN torque T and a torque-signal gain g_T (true force
F_x = g_T T / r), the normalised force of eq. 2-3 is

    F_x / F_z = g_T T / (r m (g l_r - a_x h) / l) = T / (r M (g l_r - a_x h) / l),   M = m / g_T,

so mass and gain enter F_norm, and every mu, only through their ratio: the *effective mass* M,
"the mass the torque signal shows". The longitudinal motion identifies exactly that ratio: in
traction or free rolling on a straight road, m a_x = F_x - F_res with F_res = F_roll + D_true v^2
(rolling resistance, drag; a_x from the accelerometer, which already holds the grade's share of
gravity), i.e.

    T / r = M a_x + F_0 + D v^2,   F_0 = F_roll / g_T,  D = D_true / g_T,

linear in theta = [M, F_0, D]. M is identified by the variation of a_x (accelerations, cruise),
F_0 by coasting and calm cruise (T/r near the resistance), D, weakly, by the speed's variation;
each has a Gaussian prior (the configured mass, ``rolling_resistance``, ``drag_area``), so the
filter is well posed on any drive. A wheel-derived acceleration lacks the grade term: without an
accelerometer signal nothing is learnt and M keeps its prior (and the prior's uncertainty).

Filter. A Kalman filter on theta over blocks of ``block_time`` of consecutive eligible samples
(the estimator decides eligibility: traction or free rolling, accelerometer present): the block
means of T/r, a_x, 1 and v^2 obey the same linear model with the per-sample noise divided by the
block's sample count, which makes the accelerometer's noise in the regressor (errors in
variables: it would bias M low) negligible. Measurement variance of a block: torque noise / r^2 / n
+ M^2 accelerometer noise / n + ``model_force_std``^2 (unmodelled forces: wheel inertia, pitch,
wind). Innovations beyond 5 standard deviations are refused (counted). Random walks: M by
``drift`` (relative, per sqrt(s)), F_0 by ``rolling_drift`` (rolling resistance changes with the
road). Forgetting: after ``forget_time`` at standstill, or a gap in the data of that length, the
load may have changed (doors, a trailer): the variance of M returns to the prior's, the mean is
kept, and the filter re-converges at the next acceleration.

Convergence rule: M has converged once its standard deviation is at most ``converged_std`` of
M; until then (and after every forgetting) the relative variance handed to mu is the prior's.
A mu fitted from F_norm scaled by (1 + e) comes out as mu (1 + e) (the brush model is
homogeneous in F and mu, C free), so var(mu) gains mu^2 var(M)/M^2: :meth:`mu_variance`.

Plain floats per sample (block sums); numpy only at block ends (every ``block_time``).
"""
from __future__ import annotations

import math

import numpy as np

GATE_SIGMA = 5.0        # innovations beyond this many standard deviations are refused
COUNTERS = ('effective_mass_updates', 'effective_mass_outliers', 'effective_mass_forgets')


class EffectiveMassFilter:
    def __init__(self, prior_mass: float, prior_relative_std: float, gravity: float,
                 rolling_resistance: float, rolling_resistance_std: float, rolling_drift: float,
                 drag_area: float, drag_area_std: float, air_density: float,
                 drift: float, model_force_std: float, block_time: float,
                 converged_std: float, forget_time: float, counters: dict | None = None):
        self.prior_mass = prior_mass
        self.prior_relative_std = prior_relative_std
        self.block_time = block_time
        self.converged_std = converged_std
        self.forget_time = forget_time
        self.model_variance = model_force_std ** 2
        weight = prior_mass * gravity           # F_0 = c_rr m g
        self.x = np.array([prior_mass, rolling_resistance * weight, 0.5 * air_density * drag_area])
        self.P = np.diag([(prior_relative_std * prior_mass) ** 2, (rolling_resistance_std * weight) ** 2,
                          (0.5 * air_density * drag_area_std) ** 2])
        # a prior of zero width is a mass known exactly: it does not drift either
        mass_drift = drift * prior_mass if prior_relative_std > 0 else 0.0
        self.q = np.array([mass_drift ** 2, (rolling_drift * weight) ** 2, 0.0])
        self.mass = prior_mass                  # x[0] as a float, read every sample
        self._mass_variance = float(self.P[0, 0])     # P[0, 0] and q[0] as floats, for std every sample
        self._mass_drift = float(self.q[0])
        self.converged = self._relative_std() <= converged_std
        self.counters = counters if counters is not None else {}
        for name in COUNTERS:
            self.counters.setdefault(name, 0)
        self._pending_dt = 0.0                  # prediction time not yet added to P
        self._last_t: float | None = None
        self._standstill = 0.0
        self._reset_block()

    # -- per sample -----------------------------------------------------------------------------
    def step(self, t: float, standstill: bool, eligible: bool, force: float, acceleration: float,
             speed: float, force_variance: float, acceleration_variance: float) -> None:
        """One chassis sample. ``force`` = T / r [N] (torque signal over the driven wheels' radius),
        ``acceleration`` the accelerometer's a_x [m/s^2], ``speed`` [m/s]; variances of one sample."""
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        if dt >= self.forget_time:                 # the car may have been parked, reloaded
            self.forget()
            dt = 0.0
        self._pending_dt += dt
        if standstill:
            self._standstill += dt
            if self._standstill >= self.forget_time:
                self.forget()
                self._standstill = -math.inf       # once per stop
        else:
            self._standstill = 0.0
        if not eligible:
            if self._n:                 # a block of no sample is already reset
                self._reset_block()
            return
        self._n += 1
        self._time += dt if self._n > 1 else 0.0
        self._y += force
        self._a += acceleration
        self._v2 += speed * speed
        self._var_y += force_variance
        self._var_a += acceleration_variance
        if self._time >= self.block_time:
            self._update()
            self._reset_block()

    # -- outputs --------------------------------------------------------------------------------
    @property
    def std(self) -> float:
        """Standard deviation of M [kg] now."""
        return math.sqrt(self._mass_variance + self._mass_drift * self._pending_dt)

    @property
    def relative_variance(self) -> float:
        """var(M)/M^2 handed to mu: the prior's until M has converged."""
        current = (self.std / self.mass) ** 2
        return current if self.converged else max(current, self.prior_relative_std ** 2)

    def axle_load(self, configured_load: float) -> float:
        """An axle load of eq. 3 computed with the configured mass, for the effective mass (eq. 3
        is linear in m)."""
        return configured_load * (self.mass / self.prior_mass)

    def mu_variance(self, mu: float, fit_variance: float) -> float:
        """Variance of a fitted mu including the effective mass's relative uncertainty now."""
        return mu_variance_with_mass(mu, fit_variance, self.relative_variance)

    @property
    def rolling_force(self) -> float:
        return float(self.x[1])

    @property
    def drag(self) -> float:
        return float(self.x[2])

    def summary(self) -> dict:
        """The estimate for diagnostics and tool summaries (plain floats; names as published)."""
        return {'effective_mass': self.mass, 'effective_mass_std': self.std,
                'effective_mass_converged': self.converged, 'effective_mass_prior': self.prior_mass,
                'resistance_force': self.rolling_force, 'drag_coefficient': self.drag}

    def forget(self) -> None:
        """A possible load change: var(M) back to the prior's (mean kept), convergence lost."""
        self._predict()
        prior_var = (self.prior_relative_std * self.prior_mass) ** 2
        if self.P[0, 0] < prior_var:
            self.P[0, 1:] = self.P[1:, 0] = 0.0
            self.P[0, 0] = prior_var
            self._mass_variance = float(self.P[0, 0])
        self.converged = self._relative_std() <= self.converged_std
        self.counters['effective_mass_forgets'] += 1
        self._reset_block()

    # -- internals ------------------------------------------------------------------------------
    def _relative_std(self) -> float:
        return math.sqrt(self.P[0, 0]) / self.mass

    def _reset_block(self) -> None:
        self._n = 0
        self._time = self._y = self._a = self._v2 = self._var_y = self._var_a = 0.0

    def _predict(self) -> None:
        if self._pending_dt > 0.0:
            self.P.flat[::4] += self.q * self._pending_dt          # the diagonal
            self._pending_dt = 0.0
            self._mass_variance = float(self.P[0, 0])

    def _update(self) -> None:
        self._predict()
        n = self._n
        h = np.array([self._a / n, 1.0, self._v2 / n])
        y = self._y / n
        mass = self.x[0]
        r = (self._var_y + mass * mass * self._var_a) / (n * n) + self.model_variance
        ph = self.P @ h
        s = float(h @ ph) + r
        innovation = y - float(h @ self.x)
        if innovation * innovation > GATE_SIGMA ** 2 * s:
            self.counters['effective_mass_outliers'] += 1
            return
        gain = ph / s
        self.x = self.x + gain * innovation
        self.P = self.P - np.outer(gain, ph)
        self.P = 0.5 * (self.P + self.P.T)
        self.mass = float(self.x[0])
        self._mass_variance = float(self.P[0, 0])
        self.counters['effective_mass_updates'] += 1
        if not self.converged and self._relative_std() <= self.converged_std:
            self.converged = True


def mu_variance_with_mass(mu: float, fit_variance: float, mass_relative_variance: float) -> float:
    """Variance of a fitted mu including an effective mass's relative variance: F_norm, hence
    mu, scales with 1 / M."""
    return fit_variance + mu * mu * mass_relative_variance


def effective_mass_filter(vehicle, params: dict, counters: dict | None = None) -> EffectiveMassFilter:
    """The filter of the estimator's parameters (flat names, params.py); ``counters``: a dict its
    counters are kept in (the estimator's)."""
    p = params
    return EffectiveMassFilter(
        vehicle.mass, p['effective_mass_prior_std'], vehicle.gravity,
        p['rolling_resistance'], p['rolling_resistance_std'], p['rolling_resistance_drift'],
        p['drag_area'], p['drag_area_std'], p['air_density'],
        p['effective_mass_drift'], p['effective_mass_model_force_std'], p['effective_mass_block_time'],
        p['effective_mass_converged_std'], p['effective_mass_forget_time'], counters)
