"""What the classifier reports about its posterior: small functions of the particle system,
kept out of the filter's step so that each can be read, tested and switched on its own.

- :func:`association_marginal`: p(c_k | y_1:k), the weighted association probabilities of the
  particles (clutter first), summed into road types: /road/classification;
- :func:`fixed_lag_marginal`: p(c_k | y_1:k+L), the weights at step k + L summed over each
  particle's association at step k (its ancestral line): /road/classification_smoothed;
- :func:`ancestral_line`: one particle's association history traced back through the
  ancestors (the paper's retrospective figure, the final best particle):
  /road/classification_retrospective;
- :func:`log_mean_exp_weighted`: log Σ w_i exp(a_i), the step's log predictive likelihood
  log p(y_k | y_1:k-1) from the normalised previous weights and the per-particle normalisers.
"""
from __future__ import annotations

import math

import numpy as np


def association_marginal(weights: np.ndarray, choice_prob: np.ndarray,
                         indicator: np.ndarray | None) -> np.ndarray:
    """(T+1,) Σ_i w_i p_i(c), choice_prob (N, C+1) per particle over the choices (clutter
    first); ``indicator`` (C+1, T+1) sums components into types (None: one per type)."""
    marginal = weights @ choice_prob
    return marginal if indicator is None else marginal @ indicator


def fixed_lag_marginal(weights: np.ndarray, associations: np.ndarray, n_types: int) -> np.ndarray:
    """(T+1,) Σ_i w_i [c_i = j]: the weights summed over each particle's association
    ``associations`` (N,) of an earlier step."""
    return np.bincount(associations, weights=weights, minlength=n_types + 1)


def ancestral_line(ancestry: list, particle: int) -> np.ndarray:
    """(k,) associations of ``particle``'s line over ``ancestry`` [(ancestors, associations)
    per step], traced back from the last step."""
    out = np.zeros(len(ancestry), dtype=np.int64)
    for step in range(len(ancestry) - 1, -1, -1):
        ancestors, types = ancestry[step]
        out[step] = types[particle]
        particle = int(ancestors[particle])
    return out


def log_mean_exp_weighted(logw: np.ndarray, values: np.ndarray) -> float:
    """log Σ_i exp(logw_i + values_i) for normalised log-weights; -inf or NaN when no term is
    finite."""
    terms = logw + values
    top = float(terms.max())
    if not math.isfinite(top):
        return top
    return top + math.log(float(np.exp(terms - top).sum()))
