"""Resampling: pure functions from normalised weights to ancestor indices (Kitagawa 1996).

Each takes ``(weights, rng)`` and returns ``(N,)`` int ancestors, sorted, so an array indexed
with them in one pass gives the resampled particle set.
"""
from __future__ import annotations

import numpy as np


def effective_sample_size(weights: np.ndarray) -> float:
    """ESS = 1 / sum(w_i^2) of normalised weights."""
    return float(1.0 / weights.dot(weights))


def _inverse_cdf(weights: np.ndarray, positions: np.ndarray) -> np.ndarray:
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0  # rounding must never leave a position beyond the last particle
    return np.minimum(np.searchsorted(cdf, positions, side='right'), len(weights) - 1)


def systematic(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniform draw, N evenly spaced positions: lowest variance of the standard schemes."""
    n = len(weights)
    return _inverse_cdf(weights, (rng.random() + np.arange(n)) / n)


def stratified(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniform draw in each of N equal strata."""
    n = len(weights)
    return _inverse_cdf(weights, (rng.random(n) + np.arange(n)) / n)


RESAMPLERS = {'systematic': systematic, 'stratified': stratified}
