"""A road sensor that differs from its calibration: the simulator's noise and drift
factors, the classifier's noise watch, and the default noise model on a 1.6x noisier drive.

The drive is test/scenarios/paper_sensor_1.6.yaml (the paper-like drive, sensor noise 1.6x in
standard deviation) classified with the bundled parameters (trained on bags/calibration, 1.0x),
seed 0, 100 particles, as tools/bench/sensor_noise.py does for seeds 0-4.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from friction_fusion.sim import load_scenario, simulate_drive
from friction_fusion.sim.scenario import ScenarioError
from road_classifier.intake import Intake, NoiseWatch
from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

SCENARIOS = Path(__file__).resolve().parent / 'scenarios'


def _scenario(tmp_path, road_sensor: str):
    path = tmp_path / 'sensor.yaml'
    path.write_text('segments: [{surface: dry_tarmac, duration: 20}, {surface: ice, duration: 20}]\n'
                    f'road_sensor: {road_sensor}\n')
    return load_scenario(path)


def test_noise_and_drift_factors_scale_the_residuals_and_the_drift(tmp_path):
    base = simulate_drive(_scenario(tmp_path, '{}'), seed=3)
    wide = simulate_drive(_scenario(tmp_path, '{noise_scale: 1.6, drift_scale: 2.5}'), seed=3)
    assert np.array_equal(base.truth_clutter, wide.truth_clutter)       # same streams, same clutter
    road = ~base.truth_clutter
    for drive in (base, wide):
        sensor = drive.scenario.road_sensor
        assert sensor.drift == pytest.approx(0.01 * sensor.drift_scale)
    nominal = {s.id: s.region.means[0] for s in base.scenario.surfaces}
    offset = lambda d: d.truth_region_mean[road] - np.array([nominal[t] for t in d.truth_road_type[road]])
    residual = lambda d: d.road_values[road] - d.truth_region_mean[road]
    np.testing.assert_allclose(offset(wide), 2.5 * offset(base), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(residual(wide), 1.6 * residual(base), rtol=1e-9, atol=1e-15)
    # the clutter box is the nominal sensor's
    np.testing.assert_array_equal(base.clutter_low, wide.clutter_low)


def test_noise_and_drift_factors_are_checked(tmp_path):
    with pytest.raises(ScenarioError, match='road_sensor.noise_scale: must be positive'):
        _scenario(tmp_path, '{noise_scale: 0}')
    with pytest.raises(ScenarioError, match='road_sensor.drift_scale: must be non-negative'):
        _scenario(tmp_path, '{drift_scale: -1}')
    assert load_scenario(SCENARIOS / 'paper_sensor_1.6.yaml').road_sensor.noise_scale == 1.6
    assert load_scenario('paper').road_sensor.noise_scale == 1.0


@pytest.mark.parametrize('scale', [0.6, 1.0, 1.6])
def test_noise_watch_measures_the_standard_deviation_factor(scale):
    rng = np.random.default_rng(int(10 * scale))
    R = np.array([[[4.0, 1.0], [1.0, 2.0]], [[1.0, 0.0], [0.0, 1.0]]]) * 1e-3
    means = np.array([[0.3, 0.3], [0.7, 0.7]])
    watch = NoiseWatch(R, np.array([1, 2]))
    for k in range(400):
        c = k % 2
        watch.add(c + 1, means, rng.multivariate_normal(means[c], scale ** 2 * R[c]))
        watch.add(0, means, np.array([5.0, 5.0]))        # clutter: not counted
    assert len(watch.recent) == 200
    assert watch.ratio == pytest.approx(scale, rel=0.1)
    assert watch.alarm == (scale != 1.0)
    assert watch.alarm_steps == (402 if scale != 1.0 else 0)   # full from the 399th call on


def test_noise_watch_median_is_numpys_at_every_step():
    """The window is kept sorted for its median: at every step (window filling, full, sliding,
    with repeated values) the ratio is the one numpy.median of the window gives."""
    rng = np.random.default_rng(3)
    R = np.array([[[2.0, 0.5], [0.5, 1.0]]]) * 1e-3
    means = np.array([[0.5, 0.5]])
    watch = NoiseWatch(R, np.array([1]), window=7)
    points = rng.multivariate_normal(means[0], R[0], size=60)
    points[10:20] = points[5]                          # ties inside the window
    for k, y in enumerate(points):
        watch.add(1, means, y)
        expected = np.sqrt(np.median(list(watch.recent)) / watch.chi2_median)
        assert watch.ratio == expected, k
        assert sorted(watch.recent) == watch._sorted


@pytest.fixture(scope='module')
def noisy_drive():
    return simulate_drive(load_scenario(SCENARIOS / 'paper_sensor_1.6.yaml'), seed=0)


def _classify(drive, **overrides):
    filt = RBMCDAFilter.from_params(load_params(default_params_path()), n_particles=100,
                                    rng=np.random.default_rng(0), **overrides)
    intake = Intake(filt)
    filtered = np.array([intake.step(s, y)[0].road_type
                         for s, y in zip(drive.road_stamp_ns, drive.road_values)])
    road, truth = ~drive.truth_clutter, drive.truth_road_type
    return (int(np.sum(filtered[road] != truth[road])),
            int(np.sum(filt.best_history()[road] != truth[road])), intake.noise, road.sum())


def test_default_noise_model_follows_a_noisier_sensor(noisy_drive):
    """Measured (seed 0): default fixed+scale 4 filtered (marginal argmax) / 18 smoothed of
    4914 (vb-full 17 / 19), fixed 408 / 330 (best particle's draw); the watch
    reads about 1.5 (it under-reads: the measurements that fit a region best go to it)."""
    assert load_params(default_params_path())['noise_model'] == 'fixed+scale'
    filtered, smoothed, noise, road = _classify(noisy_drive)
    fixed_filtered, fixed_smoothed, _, _ = _classify(noisy_drive, noise_model='fixed')
    assert smoothed <= 0.005 * road
    assert 3 * smoothed < fixed_smoothed
    assert 2 * filtered < fixed_filtered
    # the watch says the sensor moved away from its calibration, whatever the noise model
    assert noise.ratio == pytest.approx(1.6, rel=0.15)
    assert noise.alarm and noise.alarm_steps > 0.9 * road
