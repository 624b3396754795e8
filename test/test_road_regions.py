"""Regions that keep their identity (docs/road-regions.md): the sensor's common-mode gain shared
by every region, each trained region's own motion anchored to its calibration, births gated on
a group of measurements, a born type that goes singular refused, and the filter's entry point
for a per-particle likelihood from outside.

Seeded, plain NumPy, no ROS; synthetic road-sensor sequences drawn from the bundled model's
regions (trained on bags/calibration).
"""
from __future__ import annotations

import numpy as np
import pytest

from road_classifier.birth_gate import GroupGate
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

PARAMS = load_params(default_params_path())
MEANS = np.asarray(PARAMS['region_means'])                  # dry, wet, snow, ice
COVS = np.asarray(PARAMS['region_covariances'])
WET, ICE = 1, 3
# between wet and ice, a Mahalanobis distance of 3.1 from wet's region (black ice)
_direction = MEANS[ICE] - MEANS[WET]
_step = np.sqrt(_direction @ np.linalg.solve(COVS[WET], _direction))
BETWEEN = MEANS[WET] + 3.1 / _step * _direction


def sequence(segments, seed, gain=None):
    """(values (k, 3), truth type per step) of [(type index or a (3,) mean, steps)], drawn with
    the trained covariance (wet's for a mean); ``gain`` (k, 3) multiplies every measurement."""
    rng = np.random.default_rng(seed)
    values, truth = [], []
    for surface, steps in segments:
        if np.ndim(surface) == 0:
            mean, cov, label = MEANS[surface], COVS[surface], surface + 1
        else:
            mean, cov, label = np.asarray(surface), COVS[WET], -1
        values.append(rng.multivariate_normal(mean, cov, size=steps))
        truth += [label] * steps
    values = np.concatenate(values)
    if gain is not None:
        values = values * gain
    return values, np.array(truth)


def make(seed, particles=50, **overrides):
    return RBMCDAFilter.from_params(PARAMS, n_particles=particles,
                                    rng=np.random.default_rng(seed), keep_history=False,
                                    **overrides)


def test_a_sensor_gain_drifting_up_ten_percent_in_100_s_is_tracked_by_the_common_mode():
    segments = [(t, 100) for t in (0, 1, 2, 3, 1, 0, 3, 2, 1, 0, 2, 3, 0, 1, 3, 2, 0, 1, 2, 3)]
    steps = sum(n for _, n in segments)                     # 2000 steps: 100 s at 20 Hz
    final = np.array([1.08, 1.10, 1.09])
    gain = 1.0 + np.linspace(0.0, 1.0, steps)[:, None] * (final - 1.0)
    values, truth = sequence(segments, seed=5, gain=gain)
    filt = make(5)
    types = np.array([filt.step(y).road_type for y in values])
    wrong = types != truth
    assert wrong.mean() <= 0.02                               # 1.2 % measured
    assert wrong[-500:].mean() <= 0.02                        # at the largest drift too
    # most of the drift is the common gain's (1.057 measured); the regions' own motion the rest
    assert 1.045 < filt.common.weighted(filt.weights) < final.max()
    assert filt.births.confirmed_births == 0


def test_a_surface_near_wet_does_not_move_wet_region_and_is_born():
    values, truth = sequence([(WET, 200), (BETWEEN, 600), (WET, 200)], seed=2)
    R_inv = np.linalg.inv(COVS[WET])

    def wet_shift(filt):
        results = [filt.step(y) for y in values]
        shift = results[799].means[WET] - results[199].means[WET]
        return float(np.sqrt(shift @ R_inv @ shift)), np.array([r.road_type for r in results])

    shift, types = wet_shift(make(2))
    assert shift < 0.5                                        # of wet's standard deviations
    assert np.mean(types[400:800] == 5) >= 0.9                # the surface is a type of its own
    assert np.mean(types[800:] == WET + 1) >= 0.95            # and wet is wet again at once
    # the model without identity (a free random walk, no common mode, no births) is dragged
    old_shift, old_types = wet_shift(make(2, region_reversion_time=0.0, common_mode=False,
                                          birth_probability=0.0))
    assert old_shift > 1.0 and np.mean(old_types[400:800] == WET + 1) >= 0.9


