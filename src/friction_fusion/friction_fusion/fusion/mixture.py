"""The posterior of a road type's mu: a Gaussian mixture over particles (eq. 17).

p(mu_j | y_1:k) = sum_i w_i N(mu_j | m_ij, P_ij), mixing proportions = importance weights.
All functions take weights (N,) and component means / variances (N, K) and work on K mixtures
at once (K = the road types).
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


def mixture_quantile(level: float, weights: np.ndarray, means: np.ndarray, variances: np.ndarray,
                     tolerance: float = 1e-9, max_iterations: int = 100) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures, by bisection on the mixture CDF.

    The quantile lies between the smallest and the largest component quantile (the mixture CDF
    is below ``level`` at the one and above it at the other), which brackets the bisection
    tightly; all K mixtures are bisected together.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    stds = np.sqrt(variances)
    component_quantiles = means + ndtri(level) * stds
    active = weights > 0.0
    if not active.any():
        raise ValueError('mixture has no positive weight')
    weights, means, stds = weights[active], means[active], stds[active]
    component_quantiles = component_quantiles[active]
    low = component_quantiles.min(axis=0)
    high = component_quantiles.max(axis=0)
    for _ in range(max_iterations):
        if np.max(high - low) <= tolerance:
            break
        middle = 0.5 * (low + high)
        below = mixture_cdf(middle, weights, means, stds) < level
        low = np.where(below, middle, low)
        high = np.where(below, high, middle)
    return 0.5 * (low + high)
