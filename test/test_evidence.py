"""Evidence that may be wrong (friction_fusion.fusion.evidence): soft lower bounds with their odds
of being wrong, and valid mu explained as this type's mu, a wrong fit or a changed surface."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from fusion_drives import MS, one_type_drive

BOUND = {'mu_lower_bound_valid': True, 'excitation_start_ns': 700 * MS, 'excitation_end_ns': 1000 * MS}


def _valid(mu, std=0.027):
    return {'mu': mu, 'mu_variance': std ** 2, 'mu_valid': True}


def test_soft_bound_belief_is_the_posterior_odds_of_the_bound():
    """pi = (1 - eps) Z / ((1 - eps) Z + eps), Z = P(mu >= u) under the cell: an ice prior
    0.10 +- 0.04 finds a bound of 0.15 unlikely (pi 0.84), one of 0.377 (a torque fault's) all but
    impossible; a bound below the floor changes nothing."""
    from friction_fusion.fusion.evidence import soft_bound_update
    for bound, variance in ((0.15, 0.0), (0.377, 0.0), (0.06, 0.01 ** 2)):
        m, P = np.array([[0.1]]), np.array([[0.0016]])
        floor, belief = np.zeros((1, 1)), np.ones((1, 1))
        assert soft_bound_update(m, P, floor, belief, np.array([0]), bound, variance, 0.02) == 1
        z = norm.sf((bound - 0.1) / np.sqrt(0.0016 + variance)) / norm.cdf(0.1 / 0.04)
        assert floor[0, 0] == pytest.approx(max(bound - norm.ppf(0.95) * np.sqrt(variance), 0.0))
        assert belief[0, 0] == pytest.approx(0.98 * z / (0.98 * z + 0.02), rel=1e-9)
        assert soft_bound_update(m, P, floor, belief, np.array([0]), floor[0, 0] - 0.01, 0.0, 0.02) == 0
    assert belief[0, 0] > 0.97                 # a plausible bound keeps nearly all its strength
    m, P, floor, belief = np.array([[0.1]]), np.array([[0.0016]]), np.zeros((1, 1)), np.ones((1, 1))
    soft_bound_update(m, P, floor, belief, np.array([0]), 0.377, 0.0, 0.02)
    assert belief[0, 0] < 1e-6


def test_a_wrong_bound_on_ice_does_not_pin_its_quantile():
    """A torque fault's bound of 0.377 on ice (truth 0.10): the published quantile stays the prior's
    (0.1 - 1.645 x 0.04), not the bound."""
    from friction_fusion.fusion import FusionParameters
    estimate, counters = one_type_drive(FusionParameters(), 4, 2.0, {100: {**BOUND, 'mu_lower_bound': 0.377}})
    assert counters['lower_bounds_fused'] == 1
    assert estimate['mu_lower_quantile'] == pytest.approx(0.1 - 1.645 * 0.04, abs=0.003)
    hard, _ = one_type_drive(FusionParameters(bound_outlier_probability=0.0), 4, 2.0,
                             {100: {**BOUND, 'mu_lower_bound': 0.377}})
    assert hard['mu_lower_quantile'] == pytest.approx(0.377)          # a certain bound would pin it


def test_a_valid_mu_below_a_bound_weakens_it_and_a_consistent_one_keeps_it():
    """Dry's episode bound 0.551, then a valid mu 0.186 +- 0.027 measured on another surface the
    classifier took for dry: the bound's belief goes, the quantile is no longer held at it (the
    valid mu, 2 sigma below dry's broad prior, keeps a 7 % chance of being a wrong fit: the
    quantile covers the prior's lower tail too). A valid mu of 0.6 +- 0.03 agrees with the bound:
    the quantile stays at it."""
    from friction_fusion.fusion import FusionParameters
    low, _ = one_type_drive(FusionParameters(), 1, 3.0,
                            {100: {**BOUND, 'mu_lower_bound': 0.551}, 200: _valid(0.186)})
    assert low['mu'] < 0.4
    assert low['mu_lower_quantile'] < 0.186
    high, _ = one_type_drive(FusionParameters(), 1, 3.0,
                             {100: {**BOUND, 'mu_lower_bound': 0.551}, 200: _valid(0.6, 0.03)})
    assert 0.549 <= high['mu_lower_quantile'] <= 0.56


def test_with_zero_odds_the_robust_update_is_the_kalman_update():
    """eps_mu = h = 0: the three-hypothesis update of random cells equals the Kalman update exactly."""
    from friction_fusion.fusion import FusionParameters, FusionPipeline, kalman
    rng = np.random.default_rng(3)
    params = FusionParameters(mu_outlier_probability=0.0, surface_change_probability=0.0)
    pipeline = FusionPipeline(params)
    fusion = pipeline.fusion
    fusion._reinitialise(6)
    fusion.m[:] = rng.uniform(0.1, 1.2, fusion.m.shape)
    fusion.P[:] = rng.uniform(0.001, 0.05, fusion.P.shape)
    fusion.known = fusion.road_type = rng.integers(1, 5, 6)
    m, P = fusion.m.copy(), fusion.P.copy()
    fusion.time_ns = 0
    fusion.fuse_measurement(0, 0.42, 0.003)
    kalman.update(m, P, fusion.known - 1, 0.42, 0.003)
    np.testing.assert_allclose(fusion.m, m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(fusion.P, P, rtol=0, atol=1e-15)


def test_an_outlier_moves_nothing_and_a_changed_surface_is_adopted():
    """Wet learnt at 0.75 from four valid mu, then 0.15 (a wet road frozen, or a wrong fit): the
    filter stays at 0.75, the changed-surface alternative opens beside it, the type is in conflict
    and the quantile covers the alternative. A second 0.15 confirms the change: wet becomes 0.15.
    A consistent mu then clears the conflict."""
    from friction_fusion.fusion import FusionParameters
    learnt = {100 * k: _valid(0.75 + 0.01 * (-1) ** k) for k in range(1, 5)}
    one, c1 = one_type_drive(FusionParameters(), 2, 6.0, {**learnt, 550: _valid(0.15)})
    assert one['type_mu'][1] == pytest.approx(0.5, abs=0.35)          # the mixture of both readings
    assert one['evidence_conflict'] and c1['mu_conflicts'] == 1 and c1['types_in_conflict'] == 'wet_tarmac'
    assert one['mu_lower_quantile'] < 0.15                              # covers the new reading
    two, c2 = one_type_drive(FusionParameters(), 2, 7.0, {**learnt, 550: _valid(0.15), 650: _valid(0.16)})
    assert two['type_mu'][1] == pytest.approx(0.155, abs=0.02)
    assert 0.08 < two['mu_lower_quantile'] < 0.15
    three, c3 = one_type_drive(FusionParameters(), 2, 8.0, {**learnt, 550: _valid(0.15), 650: _valid(0.16),
                                                             750: _valid(0.155)})
    assert not three['evidence_conflict'] and c3['types_in_conflict'] == ''
    alone, c4 = one_type_drive(FusionParameters(), 2, 6.0, {**learnt, 550: _valid(0.76)})
    assert c4['mu_conflicts'] == 0 and alone['type_mu'][1] == pytest.approx(0.75, abs=0.02)


def test_believed_quantile_equals_a_numerical_inverse_of_its_cdf():
    """Seeded random components with uncertain floors and changed-surface alternatives: the censored
    quantile of the mixture of their parts equals the smallest x whose CDF reaches 0.05 on a grid."""
    from friction_fusion.fusion.mixture import believed_gaussians, believed_mixtures, censored_component_quantiles
    rng = np.random.default_rng(11)
    grid = np.linspace(0.0, 3.0, 60_001)
    for _ in range(30):
        k = int(rng.integers(1, 4))
        m, s = rng.uniform(0.05, 1.3, k), rng.uniform(0.01, 0.3, k)
        f = np.where(rng.random(k) < 0.7, np.clip(m + rng.normal(0.0, 1.0, k) * s, 0.0, None), 0.0)
        belief = np.where(rng.random(k) < 0.5, rng.uniform(0.5, 1.0, k), 1.0)
        alt_w = np.where(rng.random(k) < 0.4, rng.uniform(0.01, 0.9, k), 0.0)
        alt_m, alt_s = rng.uniform(0.05, 1.3, k), rng.uniform(0.01, 0.2, k)
        w = rng.dirichlet(np.ones(k))
        believed = believed_gaussians(m, s * s, f, belief, alt_m, alt_s * alt_s, alt_w)
        (q,) = censored_component_quantiles(0.05, believed.gaussians,
                                            believed_mixtures(believed, [(range(k), w.tolist())]))
        g = grid[:, None]
        floored = np.where(f > 0, belief, 1.0)
        cdf = (w * (1 - alt_w) * (floored * norm.cdf((g - m) / s) * (g >= f)
                                  + (1 - floored) * norm.cdf((g - m) / s))
               + w * alt_w * norm.cdf((g - alt_m) / alt_s)).sum(axis=1)
        assert q == pytest.approx(grid[np.argmax(cdf >= 0.05)], abs=6e-5)
        assert np.isfinite((w * believed.mean).sum()) and believed.variance.min() >= 0.0
