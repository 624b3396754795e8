"""Slip stiffness by a Kalman filter on the low-slip line (Gustafsson 1997, 'slip-based' estimation).

Model: F_norm = C (kappa - delta) = C kappa + b with b = -C delta; the parameters theta = [C, b]
follow a random walk, which plays the role of RLS forgetting but also yields their covariance.
Plain floats (it runs per 100 Hz sample): ``stiffness`` C and ``intercept`` b, the covariance's
three distinct elements ``p00`` (var C), ``p01``, ``p11``; ``theta`` and ``P`` show them as a
vector and a matrix.
"""
from __future__ import annotations

import math


class SlipStiffnessFilter:
    def __init__(self, initial_stiffness: float, initial_std: float, drift: float, force_noise: float,
                 offset_std: float = 0.01):
        self.stiffness = initial_stiffness
        self.intercept = 0.0
        # b = -C delta: its prior spread is the stiffness times the slip-offset spread
        self.p00, self.p01, self.p11 = initial_std ** 2, 0.0, (initial_stiffness * offset_std) ** 2
        self.q_C = drift ** 2
        self.q_b = (drift * offset_std) ** 2
        self.R = force_noise ** 2
        self.updates = 0

    @property
    def theta(self) -> list[float]:
        return [self.stiffness, self.intercept]

    @property
    def P(self) -> list[list[float]]:
        return [[self.p00, self.p01], [self.p01, self.p11]]

    @property
    def stiffness_variance(self) -> float:
        return self.p00

    @property
    def slip_offset(self) -> float:
        C = self.stiffness
        return -self.intercept / C if abs(C) > 1e-9 else math.nan

    def predict(self, dt: float) -> None:
        self.p00 += self.q_C * dt
        self.p11 += self.q_b * dt

    def update(self, slip: float, force: float, force_variance: float | None = None,
               slip_variance: float = 0.0) -> None:
        """One measurement F = [kappa, 1] theta + e; var(e) = var(F) + C^2 var(kappa), the slip
        noise mapped through the line (otherwise the slope is attenuated towards zero)."""
        p00, p01, p11 = self.p00, self.p01, self.p11
        C = self.stiffness
        h0 = slip
        ph0 = p00 * h0 + p01          # (P h)_0
        ph1 = p01 * h0 + p11          # (P h)_1
        R = (self.R if force_variance is None else force_variance) + C ** 2 * slip_variance
        s = h0 * ph0 + ph1 + R
        k0, k1 = ph0 / s, ph1 / s
        innovation = force - (C * h0 + self.intercept)
        self.stiffness, self.intercept = C + k0 * innovation, self.intercept + k1 * innovation
        self.p00, self.p01, self.p11 = p00 - k0 * ph0, p01 - k0 * ph1, p11 - k1 * ph1
        self.updates += 1
