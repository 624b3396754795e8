"""The posterior of a road type's mu: a Gaussian mixture over particles (eq. 17).

p(mu_j | y_1:k) = sum_i w_i N(mu_j | m_ij, P_ij), mixing proportions = importance weights.
All functions take weights (N,) and component means / variances (N, K) and work on K mixtures
at once (K = the road types).

Friction is never negative, and every excitation proves a lower bound: each component is a
Gaussian truncated at its own floor (0 to start with, raised by the fusion's lower bounds), and the
reported moments are those of the mixture of truncated Gaussians (:func:`truncated_mixture_moments`);
the reported lower quantile is that of the mixture of the same Gaussians censored at their floors
(the mass below a floor held on it, :func:`censored_component_quantiles`, fusion parameter
``lower_quantile``, default ``censored``) or, with ``truncated``, of the truncated mixture
(:func:`truncated_mixture_quantile`).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.special import log_ndtr, ndtr, ndtri, ndtri_exp

_SQRT2 = math.sqrt(2.0)
_SQRT2PI = math.sqrt(2.0 * math.pi)
_HALF_LOG_2PI = 0.5 * np.log(2.0 * np.pi)


def mixture_moments(weights: np.ndarray, means: np.ndarray, variances: np.ndarray):
    """Mean and variance of each of K mixtures (eq. 17): sum w m and sum w (P + (m - mean)^2)."""
    mean = weights @ means
    variance = weights @ (variances + (means - mean) ** 2)
    return mean, variance


def mixture_cdf(x: np.ndarray, weights: np.ndarray, means: np.ndarray, stds: np.ndarray) -> np.ndarray:
    """CDF of each of K mixtures at x (K,)."""
    return weights @ ndtr((x - means) / stds)


def mixture_quantile(level, weights: np.ndarray, means: np.ndarray, variances: np.ndarray,
                     tolerance: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures: bisection on the mixture CDF, accelerated.

    The quantile lies between the smallest and the largest component quantile (the mixture CDF
    is below ``level`` at the one and above it at the other). Each iteration evaluates the CDF
    (``ndtr``) at the current point of every mixture, shrinks its bracket like a bisection, and
    takes a Newton step (CDF slope = mixture density) when that stays inside the bracket and
    converges fast, the bisection midpoint otherwise: the bracket guarantees convergence, Newton
    makes it take a handful of iterations instead of thirty. All K mixtures are solved together;
    ``level`` is one probability or one per mixture (K,).
    """
    level = np.asarray(level, dtype=float)
    if not np.all((level > 0.0) & (level < 1.0)):
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    active = weights > 0.0
    if not active.any():
        raise ValueError('mixture has no positive weight')
    weights, means = weights[active], means[active]
    stds = np.sqrt(variances[active])
    component_quantiles = means + ndtri(level) * stds
    low = component_quantiles.min(axis=0)
    high = component_quantiles.max(axis=0)
    # start from the quantile of the moment-matched Gaussian: near the answer when the
    # components agree, which is most of the time
    mean, variance = mixture_moments(weights, means, stds ** 2)
    x = np.clip(mean + ndtri(level) * np.sqrt(variance), low, high)
    density_weights = weights[:, None] / (np.sqrt(2.0 * np.pi) * stds)
    older_step = previous_step = high - low
    for _ in range(max_iterations):
        z = (x - means) / stds
        excess = weights @ ndtr(z) - level
        below = excess < 0.0
        low = np.where(below, x, low)
        high = np.where(below, high, x)
        density = np.sum(density_weights * np.exp(-0.5 * z * z), axis=0)
        with np.errstate(divide='ignore', invalid='ignore'):
            newton = x - excess / density
        # Newton only inside the bracket and only while it converges fast (its step at most
        # half the step before last, as in rtsafe); a bisection otherwise.
        newton_ok = (np.isfinite(newton) & (newton >= low) & (newton <= high)
                     & (np.abs(newton - x) <= 0.5 * np.abs(older_step)))
        step = np.where(newton_ok, newton, 0.5 * (low + high)) - x
        x = x + step
        older_step, previous_step = previous_step, step
        if np.max(np.abs(step)) <= tolerance or np.max(high - low) <= tolerance:
            break
    return x



