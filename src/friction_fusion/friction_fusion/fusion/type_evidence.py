"""Friction evidence as road-type evidence: a valid mu's or a lower bound's likelihood under each
particle's own hypothesis, for the classifier's particle weights.

A particle of the classifier is a history of road-type associations; the fusion's mirror of it
carries a mu filter per type. A valid mu y measured on the road of particle i's type c_i has the
predictive likelihood p(y | c_i, its mu filter), the three-explanation mixture of
:func:`.evidence.robust_mu_update` (same, outlier, changed surface); a lower bound u has
(1 - eps) P(mu >= u | the cell) + eps (:func:`.evidence.soft_bound_update`). Multiplying the
particle weights by these makes the weights those of the joint posterior of the association
history and mu, the Rao-Blackwellised one: "wet tarmac with mu 0.75" loses to "a road type born
on line" (broad prior) when the car measures 0.15 there, in proportion to the evidence, and a
wrong fit or a changed surface keeps its own share of the explanation in every particle (the
outlier and change terms bound the ratio between two particles' factors).

A particle the measurement cannot be attributed to (no road type yet, an unknown road, its type
changing inside the excitation span) holds "a road of no known type": its factor is the
measurement's likelihood under the born-type prior (``born_prior_mu``, ``born_prior_mu_variance``),
the same hypothesis a born type that no mu has reached stands for.

The classifier applies the factors (road_classifier.type_evidence) at a stamp fixed by the
measurement's own stamp, so live and offline apply each at the same step.
"""
from __future__ import annotations

import numpy as np

from .evidence import log_normal, probability_above

VALID_MU, LOWER_BOUND = 1, 2      # RoadTypeEvidence.kind


def unattributed_mu_log_likelihood(y: float, r: float, born_mu: float, born_variance: float) -> float:
    """log N(y; born_mu, born_variance + r): a valid mu on a road of no known type."""
    return float(log_normal(y, np.float64(born_mu), np.float64(born_variance + r)))


def bound_log_likelihood(m: np.ndarray, P: np.ndarray, floor: np.ndarray, belief: np.ndarray,
                         columns: np.ndarray, bound: float, bound_variance: float, eps: float,
                         born_mu: float, born_variance: float) -> np.ndarray:
    """(N,) log of (1 - eps) P(mu >= bound | particle i's cell) + eps, before the bound is fused:
    cell (i, columns[i]) of the (N, T) filters; columns[i] = -1 (not attributed) under the born
    prior truncated at 0 (a cell with no floor)."""
    attributed = columns >= 0
    rows, cols = np.flatnonzero(attributed), columns[attributed]
    n = columns.size
    mean, variance = np.full(n, float(born_mu)), np.full(n, float(born_variance))
    cell_floor, cell_belief = np.zeros(n), np.ones(n)
    mean[rows], variance[rows] = m[rows, cols], P[rows, cols]
    cell_floor[rows], cell_belief[rows] = floor[rows, cols], belief[rows, cols]
    z = probability_above(mean, variance, cell_floor, cell_belief, bound, max(bound_variance, 0.0))
    return np.log((1.0 - eps) * z + eps)


def informative(log_likelihood: np.ndarray) -> bool:
    """A factor that differs between particles (a constant one leaves the weights as they are)."""
    return log_likelihood.size > 1 and float(np.ptp(log_likelihood)) > 1e-12
