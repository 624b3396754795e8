"""What the classifier reports about its posterior: small functions of the particle system,
kept out of the filter's step so that each can be read, tested and switched on its own.

- :func:`association_marginal`: p(c_k | y_1:k), the weighted association probabilities of the
  particles (clutter first), summed into road types: /road/classification;
- :func:`fixed_lag_marginal`: p(c_k | y_1:k+L), the weights at step k + L summed over each
  particle's association at step k (its ancestral line): /road/classification_smoothed;
- :func:`ancestral_line`: one particle's association history traced back through the
  ancestors (the paper's retrospective figure, the final best particle):
  /road/classification_retrospective.

The evidence, log p(y_k | y_1:k-1) = log Σ w_i Z_i, is the log-sum-exp the step computes to
normalise its weights (rbmcda), so it is kept there rather than computed twice.
"""
from __future__ import annotations

import numpy as np


def association_marginal(weights: np.ndarray, choice_prob: np.ndarray,
                         indicator: np.ndarray | None) -> np.ndarray:
    """(T+1,) Σ_i w_i p_i(c), choice_prob (N, C+1) per particle over the choices (clutter
    first); ``indicator`` (C+1, T+1) sums components into types (None: one per type)."""
    marginal = weights.dot(choice_prob)
    return marginal if indicator is None else marginal.dot(indicator)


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