class TruncatedGaussians(NamedTuple):
    """Gaussians N(m, P) truncated to [floor, inf), elementwise: the parameters, what their
    moments and quantiles share (``stds`` sqrt(P), ``log_mass`` log Phi(-alpha), the log of the
    mass above the floor) and the truncated moments ``mean``, ``variance``."""
    means: np.ndarray
    variances: np.ndarray
    floors: np.ndarray
    stds: np.ndarray
    log_mass: np.ndarray
    mean: np.ndarray
    variance: np.ndarray


def truncated_gaussians(means, variances, floors) -> TruncatedGaussians:
    """N(m, P) truncated to [floor, inf), elementwise, and its moments:

        alpha = (floor - m) / sqrt(P),  lambda = phi(alpha) / (1 - Phi(alpha)),
        mean = m + sqrt(P) lambda,       variance = P (1 + alpha lambda - lambda^2).

    lambda in logs (stable far in the tail); the variance factor is kept >= 1e-3 (its closed form
    cancels for a floor many sigma above m, and a wider figure is the safe side).
    """
    std = np.sqrt(variances)
    alpha = (floors - means) / std
    log_mass = log_ndtr(-alpha)
    lam = np.exp(-0.5 * alpha * alpha - _HALF_LOG_2PI - log_mass)
    factor = np.minimum(np.maximum(1.0 + alpha * lam - lam * lam, 1e-3), 1.0)
    return TruncatedGaussians(means, variances, floors, std, log_mass, means + std * lam, variances * factor)


class BelievedComponents(NamedTuple):
    """Components whose evidence may be wrong (:mod:`.evidence`): component c is the mixture of its
    parts, (1 - a_c) belief_c N(m, P) on [floor_c, inf) + (1 - a_c)(1 - belief_c) N(m, P) on
    [0, inf) + a_c N(m_alt, P_alt) on [0, inf), a_c the weight of its changed-surface alternative.
    ``gaussians``: the C first parts, then every further part (the unfloored part of each
    component with a floor above 0 and a belief below 1, the alternative of each with a_c > 0);
    ``share`` (C,) the first parts' share of their component, ``sources`` and ``shares`` the
    further parts' component and share; ``mean``, ``variance`` (C,): each component's moments,
    all parts together."""
    gaussians: TruncatedGaussians
    mean: np.ndarray
    variance: np.ndarray
    share: np.ndarray
    sources: np.ndarray
    shares: np.ndarray


class BeliefLayout(NamedTuple):
    """What :class:`BelievedComponents` takes from everything but the components' variances P
    (which the random walk moves every step, while the rest changes only with an update): the
    C components' parts laid out, ``part_means`` and ``part_floors`` of every part (the C first
    parts, then the unfloored doubles, then the alternatives), ``doubled`` the components with a
    double, ``alt_variances`` the alternatives' variances; ``share``, ``sources``, ``shares`` as
    in :class:`BelievedComponents`; ``plain``: no component has a further part."""
    plain: bool
    part_means: np.ndarray
    part_floors: np.ndarray
    doubled: np.ndarray
    alt_variances: np.ndarray
    share: np.ndarray
    sources: np.ndarray
    shares: np.ndarray


def belief_layout(means, floors, beliefs, alt_means=None, alt_variances=None, alt_weights=None) -> BeliefLayout:
    """The :class:`BeliefLayout` of components with these (C,) parameters."""
    doubled_cells = (floors > 0.0) & (beliefs < 1.0)
    doubled = np.flatnonzero(doubled_cells)
    alternative = np.zeros(0, dtype=np.int64) if alt_weights is None else np.flatnonzero(alt_weights > 0.0)
    n = means.size
    if doubled.size == 0 and alternative.size == 0:
        return BeliefLayout(True, means, floors, doubled, np.zeros(0), np.ones(n),
                            np.zeros(0, dtype=np.int64), np.zeros(0))
    kept = np.ones(n) if alt_weights is None else 1.0 - alt_weights
    share = kept * np.where(doubled_cells, beliefs, 1.0)
    sources = np.concatenate([doubled, alternative])
    if alternative.size:
        part_means = np.concatenate([means, means[doubled], alt_means[alternative]])
        shares = np.concatenate([kept[doubled] * (1.0 - beliefs[doubled]), alt_weights[alternative]])
        alt_part_variances = alt_variances[alternative]
    else:
        part_means = np.concatenate([means, means[doubled]])
        shares = kept[doubled] * (1.0 - beliefs[doubled])
        alt_part_variances = np.zeros(0)
    part_floors = np.concatenate([floors, np.zeros(sources.size)])
    return BeliefLayout(False, part_means, part_floors, doubled, alt_part_variances, share, sources, shares)


