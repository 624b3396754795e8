"""Scalar Kalman filters of every road type's friction potential, one per particle, as arrays.

State: means ``m`` and variances ``P``, both shaped (N particles, T road types).
"""
from __future__ import annotations

import numpy as np
from scipy.special import log_ndtr


def predict(P: np.ndarray, process_noise: np.ndarray | float, dt: float) -> None:
    """Random-walk prediction over ``dt`` seconds, in place (eq. 15).

    mu_j(k) = mu_j(k-1) + q_j, q_j ~ N(0, Q_j dt): the means stay, every variance grows by Q_j dt.
    """
    if dt > 0.0:
        P += np.asarray(process_noise) * dt


def update(m: np.ndarray, P: np.ndarray, columns: np.ndarray, y: float, r: float,
           gate: float = 0.0) -> tuple[int, int]:
    """Kalman update of one mu measurement ``y`` with variance ``r``, in place (eq. 16).

    Particle i updates only its own road type ``columns[i]`` (0-based; -1 = this particle has no
    road type for the measurement and skips it). ``gate`` > 0 is an innovation gate: a particle
    whose innovation exceeds ``gate`` standard deviations, |y - m| > gate sqrt(P + r), skips the
    measurement too. Returns (particles updated, particles gated).
    """
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0:
        return 0, 0
    cols = columns[rows]
    prior_m = m[rows, cols]
    prior_P = P[rows, cols]
    innovation_variance = prior_P + r
    innovation = y - prior_m
    gated = 0
    if gate > 0.0:
        inside = innovation * innovation <= gate * gate * innovation_variance
        gated = int(rows.size - np.count_nonzero(inside))
        if gated:
            rows, cols = rows[inside], cols[inside]
            prior_m, prior_P = prior_m[inside], prior_P[inside]
            innovation_variance, innovation = innovation_variance[inside], innovation[inside]
    gain = prior_P / innovation_variance
    m[rows, cols] = prior_m + gain * innovation
    # P r / (P + r) instead of (1 - K) P: positive by construction.
    P[rows, cols] = prior_P * r / innovation_variance
    return int(rows.size), gated


def update_lower_bound(m: np.ndarray, P: np.ndarray, columns: np.ndarray, bound: float) -> int:
    """Censored update with the one-sided information mu >= ``bound``, in place.

    Particle i's Gaussian N(m, P) of its type ``columns[i]`` (-1: skip) is truncated to
    [bound, inf) and replaced by the truncated distribution's mean and variance (moment
    matching, the assumed-density filter for a censored measurement):

        alpha = (bound - m) / sqrt(P),  lambda = phi(alpha) / (1 - Phi(alpha)),
        m' = m + sqrt(P) lambda,         P' = P (1 + alpha lambda - lambda^2).

    A bound far below the mean changes nothing; one above it moves the mean above the bound and
    shrinks the variance. The variance factor is kept >= 1e-3 (its closed form cancels for a
    bound many sigma above the mean, and a wider figure is the safe side). Returns the number of
    particles updated.
    """
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0 or not np.isfinite(bound):
        return 0
    cols = columns[rows]
    prior_m, prior_P = m[rows, cols], P[rows, cols]
    std = np.sqrt(prior_P)
    alpha = (bound - prior_m) / std
    # lambda = phi(alpha) / Phi(-alpha), in logs: stable far in the tail
    lam = np.exp(-0.5 * alpha * alpha - 0.5 * np.log(2.0 * np.pi) - log_ndtr(-alpha))
    factor = np.clip(1.0 + alpha * lam - lam * lam, 1e-3, 1.0)
    m[rows, cols] = prior_m + std * lam
    P[rows, cols] = prior_P * factor
    return int(rows.size)
