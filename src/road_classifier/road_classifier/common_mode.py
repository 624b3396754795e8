"""The sensor's common-mode state: one gain that moves every region at once.

A road sensor's gain drifts (dirt on the window, ageing, temperature); that moves the
measurements of every surface together. Each particle holds a gain g with a Gaussian belief
N(ĝ, P_g), and the regions are filtered in the sensor's calibration coordinates
(docs/road-regions.md):

    y = g (x + v),   x the region mean (calibration coordinates), v ~ N(0, R_c),

so the region filters see y' = y / ĝ, with the density p(y) = p(y') / ĝ^d (a gain scales the
signal and its noise together). Dynamics: a random walk, g_k = g_{k-1} + w,
w ~ N(0, ``gain_drift``² Δt); prior g ~ N(1, ``gain_std``²).

Update (one innovation shared with the chosen region, their cross-covariance dropped afterwards:
a mean-field split of the joint Kalman update): y / ĝ = (1 + δ / ĝ)(x + v) for a gain error δ,
so the innovation e' = y' - x̂_c depends on δ through H = μ_c / ĝ (μ_c the trained mean). In
R_c's eigenbasis, where the region filter's S is diagonal (s) and the innovation is ẽ, with
μ̃_c = U_cᵀ μ_c:

    ĝ += P_g Σ_k μ̃_ck ẽ_k / s_k / ĝ,    P_g -= P_g² Σ_k μ̃_ck² / s_k / ĝ².

Only measurements associated with a trained type update it: a born type's region has no
calibration to tell a drift from its own position. The gain's share of the predictive
covariance, P_g μ_c μ_cᵀ, enters each trained region's S as its mean over the channels,
P_g |μ_c|² / d (an isotropic term, so S stays diagonal in the region's eigenbasis).

One gain, not one per channel: with one surface in view, a gain per channel can carry that
surface's region to any point (d gains for d coordinates), so an untrained surface near a
trained one would be explained as a drift; one gain moves every region along its own ray from
the origin only. What a sensor changes per channel is left to each region's bounded motion
(``region_motion_std``), and an offset likewise.
"""
from __future__ import annotations

import numpy as np


class CommonMode:
    """One gain per particle (see the module)."""

    def __init__(self, rotated_means: np.ndarray, n: int, gain_std: float, gain_drift: float,
                 step_seconds: float):
        self.rotated = np.asarray(rotated_means, dtype=float)        # (d, C_t): U_cᵀ μ_c
        self.d, self.C = self.rotated.shape
        self.n = n
        self.variance0 = float(gain_std) ** 2
        self.q = float(gain_drift) ** 2 * step_seconds
        self._spread_rows = (self.rotated ** 2).sum(axis=0)[:, None] / self.d   # (C_t, 1)
        self.gain = np.ones(n)
        self._minus_d = np.array(-float(self.d))      # 0-d: a ufunc converts an int each call
        self.P = np.full(n, self.variance0)

    def calibrated(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, N) y' = y / g of every particle and (N,) log g^-d, the density's factor."""
        calibrated = np.divide(y[:, None], self.gain)
        log_jacobian = np.log(self.gain)
        log_jacobian *= self._minus_d
        return calibrated, log_jacobian

    def spread(self) -> np.ndarray:
        """(C_t, N) the gain's variance in each trained region's predictive covariance."""
        return self._spread_rows * self.P

    def propose(self, parents: np.ndarray, components: np.ndarray, residual: np.ndarray,
                s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The update of the particles ``parents`` (their state before the step) whose chosen
        components are the trained ``components``, from the rotated innovation ẽ and the
        diagonal S, (d, n) each, of the region filter: new (gain, P), (n,) each."""
        g = self.gain.take(parents)
        P = self.P.take(parents)
        h = self.rotated.take(components, axis=1)                       # (d, n) μ̃_c
        h /= g
        h_over_s = h / s
        gain_step = np.add.reduce(h_over_s * residual, axis=0)
        information = np.add.reduce(h_over_s * h, axis=0)
        gain_step *= P
        g += gain_step
        P -= P * P * information
        # min and max propagate NaN: a NaN fails the first two tests, +inf the last
        if not (np.minimum.reduce(g) > 0 and np.minimum.reduce(P) > 0
                and np.maximum.reduce(g) < np.inf):
            raise FloatingPointError('the common-mode update gave a non-positive gain or variance')
        return g, P

    def commit(self, ancestors, rows: np.ndarray, update) -> None:
        """Resample (``ancestors`` or None), write the updated particles ``rows``, predict."""
        if ancestors is not None:
            self.gain = self.gain.take(ancestors)
            self.P = self.P.take(ancestors)
        if update is not None:
            self.gain[rows], self.P[rows] = update
        self.P += self.q

    def weighted(self, weights: np.ndarray) -> float:
        """Σ_i w_i g_i."""
        return float(self.gain.dot(weights))
