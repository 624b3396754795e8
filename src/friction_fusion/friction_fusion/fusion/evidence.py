"""Evidence that may be wrong: lower bounds and valid mu fused with their odds of being wrong.

A bound or a valid mu comes from CAN signals that can fail in ways no check catches, and from an
attribution to a road type that can be wrong. So neither is fused as certain.

**Soft lower bounds.** A bound u (variance s_u^2) on a type whose mu is N(m, P) on [f, inf) has
the likelihood P(u | mu) = (1 - eps) Phi((mu - u) / s_u) + eps (fusion parameter
``bound_outlier_probability`` = eps). Its posterior is a two-part mixture: the bound is right
(mu >= u, posterior weight pi) or it is wrong (the prior unchanged, 1 - pi), with

    pi = (1 - eps) Z / ((1 - eps) Z + eps),   Z = P(mu >= u) = Phi((m - u) / sqrt(P + s_u^2)) / Phi((m - f) / sqrt(P)),

the prior predictive probability of the bound. Each (particle, type) cell keeps one floor and its
*belief* pi: the component is pi N(m, P) on [floor, inf) + (1 - pi) N(m, P) on [0, inf). The floor
that stands for the soft likelihood is the bound's own lower quantile at the published level,
u - z s_u (z = Phi^-1(1 - quantile_level)): a bound known to +-0.026 proves mu above u - 0.043, not
above u. A new
bound above the floor replaces it (floor u, belief pi; the old floor's share goes to the
unfloored part, the conservative side); one at or below it changes nothing. A bound the type's
own prior finds unlikely (0.15 on an ice type whose mu is 0.10 +- 0.04: Z = 0.11) gets a low belief
at once; a plausible one keeps most of its strength. No bound pins a type for ever: every later
valid mu y reweights the belief by the ratio of its likelihood under the two parts,

    pi' = pi L_f / (pi L_f + (1 - pi) L_0),   L_f = Phi((m' - f) / sqrt(P')) / Phi((m - f) / sqrt(P)),

(L_0 likewise with the floor 0; m', P' the Kalman posterior), so a mu measured below a bound
weakens it in proportion to the evidence. The published quantile covers both parts
(:func:`.mixture.believed_gaussians`).

**Valid mu that may be wrong, and surfaces that change.** A valid mu y (variance r) on a type
whose mu is N(m, P) is explained by one of three hypotheses with prior probabilities:

- *same* (1 - eps_mu - h): y measures this type's mu, y ~ N(m, P + r) (the Kalman update);
- *outlier* (eps_mu, ``mu_outlier_probability``): the fit is wrong (a fault, a fit that belongs
  to another surface), y is uniform on [0, ``mu_outlier_range``], mu stays;
- *changed* (h, ``surface_change_probability``): the surface this type stands for changed (a wet
  road freezing), mu ~ N(m, P + Q_c) before y (Q_c = ``surface_change_variance``), y ~ N(m, P + Q_c
  + r); its floor no longer holds.

Their posterior weights are the priors times the predictive likelihoods. *Same* and *outlier*
leave one filter, their moment-matched mixture (a consistent mu is the Kalman update to within
its small outlier share; a mu many sigma away moves nothing). *Changed* is kept beside it as the
cell's alternative filter N(m_alt, P_alt) with its weight a, not averaged in: averaging two
surfaces' mu would make a filter wide enough to take the next wrong fit whole. Every later valid
mu weighs the two by their predictive likelihoods (each with its own outlier share),
a' = a L_alt / (a L_alt + (1 - a) L_main), and updates both; the alternative replaces the filter
once a >= 0.999 (the surface did change) and is dropped once a < 1e-4 (it was an outlier). One
alternative at a time: a new change replaces the standing alternative when it outweighs it (the
standing one's weight then goes to the filter, which it most often resembles). The published quantile covers the
filter's parts and the alternative, each with its weight (:func:`.mixture.believed_gaussians`), so
until the evidence settles it covers both readings. With eps_mu = h = 0 this is the plain Kalman
update. The predictive log-likelihood of y under each particle's own cell (filter and
alternative together) is kept (``FrictionFusion.type_evidence``): it is the road-type
evidence of the valid mu. A cell whose valid mu agreed neither with its filter nor with a
standing alternative (weight below one half) is *in conflict* until a later mu agrees again.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.special import log_ndtr, ndtri

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def soft_bound_update(m: np.ndarray, P: np.ndarray, floor: np.ndarray, belief: np.ndarray,
                      columns: np.ndarray, bound: float, bound_variance: float, eps: float,
                      level: float = 0.05) -> int:
    """Fuse the bound ``bound`` (variance ``bound_variance``) into each particle's type
    ``columns[i]`` (-1: skip), in place on ``floor`` and ``belief`` (module doc); the floor is
    the bound's own ``level`` quantile, u - z s_u. Returns the number of cells whose floor rose."""
    rows = np.flatnonzero(columns >= 0)
    if rows.size == 0 or not math.isfinite(bound):
        return 0
    cols = columns[rows]
    f = floor[rows, cols]
    held = max(bound - float(ndtri(1.0 - level)) * math.sqrt(max(bound_variance, 0.0)), 0.0)
    rising = held > f
    rows, cols, f = rows[rising], cols[rising], f[rising]
    if rows.size == 0:
        return 0
    z = probability_above(m[rows, cols], P[rows, cols], f, belief[rows, cols], bound, max(bound_variance, 0.0))
    right = (1.0 - eps) * z
    floor[rows, cols] = held
    belief[rows, cols] = right / (right + eps) if eps > 0.0 else 1.0
    return int(rows.size)


