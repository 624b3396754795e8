"""Brush tyre model with a parabolic contact-pressure distribution (the tyre of the simulator).

Normalised longitudinal force as a function of longitudinal slip kappa (paper section 2.1, Fig. 4):

    F_x / F_z = sign(kappa) * mu * (1 - (1 - x)**3),   x = C * |kappa| / (3 * mu),

saturating at mu for x >= 1 (full sliding). ``C`` is the normalised slip stiffness
d(F_x/F_z)/d(kappa) at kappa = 0. The simulator is quasi-static: it decides the force first
(driver, engine, traction control, brakes) and then solves kappa from :func:`slip_from_force`.
"""
from __future__ import annotations

import numpy as np


def normalized_force(kappa, mu, slip_stiffness):
    """F_x/F_z of the brush model for slip ``kappa`` (arrays broadcast)."""
    kappa = np.asarray(kappa, dtype=float)
    x = np.minimum(slip_stiffness * np.abs(kappa) / (3.0 * mu), 1.0)
    return np.sign(kappa) * mu * (1.0 - (1.0 - x) ** 3)


def slip_from_force(force_norm, mu, slip_stiffness):
    """Inverse of :func:`normalized_force` on the adhesion branch: kappa for a given F_x/F_z.

    Requires |force_norm| < mu (the simulator's traction control and ABS keep it below);
    |force_norm| >= mu raises ValueError because the slip is then not determined.
    """
    force_norm = np.asarray(force_norm, dtype=float)
    utilisation = np.abs(force_norm) / mu
    if np.any(utilisation >= 1.0):
        raise ValueError('normalised force reaches the friction limit; slip is undetermined')
    x = 1.0 - np.cbrt(1.0 - utilisation)
    return np.sign(force_norm) * 3.0 * mu * x / slip_stiffness