def believed_from_layout(layout: BeliefLayout, variances) -> BelievedComponents:
    """The components of :class:`BelievedComponents` from their layout and (C,) variances."""
    if layout.plain:
        first = truncated_gaussians(layout.part_means, variances, layout.part_floors)
        return BelievedComponents(first, first.mean, first.variance, layout.share, layout.sources, layout.shares)
    n = variances.size
    share, sources, shares = layout.share, layout.sources, layout.shares
    # every part in one elementwise pass (the same floats as part by part), the doubles and the
    # alternatives on [0, inf)
    part_variances = np.concatenate([variances, variances[layout.doubled], layout.alt_variances])
    parts = truncated_gaussians(layout.part_means, part_variances, layout.part_floors)
    first_mean, first_variance = parts.mean[:n], parts.variance[:n]
    further_mean = parts.mean[n:]
    mean = share * first_mean + np.bincount(sources, weights=shares * further_mean, minlength=n)
    second = (share * (first_variance + first_mean ** 2)
              + np.bincount(sources, weights=shares * (parts.variance[n:] + further_mean ** 2), minlength=n))
    return BelievedComponents(parts, mean, np.maximum(second - mean ** 2, 0.0), share, sources, shares)


def believed_gaussians(means, variances, floors, beliefs, alt_means=None, alt_variances=None,
                       alt_weights=None) -> BelievedComponents:
    """The components of :class:`BelievedComponents` from their (C,) parameters."""
    return believed_from_layout(belief_layout(means, floors, beliefs, alt_means, alt_variances, alt_weights),
                                variances)


def believed_mixtures(believed: BelievedComponents, mixtures) -> list:
    """``mixtures`` ((components, weights) over the C components, as :func:`component_quantiles`
    takes them) over the parts of ``believed``: each component's weight split among its parts."""
    if believed.sources.size == 0:
        return mixtures
    n = believed.mean.size
    share = believed.share.tolist()
    sources, shares = believed.sources.tolist(), believed.shares.tolist()
    split = {}
    out = []
    for components, weights in mixtures:
        key = id(weights)
        if key not in split:
            parts = [w * b for w, b in zip(weights, share)]
            parts.extend(weights[c] * f for c, f in zip(sources, shares))
            split[key] = parts
        held = list(components) + [n + j for j, c in enumerate(sources) if c in components]
        out.append((held, split[key]))
    return out


def truncated_moments(means, variances, floors):
    """Mean and variance of N(m, P) truncated to [floor, inf), elementwise (:func:`truncated_gaussians`)."""
    gaussians = truncated_gaussians(means, variances, floors)
    return gaussians.mean, gaussians.variance


def truncated_mixture_moments(weights, means, variances, floors):
    """Mean and variance of each of K mixtures of truncated Gaussians sum_i w_i TN(m_i, P_i, f_i)."""
    mean, variance = truncated_moments(means, variances, floors)
    return mixture_moments(weights, mean, variance)


def _distinct_components(weights, means, variances, floors):
    """Each of K mixtures' distinct components (m, P, floor) and their summed weights, all K
    mixtures sorted in one pass (arrays (N, K) in).

    Resampling copies particles, and a particle's mu filter changes only when it fuses a
    measurement, so most of the N components of a road type are exact copies. Returns flat
    arrays (summed weights, m, P, floor) over all distinct components, mixture by mixture,
    and ``bounds`` (K + 1,): mixture k's are ``bounds[k]:bounds[k + 1]``."""
    n, k = means.shape
    order = np.lexsort((floors.T, variances.T, means.T))         # (K, N): each mixture's rows sorted
    mixture = np.arange(k)[:, None]
    m, P, f = means[order, mixture], variances[order, mixture], floors[order, mixture]
    new = np.ones((k, n), dtype=bool)
    new[:, 1:] = (m[:, 1:] != m[:, :-1]) | (P[:, 1:] != P[:, :-1]) | (f[:, 1:] != f[:, :-1])
    starts = np.flatnonzero(new)                                 # every mixture's row 0 starts one
    summed = np.add.reduceat(weights[order].ravel(), starts)
    bounds = np.searchsorted(starts, np.arange(k + 1) * n)
    return summed, m.ravel()[starts], P.ravel()[starts], f.ravel()[starts], bounds