def probability_above(mean: np.ndarray, variance: np.ndarray, floor: np.ndarray, belief: np.ndarray,
                      bound: float, bound_variance: float) -> np.ndarray:
    """Z = P(mu >= bound) of cells N(mean, variance) with a floor of belief pi: their floored
    part (on [floor, inf)) and their unfloored part (on [0, inf)), the bound known to
    +-sqrt(bound_variance)."""
    std = np.sqrt(variance)
    log_above = log_ndtr((mean - bound) / np.sqrt(variance + bound_variance))
    z_floored = np.exp(np.minimum(log_above - log_ndtr((mean - floor) / std), 0.0))
    z_free = np.exp(np.minimum(log_above - log_ndtr(mean / std), 0.0))
    return belief * z_floored + (1.0 - belief) * z_free


class MuHypotheses(NamedTuple):
    """Posterior weights of the explanations of a valid mu (rows updated: *same*, it agreed with
    the filter or with a standing alternative; *outlier* of the filter; the alternative's weight
    after it, changed or standing) and the total predictive log-likelihood of each row."""
    same: np.ndarray
    outlier: np.ndarray
    alternative: np.ndarray
    log_likelihood: np.ndarray


PROMOTE, DROP = 0.999, 1e-4     # the alternative replaces the filter / is forgotten at these weights


