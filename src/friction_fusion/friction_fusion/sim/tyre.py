"""The simulator's tyres: the brush model the estimator assumes, a Magic Formula tyre it does not,
and the friction ellipse that shares the friction between longitudinal and lateral force.

Brush model with a parabolic contact-pressure distribution (paper section 2.1, Fig. 4):

    F_x / F_z = sign(kappa) * mu * (1 - (1 - x)**3),   x = C * |kappa| / (3 * mu),

saturating at mu for x >= 1 (full sliding). ``C`` is the normalised slip stiffness
d(F_x/F_z)/d(kappa) at kappa = 0.

Magic Formula (Pacejka's longitudinal curve, one per surface):

    F_x / F_z = D sin(S atan(B kappa - E (B kappa - atan(B kappa)))),   D = mu, B = C / (S D),

peak ``D`` = mu, shape factor ``S`` (> 1: the force falls after its peak), curvature ``E`` (< 1;
negative values round the curve before the peak, positive ones sharpen it) and the same slip
stiffness C = B S D at kappa = 0 as the brush tyre of that surface. A brush fit to such a curve is
a model error, which is what the estimator's variance floor must cover.

Combined slip (friction ellipse, isotropic): a tyre using a lateral share f_y = F_y / F_z of its
friction has only mu_x = sqrt(mu^2 - f_y^2) left for longitudinal force, and its whole
longitudinal curve scales by mu_x / mu (peak and slip stiffness alike).

The simulator is quasi-static: it decides the force first (driver, engine, traction control,
brakes) and then solves kappa from :func:`slip_from_force` on the adhesion branch.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BRUSH = 'brush'
MAGIC_FORMULA = 'magic_formula'
TYRE_MODELS = (BRUSH, MAGIC_FORMULA)


@dataclass(frozen=True)
class TyreModel:
    """The longitudinal curve of one surface: ``brush`` or ``magic_formula`` (shape, curvature)."""
    model: str = BRUSH
    shape: float = 1.65        # Magic Formula S (1 < S < 2)
    curvature: float = 0.0     # Magic Formula E (< 1)


def normalized_force(kappa, mu, slip_stiffness):
    """F_x/F_z of the brush model for slip ``kappa`` (arrays broadcast)."""
    kappa = np.asarray(kappa, dtype=float)
    x = np.minimum(slip_stiffness * np.abs(kappa) / (3.0 * mu), 1.0)
    return np.sign(kappa) * mu * (1.0 - (1.0 - x) ** 3)


def magic_formula_force(kappa, mu, slip_stiffness, shape, curvature):
    """F_x/F_z of the Magic Formula with peak mu and initial slope ``slip_stiffness``."""
    kappa = np.asarray(kappa, dtype=float)
    b = np.asarray(slip_stiffness) / (np.asarray(shape) * np.asarray(mu))
    bk = b * kappa
    return mu * np.sin(shape * np.arctan(bk - curvature * (bk - np.arctan(bk))))


def _magic_formula_peak_argument(shape, curvature):
    """B kappa at the peak: the root of B k - E (B k - atan B k) = tan(pi / (2 S)) (bisection)."""
    target = np.tan(np.pi / (2.0 * np.asarray(shape, dtype=float)))
    low = np.zeros_like(target)
    high = np.full_like(target, 1e3)
    for _ in range(80):
        mid = 0.5 * (low + high)
        below = mid - curvature * (mid - np.arctan(mid)) < target
        low = np.where(below, mid, low)
        high = np.where(below, high, mid)
    return 0.5 * (low + high)


def slip_from_force(force_norm, mu, slip_stiffness, shape=None, curvature=None, magic=None):
    """Slip kappa for a given F_x/F_z on the adhesion branch (arrays broadcast).

    Brush tyre by default; where ``magic`` (bool array) is true the Magic Formula of ``shape`` and
    ``curvature``, inverted by bisection between 0 and its peak slip. Requires |force_norm| < mu
    (the simulator's traction control and ABS keep it below); |force_norm| >= mu raises
    ValueError because the slip is then not determined.
    """
    force_norm = np.asarray(force_norm, dtype=float)
    mu = np.broadcast_to(np.asarray(mu, dtype=float), force_norm.shape)
    stiffness = np.broadcast_to(np.asarray(slip_stiffness, dtype=float), force_norm.shape)
    utilisation = np.abs(force_norm) / mu
    if np.any(utilisation >= 1.0):
        raise ValueError('normalised force reaches the friction limit; slip is undetermined')
    x = 1.0 - np.cbrt(1.0 - utilisation)
    kappa = np.sign(force_norm) * 3.0 * mu * x / stiffness
    if magic is None or not np.any(magic):
        return kappa
    magic = np.broadcast_to(np.asarray(magic, dtype=bool), force_norm.shape)
    shape = np.broadcast_to(np.asarray(shape, dtype=float), force_norm.shape)[magic]
    curvature = np.broadcast_to(np.asarray(curvature, dtype=float), force_norm.shape)[magic]
    m, c, target = mu[magic], stiffness[magic], np.abs(force_norm[magic])
    b = c / (shape * m)
    low = np.zeros_like(target)
    high = _magic_formula_peak_argument(shape, curvature) / b
    for _ in range(60):     # the force rises monotonically up to the peak slip
        mid = 0.5 * (low + high)
        below = magic_formula_force(mid, m, c, shape, curvature) < target
        low = np.where(below, mid, low)
        high = np.where(below, high, mid)
    kappa = np.array(kappa)
    kappa[magic] = np.sign(force_norm[magic]) * 0.5 * (low + high)
    return kappa


def longitudinal_share(mu, lateral_force_norm):
    """Friction ellipse: the fraction sqrt(1 - (f_y / mu)^2) of the longitudinal curve a tyre
    carrying the lateral share ``lateral_force_norm`` = |F_y| / F_z keeps (floored at 0.05)."""
    ratio = np.minimum(np.abs(lateral_force_norm) / np.asarray(mu, dtype=float), 1.0)
    return np.maximum(np.sqrt(1.0 - ratio * ratio), 0.05)