def _shrunk_bracket(x: float, excess: float, density: float, low: float, high: float) -> tuple:
    """(low, high, Newton point) after evaluating a CDF at ``x``: the quantile lies above x where
    the CDF falls short of the level (``excess`` = CDF - level < 0), else at or below it; the
    Newton point x - excess / density (NaN without density) for the caller's safeguard."""
    if excess < 0.0:
        low = x
    else:
        high = x
    return low, high, (x - excess / density if density > 0.0 else math.nan)


def _truncated_quantile_of_one(level: float, level_z: float, w, m, s, f, log_mass, mean_t, var_t,
                               tolerance: float, max_iterations: int) -> float:
    """The level quantile of one mixture of two or more Gaussians truncated at their floors
    (scalar code: after merging copies a road type has a handful of components, too few for
    array calls); lists ``w``, ``m``, ``s`` (standard deviations), ``f``, ``log_mass`` = log
    Phi(-alpha) (the mass above the floor); ``mean_t``, ``var_t``: the components' truncated
    moments (arrays), for the starting point; ``level_z`` = ndtri(level).

    Everything in the upper-tail form and in logs, 1 - CDF_i(x) = Phi(-z) / Phi(-alpha_i): a floor
    many sigma above its mean (a lower bound above a valid mu that contradicts it) leaves a tiny
    mass Phi(-alpha) that a difference of CDFs near 1 would lose (it put the quantile ~37 sigma
    above the mean, far above the floor, instead of just above the floor)."""
    low = min(f)
    high = max(max(mi, fi) + 10.0 * si for mi, si, fi in zip(m, s, f))
    mean = float(np.dot(w, mean_t))
    variance = float(np.dot(w, var_t + (mean_t - mean) ** 2))
    x = min(max(mean + level_z * math.sqrt(variance), low), high)
    # the plain tail ratio (math.erfc, fast) while it is representable, the log form beyond
    components = [(wi, mi, si, fi, li, math.exp(li) if li > -600.0 else 0.0)
                  for wi, mi, si, fi, li in zip(w, m, s, f, log_mass)]
    older_step = previous_step = high - low
    for _ in range(max_iterations):
        cdf = density = 0.0
        for wi, mi, si, fi, li, qi in components:
            if x >= fi:
                z = (x - mi) / si
                tail = 0.5 * math.erfc(z / _SQRT2)
                if qi > 0.0 and tail > 1e-290:
                    ratio = tail / qi
                else:
                    ratio = math.exp(float(log_ndtr(-z)) - li)
                cdf += wi * (1.0 - min(ratio, 1.0))
                density += wi * math.exp(-0.5 * z * z - li) / (_SQRT2PI * si)
        low, high, newton = _shrunk_bracket(x, cdf - level, density, low, high)
        if math.isfinite(newton) and low <= newton <= high and abs(newton - x) <= 0.5 * abs(older_step):
            step = newton - x
        else:
            step = 0.5 * (low + high) - x
        x += step
        older_step, previous_step = previous_step, step
        if abs(step) <= tolerance or high - low <= tolerance:
            break
    return x


def component_moments(weights, means, variances, bounds):
    """Mean and variance of each of M mixtures given as flat arrays of their components, mixture
    j's being ``bounds[j]:bounds[j + 1]`` (every mixture non-empty, its weights summing to 1):
    eq. 17 per segment."""
    starts = bounds[:-1]
    mean = np.add.reduceat(weights * means, starts)
    spread = means - mean.repeat(bounds[1:] - bounds[:-1])      # the method: np.repeat's wrapper costs more
    return mean, np.add.reduceat(weights * (variances + spread * spread), starts)


def component_quantiles(level: float, gaussians: TruncatedGaussians, mixtures,
                        tolerance: float = 1e-10, max_iterations: int = 100) -> list[float]:
    """The ``level`` quantile of each of M mixtures of the truncated Gaussians ``gaussians``
    (arrays (C,), :func:`truncated_gaussians`): ``mixtures`` is (components, weights) per mixture,
    the indices of its components and a sequence of weights indexed by component (the mixture's
    components of zero weight are left out).

    A mixture of one component has the closed form Phi(-z) = (1 - level) Phi(-alpha), in logs,
    solved for every component at once; the others by :func:`_truncated_quantile_of_one`."""
    if not 0.0 < level < 1.0:
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    means, _, floors, stds, log_mass, mean_t, var_t = gaussians

    def alone():
        """each component's own quantile, the answer for a mixture of one"""
        return np.maximum(means + stds * -ndtri_exp(math.log1p(-level) + log_mass), floors).tolist()
    lists = []                             # the components' values as lists, once a mixture needs them

    def solve(held, weights):
        if not lists:
            lists.extend(((means.tolist(), stds.tolist(), floors.tolist(), log_mass.tolist()),
                          float(ndtri(level))))
        values, level_z = lists
        return _truncated_quantile_of_one(level, level_z, [weights[c] for c in held],
                                          *([v[c] for c in held] for v in values),
                                          mean_t[held], var_t[held], tolerance, max_iterations)
    return _each_mixture(mixtures, alone, solve)


