"""evaluate: the paper's figures computed on hand-made bags with known answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import run_exe

T0 = 1_700_000_000 * 10**9


def _bags(tmp_path):
    from friction_io.bag import BagWriter
    truth_type = [1] * 6 + [2] * 4            # 10 road measurements, number 3 is clutter
    truth_mu = [1.25] * 6 + [0.75] * 4
    clutter = [i == 3 for i in range(10)]
    classified = [1, 1, 2, 0, 1, 1, 2, 2, 1, 2]  # wrong at 2 and 8 (3 is clutter: not counted)
    smoothed = [1, 1, 1, 0, 1, 1, 2, 2, 2, 2]    # all right
    retrospective = [1, 1, 1, 0, 1, 2, 2, 2, 2, 2]    # wrong at 5
    est_mu = [1.0, 1.1, 1.2, 1.2, 1.2, 1.25, 0.9, 0.8, 0.75, 0.85]
    # lower quantile 0.2 below the mean, except at 6 and 7 (wet, truth 0.75): 0.15 and 0.05 above it
    lower = [m - (0.0 if i in (6, 7) else 0.2) for i, m in enumerate(est_mu)]
    in_bag, out_bag = tmp_path / 'in', tmp_path / 'out'
    with BagWriter(in_bag) as w:
        for i in range(10):
            w.write('/ground_truth/road', {'road_type': truth_type[i], 'mu_max': truth_mu[i],
                                           'clutter': clutter[i]}, T0 + i * 50_000_000)
    with BagWriter(out_bag) as w:
        for i in range(10):
            stamp = T0 + i * 50_000_000
            cls = {'road_type': classified[i], 'probabilities': [0.0, 1.0], 'type_names': ['clutter', 'x'],
                   'effective_sample_size': 10.0, 'dimension': 3, 'component_type': [], 'region_means': [],
                   'region_covariances': [], 'smoothed': False, 'best_particle_type': classified[i],
                   'step_log_likelihood': -1.0, 'log_evidence': -1.0 - i}
            w.write('/road/classification', cls, stamp)
            w.write('/road/classification_smoothed', {**cls, 'road_type': smoothed[i], 'smoothed': True}, stamp)
            w.write('/road/classification_retrospective', {**cls, 'road_type': retrospective[i], 'smoothed': True},
                    stamp)
            if i != 9:  # one estimate missing: coverage 90 %
                w.write('/friction/estimate', {
                    'road_type': classified[i], 'mu': est_mu[i], 'mu_variance': 0.01,
                    'type_mu': [1.2, 0.8], 'type_mu_variance': [0.0004, 0.0009],
                    'mu_lower_quantile': lower[i], 'quantile_level': 0.05, 'mu_best_particle': est_mu[i],
                    'type_mu_lower_quantile': [1.1, 0.7], 'type_names': ['dry_tarmac', 'wet_tarmac'],
                    'mu_measurements_fused': 0, 'synchronized': True, 'evidence_conflict': False}, stamp)
        tyre = dict(source=0, slip=0.01, normalized_force=0.3, slip_stiffness=25.0, slip_stiffness_variance=1.0,
                    mu_variance=0.001, driving_condition=3, utilization=0.3, mu_lower_bound=0.3,
                    low_friction_detected=False, ground_speed=20.0, longitudinal_acceleration_used=1.0,
                    front_axle_load=9000.0, longitudinal_force=2700.0, rolling_radius_ratio=1.0,
                    rolling_radius_ratio_variance=0.0, slip_offset=0.0, yaw_rate_nominal=0.0, yaw_rate_error=0.0,
                    excitation_start_ns=0, excitation_end_ns=0, mu_lower_bound_valid=False,
                    effective_mass=1500.0, effective_mass_std=15.0, mu_lower_bound_variance=math.nan)
        # valid mu at 25 ms (dry: truth 1.25) -> 1.30, at 425 ms (wet) -> 1.0 (overestimate 0.25), one invalid
        w.write('/friction/tyre', {**tyre, 'mu_valid': True, 'mu': 1.30}, T0 + 25_000_000)
        w.write('/friction/tyre', {**tyre, 'mu_valid': False, 'mu': math.nan}, T0 + 30_000_000)
        w.write('/friction/tyre', {**tyre, 'mu_valid': True, 'mu': 1.0}, T0 + 425_000_000)
    return in_bag, out_bag


def test_evaluate_figures(tmp_path):
    from friction_fusion.evaluation.metrics import evaluate
    result = evaluate(*_bags(tmp_path))
    assert result['classification_filtered'] == {'steps': 9, 'classified': 9, 'misclassified': 2, 'missing': 0}
    assert result['classification_smoothed']['misclassified'] == 0
    assert result['classification_retrospective'] == {'steps': 9, 'classified': 9, 'misclassified': 1,
                                                      'missing': 0}
    f = result['friction']
    assert f['coverage'] == pytest.approx(0.9)
    err = np.array([1.0, 1.1, 1.2, 1.2, 1.2, 1.25, 0.9, 0.8, 0.75]) - np.array([1.25] * 6 + [0.75] * 3)
    assert f['rmse'] == pytest.approx(np.sqrt(np.mean(err ** 2)))
    assert f['rmse_second_half'] == pytest.approx(np.sqrt(np.mean(err[5:] ** 2)))
    assert f['quantile_above_truth_fraction'] == pytest.approx(2 / 9)
    assert f['quantile_above_truth_max_excess'] == pytest.approx(0.15)
    assert f['quantile_above_truth_longest_run'] == 2
    assert f['final_type_mu']['wet_tarmac']['error'] == pytest.approx(0.05)
    assert f['final_type_mu']['dry_tarmac']['std'] == pytest.approx(0.02)
    v = result['vehicle_dynamics']
    assert v['valid_mu'] == 2 and v['samples'] == 3
    assert v['median_abs_error'] == pytest.approx((0.05 + 0.25) / 2)
    assert v['overestimates_over_0.2'] == 1


def test_evaluate_cli_table_and_json(tmp_path):
    in_bag, out_bag = _bags(tmp_path)
    table = run_exe('friction_fusion', 'evaluate', in_bag, out_bag, check=True).stdout
    assert 'misclassified (filtered)      2 of 9' in table
    assert 'lower quantile > truth   22.22 % of road measurements, largest excess +0.150, longest run 2' in table
    data = json.loads(run_exe('friction_fusion', 'evaluate', in_bag, out_bag, '--json', check=True).stdout)
    assert data['classification_filtered']['misclassified'] == 2


def test_evaluate_without_truth_is_one_line(tmp_path):
    in_bag, out_bag = _bags(tmp_path)
    proc = run_exe('friction_fusion', 'evaluate', out_bag, out_bag)
    assert proc.returncode == 2 and 'lacks topic' in proc.stderr and 'Traceback' not in proc.stderr
