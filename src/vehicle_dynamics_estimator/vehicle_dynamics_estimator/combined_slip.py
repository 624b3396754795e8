"""Combined slip: traction in a curve, with the lateral share of the friction accounted for.

In a curve the driven front tyres carry a lateral force besides the traction force. The lateral
utilisation used here is the car's, f_y = |a_y| / g. The front axle's own share is at least that
under traction (steady state: m a_y l_r / l on a load m (g l_r - a_x h) / l that shrinks as the
load moves rearwards), so f_y never overstates the lateral share, and an understated share can
only lower mu (below): the safe side, with no mass, torque gain or CG height in it. A "straight"
sample's a_y is below the cornering threshold but not zero: every sample carries its f_y.

The friction circle (isotropic tyre) leaves the share

    s = sqrt(1 - (f_y / mu)^2)

of the longitudinal curve, F_x / F_z = s * brush(kappa; mu, C, delta) (the whole adhesion curve
scales, peak and slope alike: the similarity approximation); the brush fit uses that model
(:class:`.brush_fit.BrushCost` with ``lateral``), so the resultant utilisation sqrt(f_x^2 + f_y^2)
is what mu must exceed. (A share s understated by a too-small f_y makes the fit explain the same
force with a smaller brush curve: a lower mu.)

What this model cannot explain is gated, nothing else:

* a lateral transient or a saturating front axle (the lateral branch's yaw-rate check sees the
  yaw rate fall short of nominal), wheel spin, torque transients, braking: not steady state;
* the slip geometry of a tight curve: the front axle runs on a larger radius than the rear one,
  which adds about (l r / v)^2 / 2 to eq. 1's slip; a sample is used only while that stays under
  its own slip noise;
* a large lateral share: with f_y / mu above ``combined_slip_lateral_share_max`` a tyre whose
  combined-slip region is not a circle (lateral and longitudinal limits 10 % apart) would move
  that sample's force by more than half the model-error floor. mu is unknown before the fit, but
  it is at least the window's peak resultant utilisation u, so the fit keeps the samples with
  f_y <= share_max * u (:func:`lateral_gate`).
"""
from __future__ import annotations

import math

import numpy as np


def lateral_utilisation(a_y: float, gravity: float) -> float:
    """The car's lateral utilisation |a_y| / g (a lower bound of the front axle's in traction); NaN without a_y."""
    return abs(a_y) / gravity if math.isfinite(a_y) else math.nan


def curve_geometry_slip(yaw_rate: float, speed: float, wheelbase: float) -> float:
    """Slip the front axle's larger turning radius adds to eq. 1 in a steady curve, ~(l r / v)^2 / 2."""
    if not (math.isfinite(yaw_rate) and speed > 0.0):
        return math.inf
    ratio = wheelbase * yaw_rate / speed
    return 0.5 * ratio * ratio


def lateral_gate(force, lateral, share_max: float) -> np.ndarray:
    """Samples of one window whose lateral share is at most ``share_max`` of the window's peak
    resultant utilisation max sqrt(F^2 + f_y^2) (<= mu): f_y / mu <= share_max for every mu the
    data allow."""
    force = np.asarray(force, dtype=float)
    lateral = np.asarray(lateral, dtype=float)
    peak = float(np.max(np.hypot(force, lateral))) if force.size else 0.0
    return lateral <= share_max * peak


def longitudinal_share(lateral, mu: float, ratio_max: float = 0.99):
    """(s, ds/dmu) of the friction circle, s = sqrt(1 - (f_y / mu)^2); f_y / mu held at
    ``ratio_max`` (its derivative then 0) so that a trial mu below f_y stays finite."""
    ratio = np.asarray(lateral, dtype=float) / mu
    clipped = ratio > ratio_max
    ratio = np.minimum(ratio, ratio_max)
    share = np.sqrt(1.0 - ratio * ratio)
    d_share = np.where(clipped, 0.0, ratio * ratio / (mu * share))
    return share, d_share