def _each_mixture(mixtures, alone, solve) -> list[float]:
    """Per (components, weights) of ``mixtures``: the one component's own quantile ``alone()[c]``
    (``alone()``: every component's, worked out on the first mixture of one), or ``solve(held,
    weights)`` for a mixture of several (``held``: its components of positive weight)."""
    out = []
    solved = {}             # (components, their weights) -> quantile: a mixture asked for twice
    own = None
    for components, weights in mixtures:
        held = [c for c in components if weights[c] > 0.0]
        if not held:
            raise ValueError('mixture has no positive weight')
        if len(held) == 1:
            if own is None:
                own = alone()
            out.append(own[held[0]])
            continue
        # e.g. every particle's own type is one type: the own-type mixture is that type's
        key = (*held, *[weights[c] for c in held])
        quantile = solved.get(key)
        if quantile is None:
            quantile = solved[key] = solve(held, weights)
        out.append(quantile)
    return out


def _censored_quantile_of_one(level: float, w, m, s, f, tolerance: float, max_iterations: int) -> float:
    """The level quantile of one mixture of censored Gaussians: component i is N(m_i, s_i^2) with
    the mass below its floor f_i moved onto the floor, so CDF_i(x) = Phi((x - m_i) / s_i) for
    x >= f_i and 0 below. The mixture CDF jumps at each floor and is continuous between floors:
    the quantile is the first floor at which the CDF reaches ``level``, or lies in the open
    stretch before it (solved there by bisection with safeguarded Newton steps)."""
    # per component the factors each evaluation multiplies by, as the expressions
    # wi * 0.5 * erfc(..) and wi * exp(..) / (sqrt(2 pi) si) compute them (the same floats)
    terms = [(wi * 0.5, wi, mi, si, _SQRT2PI * si, fi) for wi, mi, si, fi in zip(w, m, s, f)]
    erfc, exp, isfinite = math.erfc, math.exp, math.isfinite

    def cdf_at(x):
        cdf = 0.0
        for half_w, _, mi, si, _, fi in terms:
            if x >= fi:
                cdf += half_w * erfc(-((x - mi) / si) / _SQRT2)
        return cdf

    low = -math.inf
    for floor in sorted(set(f)) + [math.inf]:
        if floor < math.inf and cdf_at(floor) < level:
            low = floor
            continue
        # the quantile lies in (low, floor]: the CDF is continuous below floor, with the components
        # whose floors are <= low; it reaches level before floor unless the jump at floor does it
        if low == -math.inf:
            return floor                    # the lowest floor already holds level (f >= 0: never -inf)
        high = floor if floor < math.inf else max(mi + 10.0 * si for _, _, mi, si, _, fi in terms if fi <= low)
        x_high = cdf_at(math.nextafter(floor, -math.inf)) if floor < math.inf else 1.0
        if x_high < level:
            return floor
        # on [low, floor) the CDF sums the components with fi <= low, in their order, and no other:
        # an evaluation there skips the floor tests (same sums); outside it (never, but for a
        # bracket shrunk to a float's width) every component is tested as above
        held = [(half_w, wi, mi, si, scale) for half_w, wi, mi, si, scale, fi in terms if fi <= low]
        start = low
        x = 0.5 * (low + high)
        for _ in range(max_iterations):
            cdf = density = 0.0
            if start <= x < floor:
                for half_w, wi, mi, si, scale in held:
                    z = (x - mi) / si
                    cdf += half_w * erfc(-z / _SQRT2)
                    density += wi * exp(-0.5 * z * z) / scale
            else:
                for half_w, wi, mi, si, scale, fi in terms:
                    if x >= fi:
                        z = (x - mi) / si
                        cdf += half_w * erfc(-z / _SQRT2)
                        density += wi * exp(-0.5 * z * z) / scale
            # the bracket shrunk and the safeguarded Newton step, as _shrunk_bracket and the
            # truncated solver take them
            excess = cdf - level
            if excess < 0.0:
                low = x
            else:
                high = x
            if density > 0.0:
                newton = x - excess / density
                step = newton - x if isfinite(newton) and low < newton < high else 0.5 * (low + high) - x
            else:
                step = 0.5 * (low + high) - x
            x += step
            if abs(step) <= tolerance or high - low <= tolerance:
                break
        return x
    raise AssertionError('unreachable: the CDF reaches every level below 1')


