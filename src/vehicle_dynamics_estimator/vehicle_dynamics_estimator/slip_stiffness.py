"""Slip stiffness by a Kalman filter on the low-slip line (Gustafsson 1997, 'slip-based' estimation).

Model: F_norm = C (kappa - delta) = C kappa + b with b = -C delta; the parameters theta = [C, b]
follow a random walk, which plays the role of RLS forgetting but also yields their covariance.
"""
from __future__ import annotations

import math


class SlipStiffnessFilter:
    def __init__(self, initial_stiffness: float, initial_std: float, drift: float, force_noise: float,
                 offset_std: float = 0.01):
        self.theta = [initial_stiffness, 0.0]
        # b = -C delta: its prior spread is the stiffness times the slip-offset spread
        self.P = [[initial_std ** 2, 0.0], [0.0, (initial_stiffness * offset_std) ** 2]]
        self.q_C = drift ** 2
        self.q_b = (drift * offset_std) ** 2
        self.R = force_noise ** 2
        self.updates = 0

    @property
    def stiffness(self) -> float:
        return self.theta[0]

    @property
    def stiffness_variance(self) -> float:
        return self.P[0][0]

    @property
    def slip_offset(self) -> float:
        C, b = self.theta
        return -b / C if abs(C) > 1e-9 else math.nan

    def predict(self, dt: float) -> None:
        self.P[0][0] += self.q_C * dt
        self.P[1][1] += self.q_b * dt

    def update(self, slip: float, force: float, force_variance: float | None = None,
               slip_variance: float = 0.0) -> None:
        """One measurement F = [kappa, 1] theta + e; var(e) = var(F) + C^2 var(kappa), the slip
        noise mapped through the line (otherwise the slope is attenuated towards zero)."""
        (p00, p01), (_, p11) = self.P
        h0 = slip
        ph0 = p00 * h0 + p01          # (P h)_0
        ph1 = p01 * h0 + p11          # (P h)_1
        R = (self.R if force_variance is None else force_variance) + self.theta[0] ** 2 * slip_variance
        s = h0 * ph0 + ph1 + R
        k0, k1 = ph0 / s, ph1 / s
        innovation = force - (self.theta[0] * h0 + self.theta[1])
        self.theta = [self.theta[0] + k0 * innovation, self.theta[1] + k1 * innovation]
        p00, p01, p11 = p00 - k0 * ph0, p01 - k0 * ph1, p11 - k1 * ph1
        self.P = [[p00, p01], [p01, p11]]
        self.updates += 1
