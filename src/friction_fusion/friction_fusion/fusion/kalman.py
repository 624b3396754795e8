"""Scalar Kalman filters of every road type's friction potential, one per particle, as arrays.

State: means ``m`` and variances ``P``, both shaped (N particles, T road types).
"""
from __future__ import annotations

import numpy as np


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



def update_lower_bound(floor: np.ndarray, columns: np.ndarray, bound: float) -> int:
    """Censored update with the one-sided information mu >= ``bound``, in place on the floors.

    Each particle's type is a Gaussian N(m, P) truncated to [floor, inf) (floor 0 at the start:
    friction is not negative). The likelihood of a bound is the indicator 1[mu >= bound], so the
    exact posterior is the same Gaussian truncated at max(floor, bound): the update raises the
    floor of particle i's type ``columns[i]`` (-1: skip) and leaves m, P alone. The family is
    closed under the Kalman update too (a Gaussian likelihood times a truncated Gaussian is the
    Kalman posterior truncated at the same floor), so bounds and valid mu combine exactly; the
    outputs are its moments (:func:`.mixture.truncated_moments`, moment matching per component).
    Returns the number of particles whose floor rose.
    """
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0 or not np.isfinite(bound):
        return 0
    cols = columns[rows]
    rising = bound > floor[rows, cols]
    floor[rows[rising], cols[rising]] = bound
    return int(np.count_nonzero(rising))
