"""The posterior of a road type's mu: a Gaussian mixture over particles (eq. 17).

p(mu_j | y_1:k) = sum_i w_i N(mu_j | m_ij, P_ij), mixing proportions = importance weights.
All functions take weights (N,) and component means / variances (N, K) and work on K mixtures
at once (K = the road types).

Friction is never negative: :func:`positive_quantile` is the quantile of the mixture conditioned
on mu >= 0 (the Gaussian mixture truncated at 0 and renormalised), so a wide prior reports a lower
quantile of at least 0 instead of a negative friction.
"""
from __future__ import annotations

import numpy as np
from scipy.special import ndtr, ndtri


def mixture_moments(weights: np.ndarray, means: np.ndarray, variances: np.ndarray):
    """Mean and variance of each of K mixtures (eq. 17): sum w m and sum w (P + (m - mean)^2)."""
    mean = weights @ means
    variance = weights @ (variances + (means - mean) ** 2)
    return mean, variance


def mixture_cdf(x: np.ndarray, weights: np.ndarray, means: np.ndarray, stds: np.ndarray) -> np.ndarray:
    """CDF of each of K mixtures at x (K,)."""
    return weights @ ndtr((x - means) / stds)


def mixture_quantile(level, weights: np.ndarray, means: np.ndarray, variances: np.ndarray,
                     tolerance: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures: bisection on the mixture CDF, accelerated.

    The quantile lies between the smallest and the largest component quantile (the mixture CDF
    is below ``level`` at the one and above it at the other). Each iteration evaluates the CDF
    (``ndtr``) at the current point of every mixture, shrinks its bracket like a bisection, and
    takes a Newton step (CDF slope = mixture density) when that stays inside the bracket and
    converges fast, the bisection midpoint otherwise: the bracket guarantees convergence, Newton
    makes it take a handful of iterations instead of thirty. All K mixtures are solved together;
    ``level`` is one probability or one per mixture (K,).
    """
    level = np.asarray(level, dtype=float)
    if not np.all((level > 0.0) & (level < 1.0)):
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    active = weights > 0.0
    if not active.any():
        raise ValueError('mixture has no positive weight')
    weights, means = weights[active], means[active]
    stds = np.sqrt(variances[active])
    component_quantiles = means + ndtri(level) * stds
    low = component_quantiles.min(axis=0)
    high = component_quantiles.max(axis=0)
    # start from the quantile of the moment-matched Gaussian: near the answer when the
    # components agree, which is most of the time
    mean, variance = mixture_moments(weights, means, stds ** 2)
    x = np.clip(mean + ndtri(level) * np.sqrt(variance), low, high)
    density_weights = weights[:, None] / (np.sqrt(2.0 * np.pi) * stds)
    older_step = previous_step = high - low
    for _ in range(max_iterations):
        z = (x - means) / stds
        excess = weights @ ndtr(z) - level
        below = excess < 0.0
        low = np.where(below, x, low)
        high = np.where(below, high, x)
        density = np.sum(density_weights * np.exp(-0.5 * z * z), axis=0)
        with np.errstate(divide='ignore', invalid='ignore'):
            newton = x - excess / density
        # Newton only inside the bracket and only while it converges fast (its step at most
        # half the step before last, as in rtsafe); a bisection otherwise.
        newton_ok = (np.isfinite(newton) & (newton >= low) & (newton <= high)
                     & (np.abs(newton - x) <= 0.5 * np.abs(older_step)))
        step = np.where(newton_ok, newton, 0.5 * (low + high)) - x
        x = x + step
        older_step, previous_step = previous_step, step
        if np.max(np.abs(step)) <= tolerance or np.max(high - low) <= tolerance:
            break
    return x


def positive_quantile(level: float, weights: np.ndarray, means: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures conditioned on mu >= 0.

    With F the mixture CDF, the truncated CDF is (F(x) - F(0)) / (1 - F(0)), so its quantile is
    F^-1(F(0) + level (1 - F(0))): always >= 0, and equal to the plain quantile when the mixture
    has no mass below 0.
    """
    active = weights > 0.0
    mass_below = mixture_cdf(np.zeros(means.shape[1]), weights[active], means[active],
                             np.sqrt(variances[active]))
    shifted = mass_below + level * (1.0 - mass_below)
    shifted = np.clip(shifted, 1e-12, 1.0 - 1e-12)
    return np.maximum(mixture_quantile(shifted, weights, means, variances), 0.0)
