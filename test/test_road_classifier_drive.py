"""A simulated drive like the paper's section 3: dry, wet, snow and ice concatenated (1250
road measurements each, 2 % clutter), dry and wet overlapping. The model is trained from a
separate labelled calibration sample, as `road_classifier train` does; N = 100 particles."""
from __future__ import annotations

import numpy as np
import pytest

from road_classifier.rbmcda import RBMCDAFilter
from road_classifier.train import fit_road_model

MEANS = np.array([[0.60, 0.55, 0.50], [0.53, 0.52, 0.42], [0.95, 0.88, 0.80], [0.28, 0.40, 0.18]])
STDS = np.array([[0.040] * 3, [0.045, 0.045, 0.040], [0.035] * 3, [0.030] * 3])
CORRELATION = (0.6, 0.7, 0.5, 0.4)
NAMES = ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']


def covariance(j):
    corr = np.full((3, 3), CORRELATION[j])
    np.fill_diagonal(corr, 1.0)
    return corr * np.outer(STDS[j], STDS[j])


def simulate(truth, rng, clutter_rate=0.02):
    values = np.array([rng.multivariate_normal(MEANS[t - 1], covariance(t - 1)) for t in truth])
    clutter = rng.random(len(truth)) < clutter_rate
    low, high = (MEANS - 4 * STDS).min(0) - 0.05, (MEANS + 4 * STDS).max(0) + 0.05
    values[clutter] = low + (high - low) * rng.random((clutter.sum(), 3))
    return values, clutter


@pytest.fixture(scope='module')
def drive():
    rng = np.random.default_rng(2024)
    calib_truth = np.repeat([1, 2, 3, 4], 400)
    calib, calib_clutter = simulate(calib_truth, rng)
    params = fit_road_model(calib[~calib_clutter], calib_truth[~calib_clutter], NAMES)
    truth = np.repeat([1, 2, 3, 4], 1250)
    values, clutter = simulate(truth, rng)
    counts = {}
    for prior in ('uniform', 'gamma'):
        filt = RBMCDAFilter.from_params(params, n_particles=100, rng=np.random.default_rng(7),
                                        prior=prior)
        filtered = np.array([filt.step(y).road_type for y in values])
        road = ~clutter
        counts[prior] = (int(np.sum(filtered[road] != truth[road])),
                         int(np.sum(filt.best_history()[road] != truth[road])))
    return counts, int(np.sum(~clutter))


def test_uniform_prior_confuses_dry_and_wet(drive):
    (filtered, smoothed), road_steps = drive[0]['uniform'], drive[1]
    # the overlap makes a history-free classifier err often (the paper: 359 and 445)
    assert filtered > 0.05 * road_steps and smoothed > 0.05 * road_steps


def test_gamma_prior_cuts_misclassifications_three_times(drive):
    counts = drive[0]
    assert 3 * counts['gamma'][0] <= counts['uniform'][0]
    assert 3 * counts['gamma'][1] <= counts['uniform'][1]


def test_smoothed_gamma_result_is_almost_perfect(drive):
    (_, smoothed), road_steps = drive[0]['gamma'], drive[1]
    assert smoothed < 0.005 * road_steps