def test_the_group_gate_opens_on_a_group_no_region_explains_and_not_at_a_change():
    gate = GroupGate(3, window=10, gate=16.27)               # chi2_3 0.999
    rng = np.random.default_rng(0)
    whitening = np.eye(3) / 0.04                              # one region N(m, 0.04² I) per row
    regions = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.62]])   # 3 standard deviations apart
    whitened = regions @ whitening.T
    stack = np.vstack([whitening, whitening])

    def run(means):
        opened, kept = [], []
        for mean in means:
            y = mean + 0.04 * rng.standard_normal(3)
            is_open, keep = gate.test(y, whitened, stack, 1.0)
            gate.commit(y, keep, is_open)
            opened.append(is_open)
            kept.append(keep)
        return np.array(opened), np.array(kept)

    # a change from one region to the other: each half of a window is mostly one of them
    at_change, kept = run([regions[0]] * 30 + [regions[1]] * 30)
    assert at_change.sum() <= 1 and kept.mean() >= 0.95
    # 3 standard deviations from the first region, away from the second: most measurements lie
    # inside the first region's 99.9 % ellipsoid (the others open the single gate), the
    # group of those inside does not
    beside, kept = run([regions[0] + [0.0, 0.12, 0.0]] * 60)
    assert kept.mean() >= 0.6
    assert beside[kept][10:].mean() >= 0.95
    assert gate.opened == at_change.sum() + beside.sum()


def test_apply_log_factor_multiplies_the_weights_before_the_next_resampling_decision():
    values, _ = sequence([(WET, 30)], seed=1)
    filt = make(1, particles=20)
    for y in values[:10]:
        filt.step(y)
    before = filt.weights.copy()
    evidence = filt.log_evidence
    factor = np.zeros(20)
    factor[7], factor[3] = 2.0, np.nan                        # NaN: no weight
    total = filt.apply_log_factor(factor)
    expected = before * np.exp(np.nan_to_num(factor, nan=-np.inf))
    assert total == pytest.approx(np.log(expected.sum()), abs=1e-12)
    assert filt.weights == pytest.approx(expected / expected.sum(), abs=1e-12)
    assert filt.weights[3] == 0.0
    assert filt.log_evidence == pytest.approx(evidence + total, abs=1e-12)
    # all the weight on one particle: the next step resamples, every particle its copy
    filt.apply_log_factor(np.where(np.arange(20) == 11, 0.0, -np.inf))
    result = filt.step(values[10])
    assert result.resampled and np.all(result.ancestors == 11)
    # refused, the filter unchanged
    state = (filt.logw.copy(), filt.weights.copy(), filt.log_evidence)
    for bad, match in ((np.zeros(3), 'shape'), (np.full(20, -np.inf), 'no particle'),
                       (np.full(20, np.inf), r'\+inf')):
        with pytest.raises(ValueError, match=match):
            filt.apply_log_factor(bad)
    assert np.array_equal(filt.logw, state[0]) and np.array_equal(filt.weights, state[1])
    assert filt.log_evidence == state[2]


def test_a_born_type_that_goes_singular_is_a_counted_rejection_and_nothing_else_changes():
    far = np.array([0.15, 0.80, 0.95])                        # far from every region: born
    values, _ = sequence([(WET, 20), (far, 30)], seed=3)
    filt, twin = make(3, particles=30), make(3, particles=30)
    births = filt.births
    k = 0
    while not (births.birth_step >= 0).any():                 # up to the first tentative birth
        filt.step(values[k])
        twin.step(values[k])
        k += 1
    assert 20 < k < 30 and births.rejected_births == 0
    # a slot's variance made zero by its next update (a singular born region)
    regions = filt.regions
    propose = regions.propose

    def singular(source, particles, components, y, noise_state):
        block, changes = propose(source, particles, components, y, noise_state)
        block[regions.d:, components >= births.C] = 0.0
        return block, changes
    regions.propose = singular
    result = filt.step(values[k])
    regions.propose = propose
    twin_result = twin.step(values[k])
    assert births.rejected_births >= 1 and (twin.births.birth_step >= 0).any()
    assert not (births.birth_step == k).any() and births.count[births.birth_step < 0].sum() == 0
    # the trained regions, the weights and the draws as without the failure
    assert np.array_equal(filt.m[:, :births.C], twin.m[:, :births.C])
    assert np.array_equal(result.weights, twin_result.weights)
    for y in values[k + 1:]:
        assert np.isfinite(filt.step(y).probabilities).all()
    assert not regions.singular(np.arange(regions.C * regions.n)).any()