def robust_mu_update(state, rows: np.ndarray, cols: np.ndarray, prior_m: np.ndarray, prior_P: np.ndarray,
                     mean: np.ndarray, variance: np.ndarray, y: float, r: float,
                     eps: float, change: float, change_variance: float, outlier_range: float) -> MuHypotheses:
    """Turn the plain Kalman update already applied to cells (rows, cols) of ``state.m``,
    ``state.P`` (from ``prior_m``, ``prior_P``; predictive ``mean``, ``variance`` of y under
    *same*) into the update of the module doc, in place on the state's m, P, floor, belief and
    alternative (alt_m, alt_P, alt_w: (N, T) arrays)."""
    m, P, floor, belief = state.m, state.P, state.floor, state.belief
    same_m, same_P = m[rows, cols], P[rows, cols]
    log_same = log_normal(y, mean, variance)
    f, pi = floor[rows, cols], belief[rows, cols]
    floored = f > 0.0
    if floored.any():
        # the floors' belief under "same": the ratio of y's likelihood with and without the floor
        log_f = (log_ndtr((same_m - f) / np.sqrt(same_P)) - log_ndtr((prior_m - f) / np.sqrt(prior_P)))
        log_0 = log_ndtr(same_m / np.sqrt(same_P)) - log_ndtr(prior_m / np.sqrt(prior_P))
        kept = pi * np.exp(np.minimum(log_f - log_0, 700.0))
        pi_same = np.where(floored, kept / (kept + (1.0 - pi)), pi)
    else:
        pi_same = pi
    if eps <= 0.0 and change <= 0.0:
        belief[rows, cols] = pi_same
        ones = np.ones(rows.size)
        return MuHypotheses(ones, 0.0 * ones, 0.0 * ones, log_same)
    log_out = math.log(eps) - math.log(outlier_range) if eps > 0.0 else -np.inf
    a = state.alt_w[rows, cols]
    standing = a > 0.0
    # the filter's part: same or outlier (and, where no alternative stands, a change to open one)
    log_main = np.logaddexp(math.log(max(1.0 - eps - change, 1e-300)) + log_same, log_out)
    inflated = prior_P + change_variance
    log_change = (math.log(change) + log_normal(y, prior_m, inflated + r)) if change > 0.0 \
        else np.full(rows.size, -np.inf)
    alt_m, alt_P = state.alt_m[rows, cols], state.alt_P[rows, cols]
    log_alt_same = math.log(max(1.0 - eps, 1e-300)) + log_normal(y, alt_m, np.where(standing, alt_P, 1.0) + r)
    log_alt = np.where(standing, np.logaddexp(log_alt_same, log_out), -np.inf)
    with np.errstate(divide='ignore'):
        log_keep, log_a = np.log1p(-a), np.log(a)
    terms = np.stack([log_keep + log_main, log_keep + log_change, log_a + log_alt])
    top = terms.max(axis=0)
    total = top + np.log(np.exp(terms - top).sum(axis=0))
    main_w, opened_w, alt_w = np.exp(terms - total)
    # the filter: same and outlier, moment-matched
    q = np.exp(math.log(max(1.0 - eps - change, 1e-300)) + log_same - log_main)
    new_m = q * same_m + (1.0 - q) * prior_m
    m[rows, cols] = new_m
    P[rows, cols] = q * (same_P + (same_m - new_m) ** 2) + (1.0 - q) * (prior_P + (prior_m - new_m) ** 2)
    belief[rows, cols] = q * pi_same + (1.0 - q) * pi
    # the alternative: a standing one updated (its own same and outlier), or a new one opened
    # where the change now outweighs it (the standing one's weight then goes to the filter)
    alt_gain = alt_P / (alt_P + r)
    standing_m = alt_m + alt_gain * (y - alt_m)
    standing_P = alt_P * r / (alt_P + r)
    q_alt = np.exp(log_alt_same - np.where(standing, log_alt, 0.0))
    kept_m = q_alt * standing_m + (1.0 - q_alt) * alt_m
    kept_P = q_alt * (standing_P + (standing_m - kept_m) ** 2) + (1.0 - q_alt) * (alt_P + (alt_m - kept_m) ** 2)
    opened = opened_w > alt_w
    gain = inflated / (inflated + r)
    next_m = np.where(opened, prior_m + gain * (y - prior_m), kept_m)
    next_P = np.where(opened, inflated * r / (inflated + r), kept_P)
    weight = np.where(opened, opened_w, alt_w)
    active = weight >= DROP
    state.alt_m[rows, cols] = np.where(active, next_m, 0.0)
    state.alt_P[rows, cols] = np.where(active, next_P, 0.0)
    state.alt_w[rows, cols] = np.where(active, weight, 0.0)
    promote = weight >= PROMOTE
    if promote.any():
        pr, pc = rows[promote], cols[promote]
        m[pr, pc], P[pr, pc] = next_m[promote], next_P[promote]
        floor[pr, pc], belief[pr, pc] = 0.0, 1.0
        state.alt_m[pr, pc] = state.alt_P[pr, pc] = state.alt_w[pr, pc] = 0.0
    # y agreed with the filter or with a standing alternative (which it then confirms)
    agreed = main_w * q + np.where(standing, alt_w * q_alt, 0.0)
    return MuHypotheses(agreed, main_w * (1.0 - q), weight, total)


def log_normal(y: float, mean: np.ndarray, variance: np.ndarray) -> np.ndarray:
    """log N(y; mean, variance), elementwise."""
    return -0.5 * (y - mean) ** 2 / variance - 0.5 * np.log(variance) - _HALF_LOG_2PI
