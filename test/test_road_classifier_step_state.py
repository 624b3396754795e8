"""What the classifier's step keeps between steps instead of recomputing: the births' summaries
of their slots (births.py ``_SlotSummary``), kept until the slots change, the type prior
renormalised over the types in use only, and the group gate's window read as slices of a doubled
ring (birth_gate.py). Each is checked against the quantity recomputed from scratch on every step
of a seeded drive; and the log-likelihood over whole rows (regions.py) against that of the
components in use alone.

Plain NumPy, no ROS.
"""
from __future__ import annotations

import numpy as np

from road_classifier.birth_gate import GroupGate
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

PARAMS = load_params(default_params_path())
MEANS = np.asarray(PARAMS['region_means'])
COVS = np.asarray(PARAMS['region_covariances'])


def test_the_slot_summaries_follow_every_change_of_the_slots():
    """Births, deaths, namings and resampling all change the slots; after every step the kept
    summary equals the one computed from the slot arrays."""
    rng = np.random.default_rng(5)
    far = np.array([0.15, 0.80, 0.95])           # a surface no trained region explains
    values = np.concatenate([
        rng.multivariate_normal(MEANS[1], COVS[1], size=80),
        rng.multivariate_normal(far, COVS[1], size=60),
        rng.multivariate_normal(MEANS[0], COVS[0], size=60),
        rng.uniform(0.0, 1.0, size=(30, 3)),                 # clutter: tentative births
        rng.multivariate_normal(MEANS[2], COVS[2], size=60)])
    filt = RBMCDAFilter.from_params(PARAMS, n_particles=30, rng=np.random.default_rng(5),
                                    keep_history=False)
    births = filt.births
    resampled = no_slot = 0
    for y in values:
        log_prior = filt.prior.log_prior(filt.prior_state, filt.k, filt.n)
        expected = renormalised(log_prior, births)
        no_slot += not births._slots().any_active
        assert np.array_equal(births.log_type_prior(log_prior), expected)
        resampled += filt.step(y).resampled
        summary = births._slots()
        free = births.birth_step < 0
        active_columns = np.flatnonzero((~free).any(axis=0))
        last = int(active_columns[-1]) if active_columns.size else -1
        assert summary.in_use == births.C + min(births.B, last + 2)
        assert np.array_equal(summary.any_free, free.any(axis=1))
        has_free = free.any(axis=1)
        assert np.array_equal(summary.first_free[has_free], free.argmax(axis=1)[has_free])
        assert summary.pending == bool(((~free) & (births.type_id == 0)).any())
        assert summary.any_active == bool((~free).any())
        pending = ~free & (births.type_id == 0)
        if summary.pending:
            assert summary.first_pending_birth == births.birth_step[pending].min()
        assert births._candidates in (None, bool((births.confirmed & pending).any()))
    # the drive went through every kind of change, and had steps with no slot in use
    assert births.confirmed_births >= 1 and births.deaths >= 1 and resampled >= 1
    assert 0 < no_slot < len(values)


def renormalised(log_prior: np.ndarray, births) -> np.ndarray:
    """The births' type prior from scratch over all T+B types: (N, T+B) renormalised over each
    particle's active types (summed along each particle's row), times (1 - p_c - p_b) /
    (1 - p_c), free slots -inf."""
    prior = np.array(log_prior.T)                                     # (T+B, N)
    prior[births.T:][(births.birth_step < 0).T] = -np.inf
    top = prior.max(axis=0)
    by_particle = np.ascontiguousarray(np.exp(prior - top).T)         # (N, T+B)
    norm = np.log(by_particle.sum(axis=1)) + top - births.log_keep
    return (prior - norm).T


def test_the_group_window_halves_are_the_window_in_chronological_order():
    """The gate's (open, keep) and window centre on every step equal a plain list of the kept
    measurements, halved oldest and newest."""
    d, window = 3, 10
    gate = GroupGate(d, window, 16.27)
    whitening = np.eye(d)                                    # one region at the origin
    means = np.zeros((1, d))
    rng = np.random.default_rng(2)
    # near the region (explained), then 2.5 from it (each inside its ellipsoid, the group not)
    segments = [np.zeros(d), np.array([2.5, 0.0, 0.0]), np.zeros(d), np.array([0.0, 2.5, 0.0]),
                np.array([9.0, 0.0, 0.0]), np.zeros(d)]
    values = np.concatenate([centre + rng.normal(0.0, 0.3, size=(25, d)) for centre in segments])
    kept, opened = [], []
    for y in values:
        is_open, keep = gate.test(y, means, whitening, 1.0)
        expect_keep = float(np.sum(y * y)) <= 16.27
        expect_open = False
        if expect_keep and len(kept) >= window - 1:
            recent = np.array(kept[-(window - 1):])
            h = window // 2
            oldest = recent[:h].mean(axis=0)
            newest = (recent[window - 1 - (h - 1):].sum(axis=0) + y) / h
            expect_open = min(oldest @ oldest, newest @ newest) * h > 16.27
        assert (is_open, keep) == (expect_open, expect_keep)
        if len(kept) >= window - 1:
            assert np.allclose(gate.centre(), np.mean(kept[-(window - 1):], axis=0),
                               rtol=0, atol=1e-12)
        gate.commit(y, keep, is_open)
        if keep:
            kept.append(y)
        opened.append(is_open)
    assert any(opened) and not all(opened) and gate.opened == sum(opened)


def test_the_log_likelihood_over_whole_rows_equals_that_of_the_components_in_use():
    """regions.py computes every component while those beyond the ones in use are few
    (``CONTIGUOUS_EXTRA``): on every step of a drive with births the log-likelihood, S and the
    innovation of the components in use, and the -inf after them, are those of the computation
    over the components in use alone, for both noise models of the eigenbasis."""
    from road_classifier import regions as regions_module
    rng = np.random.default_rng(3)
    far = np.array([0.15, 0.80, 0.95])
    values = np.concatenate([rng.multivariate_normal(MEANS[1], COVS[1], size=40),
                             rng.multivariate_normal(far, COVS[1], size=40),
                             rng.multivariate_normal(MEANS[0], COVS[0], size=40)])
    for noise in ('fixed', 'fixed+scale'):
        filt = RBMCDAFilter.from_params(PARAMS, n_particles=30, rng=np.random.default_rng(3),
                                        keep_history=False, noise_model=noise)
        regions, n = filt.regions, filt.n
        in_use_seen = set()
        for y in values:
            K = filt.births.components_in_use()
            in_use_seen.add(K)
            calibrated, _ = filt.common.calibrated(y)
            spread = filt.common.spread()
            results, saved = [], regions_module.CONTIGUOUS_EXTRA
            for extra in (0, 1 << 30):              # the first K components, then whole rows
                regions_module.CONTIGUOUS_EXTRA = extra
                try:
                    log_lik = regions.log_likelihood(calibrated, filt.noise_state, spread, K)
                    work = regions._rows[1]
                    results.append((log_lik.copy(), work.s[:, :K * n].copy(),
                                    work.residual[:, :K * n].copy(),
                                    work.state.copy()))
                finally:
                    regions_module.CONTIGUOUS_EXTRA = saved
            for first, second in zip(*results):
                assert np.array_equal(first, second)
            assert np.all(np.isneginf(results[0][0][K:]))
            filt.step(y)
        assert len(in_use_seen) > 1, noise      # some steps with a slot in use