def test_one_type_with_mean_reversion_is_an_exact_kalman_filter_in_both_representations():
    """x_k = μ + a (x_{k-1} - μ) + w, w ~ N(0, ((1 - a²) σ_m² + q) I): per particle the Kalman
    filter of that model (eigenbasis form); the full form, with a VB prior so strong that R
    stays the trained one, equal to it."""
    R = np.array([[0.02, 0.005, 0.0], [0.005, 0.03, 0.004], [0.0, 0.004, 0.01]])
    mu = np.array([0.3, 0.5, 0.7])
    params = {'type_names': ['t1'], 'dimension': 3, 'region_means': mu.tolist(),
              'region_covariances': R.ravel().tolist(), 'measurement_volume': 1.0,
              'clutter_probability': 0.0, 'process_noise': 1e-4, 'initial_mean_variance': 0.05,
              'birth_probability': 0.0, 'common_mode': False, 'region_reversion_time': 0.5,
              'region_motion_std': 0.1}
    ys = np.random.default_rng(4).multivariate_normal(mu + 0.4, R, size=30)
    filters = {model: RBMCDAFilter.from_params(params, n_particles=3, noise_model=model,
                                               rng=np.random.default_rng(0),
                                               vb_prior_strength=1e9, vb_forgetting=1.0)
               for model in ('fixed', 'vb-full')}
    a = np.exp(-1.0 / (0.5 * 20.0))
    c = (1 - a * a) * 0.1 ** 2 + 1e-4
    m, P = mu.copy(), 0.05 * np.eye(3)
    evidence = 0.0
    for y in ys:
        m, P = mu + a * (m - mu), a * a * P + c * np.eye(3)
        S = P + R
        residual = y - m
        evidence += -0.5 * (residual @ np.linalg.solve(S, residual)
                            + np.linalg.slogdet(2 * np.pi * S)[1])
        K = P @ np.linalg.inv(S)
        m, P = m + K @ residual, P - K @ S @ K.T
        for filt in filters.values():
            filt.step(y)
    fixed = filters['fixed']
    np.testing.assert_allclose(fixed.m[:, 0], np.broadcast_to(m, (3, 3)), atol=1e-12)
    np.testing.assert_allclose(fixed.P[:, 0], np.broadcast_to(P, (3, 3, 3)), atol=1e-12)
    assert fixed.log_evidence == pytest.approx(evidence, abs=1e-9)
    np.testing.assert_allclose(filters['vb-full'].m[:, 0], fixed.m[:, 0], atol=1e-6)
    # the mean was pulled only part of the way to the measurements' 0.4 offset
    assert 0.1 < float(np.mean(m - mu)) < 0.39


def test_the_step_that_skips_unused_slots_equals_the_full_step(monkeypatch):
    """The likelihood of born-type slots no particle uses is not computed (births.py
    ``components_in_use``); the filter's draws, weights, regions and evidence are those of the
    full computation, bit for bit."""
    from road_classifier.births import Births
    far = np.array([0.15, 0.80, 0.95])
    values, _ = sequence([(WET, 60), (BETWEEN, 200), (far, 60), (WET, 60)], seed=7)

    def run():
        filt = make(7, particles=30)
        results = [filt.step(y) for y in values]
        return filt, np.array([r.weights for r in results]), [r.road_type for r in results]
    skipped = run()
    monkeypatch.setattr(Births, 'components_in_use', lambda self: self.C + self.B)
    full = run()
    assert len(skipped[0].type_names) >= 5                      # births happened on the way
    assert np.array_equal(skipped[1], full[1]) and skipped[2] == full[2]
    assert np.array_equal(skipped[0].m, full[0].m)
    assert skipped[0].log_evidence == full[0].log_evidence