_NDTRI: dict = {}


def _ndtri_of(level: float) -> float:
    """float(ndtri(level)), worked out once per level (a step asks for one level every time)."""
    z = _NDTRI.get(level)
    if z is None:
        z = _NDTRI[level] = float(ndtri(level))
    return z


def censored_component_quantiles(level: float, gaussians: TruncatedGaussians, mixtures,
                                 tolerance: float = 1e-10, max_iterations: int = 100) -> list[float]:
    """As :func:`component_quantiles`, but of each component *censored* at its floor instead of
    truncated: the mass N(m, P) puts below the floor sits on the floor (``lower_quantile:
    censored``, friction_fusion README "The lower quantile next to a lower bound").

    A lower bound proves mu >= floor and nothing about how far above it mu lies; truncation
    spreads the mass below the floor over [floor, inf) in proportion to the Gaussian, which moves
    the quantile above the floor by what the prior's shape says, censoring moves that mass no
    further than the bound proves. One component: max(floor, m + sqrt(P) ndtri(level)); never
    above the truncated quantile."""
    if not 0.0 < level < 1.0:
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    means, floors, stds = gaussians.means, gaussians.floors, gaussians.stds

    def alone():
        return np.maximum(means + stds * _ndtri_of(level), floors).tolist()
    lists = []

    def solve(held, weights):
        if not lists:
            lists.extend((means.tolist(), stds.tolist(), floors.tolist()))
        return _censored_quantile_of_one(level, [weights[c] for c in held],
                                         *([v[c] for c in held] for v in lists),
                                         tolerance, max_iterations)
    return _each_mixture(mixtures, alone, solve)


def truncated_mixture_quantile(level: float, weights, means, variances, floors,
                               tolerance: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures of truncated Gaussians over N particles
    (arrays (N, K)).

    Component i's CDF is (Phi(z) - Phi(alpha_i)) / (1 - Phi(alpha_i)) above its floor, 0 below;
    the quantile lies between the lowest floor and the highest component mean + 10 sigma, so it
    is never below the lowest floor, hence never negative with floors >= 0. Per road type: the
    distinct components (copies merged), the closed form for one, otherwise a bracket shrunk as by
    bisection with safeguarded Newton steps (slope = the mixture density) from the moment-matched
    Gaussian's quantile (a handful of CDF evaluations). The fusion finds its distinct components from labels instead (:mod:`.components`) and calls
    :func:`component_quantiles` directly.
    """
    return _dense_mixture_quantile(component_quantiles, level, weights, means, variances, floors,
                                   tolerance, max_iterations)


def censored_mixture_quantile(level: float, weights, means, variances, floors,
                              tolerance: float = 1e-10, max_iterations: int = 100) -> np.ndarray:
    """The ``level`` quantile of each of K mixtures of Gaussians censored at their floors over N
    particles (arrays (N, K)): :func:`truncated_mixture_quantile`'s counterpart for
    ``lower_quantile: censored`` (:func:`censored_component_quantiles`)."""
    return _dense_mixture_quantile(censored_component_quantiles, level, weights, means, variances, floors,
                                   tolerance, max_iterations)


def _dense_mixture_quantile(quantiles, level: float, weights, means, variances, floors,
                            tolerance: float, max_iterations: int) -> np.ndarray:
    """``quantiles`` (:func:`component_quantiles` or :func:`censored_component_quantiles`) of each
    of K mixtures over N particles (arrays (N, K)), their distinct components found by sorting."""
    if not 0.0 < level < 1.0:
        raise ValueError(f'quantile level must be in (0, 1), got {level}')
    active = weights > 0.0
    if not active.any():
        raise ValueError('mixture has no positive weight')
    if not active.all():
        weights, means, variances, floors = weights[active], means[active], variances[active], floors[active]
    summed, m, P, f, bounds = _distinct_components(weights, means, variances, floors)
    gaussians = truncated_gaussians(m, P, f)
    weights = summed.tolist()
    mixtures = [(range(start, stop), weights) for start, stop in zip(bounds[:-1], bounds[1:])]
    return np.array(quantiles(level, gaussians, mixtures, tolerance, max_iterations))
