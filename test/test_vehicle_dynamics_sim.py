"""vehicle_dynamics_estimator on the simulator's paper-like drive: its goals.

One simulated drive (seed 0, dry -> wet -> snow -> ice, 250 s at 100 Hz) through the core,
module-scoped; every assertion reads the same run.
"""
from __future__ import annotations

import numpy as np
import pytest

from friction_fusion.sim import load_scenario, simulate_drive
from friction_fusion.sim.drive import chassis_fields
from vehicle_dynamics_estimator import condition as cond
from vehicle_dynamics_estimator.estimator import SOURCE_LONGITUDINAL, VehicleDynamicsEstimator


@pytest.fixture(scope='module')
def paper_run():
    drive = simulate_drive(load_scenario('paper'), seed=0)
    est = VehicleDynamicsEstimator.from_params(None)
    n = len(drive.chassis_stamp_ns)
    longitudinal = []
    for k in range(n):
        sample = {**chassis_fields(drive, k), 'stamp_ns': int(drive.chassis_stamp_ns[k])}
        outputs = est.process(sample)
        assert outputs[0]['source'] == SOURCE_LONGITUDINAL and outputs[0]['stamp_ns'] == sample['stamp_ns']
        longitudinal.append(outputs[0])
    valid = np.array([k for k, o in enumerate(longitudinal) if o['mu_valid']])
    return drive, est, longitudinal, valid


def acceleration_episodes(drive, threshold=0.5, merge_samples=100):
    """Spans where the true front utilisation in traction reaches ``threshold`` (gaps < 1 s merged)."""
    utilisation = np.maximum(drive.true_normalized_force, 0.0) / drive.true_mu
    episodes = []
    for k in np.flatnonzero(utilisation >= threshold):
        if episodes and k - episodes[-1][1] <= merge_samples:
            episodes[-1][1] = k
        else:
            episodes.append([k, k])
    return episodes


def test_valid_mu_median_error_and_overestimates(paper_run):
    drive, est, outputs, valid = paper_run
    assert len(valid) >= 5
    errors = np.array([outputs[k]['mu'] for k in valid]) - drive.true_mu[valid]
    assert np.median(np.abs(errors)) <= 0.08
    assert np.sum(errors > 0.2) <= 0.01 * len(valid)
    # the fit's own std under mu_relative_std_max of mu, plus the model-error floors
    limit = est.p['mu_relative_std_max'] ** 2 + est.p['mu_model_error_relative'] ** 2
    absolute = est.p['mu_model_error_absolute'] ** 2
    assert all(outputs[k]['mu_variance'] <= limit * outputs[k]['mu'] ** 2 + absolute for k in valid)
    assert all(outputs[k]['mu_variance'] >= (est.p['mu_model_error_relative'] * outputs[k]['mu']) ** 2
               + absolute for k in valid)


def test_valid_mu_in_most_acceleration_episodes_reaching_half_utilisation(paper_run):
    """Most episodes give a valid mu; every one gives a valid mu or a lower bound below the truth
    (a fit whose std exceeds mu_relative_std_max of mu, e.g. snow's 16 %, only bounds mu)."""
    drive, _, outputs, valid = paper_run
    episodes = acceleration_episodes(drive)
    assert len(episodes) >= 5
    starts = [a for a, _ in episodes] + [len(drive.true_mu)]
    # an episode's fit comes when it ends (or once the radius ratio is known): until the next one
    covered = [np.any((valid >= a) & (valid < starts[i + 1])) for i, (a, _) in enumerate(episodes)]
    assert np.mean(covered) >= 0.7, covered
    bounds = np.array([k for k, o in enumerate(outputs) if o['mu_lower_bound_valid']])
    bounded = [np.any((bounds >= a) & (bounds < starts[i + 1])) for i, (a, _) in enumerate(episodes)]
    assert all(c or b for c, b in zip(covered, bounded)), (covered, bounded)
    # below the truth of the road the bound's excitation was on (its span; it is output later)
    at_peak = np.searchsorted(drive.chassis_stamp_ns, [outputs[k]['excitation_end_ns'] for k in bounds])
    assert np.all(np.array([outputs[k]['mu_lower_bound'] for k in bounds]) <= drive.true_mu[at_peak])


def test_wet_never_gets_a_higher_mu_than_dry(paper_run):
    drive, _, outputs, valid = paper_run
    by_surface = {}
    for k in valid:
        by_surface.setdefault(int(drive.true_surface[k]), []).append(outputs[k]['mu'])
    dry, wet = by_surface.get(1, []), by_surface.get(2, [])
    assert dry and wet
    assert max(wet) < min(dry)


def test_rolling_radius_ratio_converges_to_the_simulated_mismatch(paper_run):
    drive, _, outputs, _ = paper_run
    assert outputs[-1]['rolling_radius_ratio'] == pytest.approx(drive.radius_ratio, abs=3e-4)
    assert outputs[-1]['rolling_radius_ratio_variance'] < (3e-4) ** 2


def test_slip_force_and_load_follow_the_truth_in_traction(paper_run):
    drive, _, outputs, _ = paper_run
    half = len(outputs) // 4                    # after the ratio is identified
    traction = [k for k in range(half, len(outputs)) if outputs[k]['driving_condition'] == cond.TRACTION]
    assert len(traction) > 3000
    slip = np.array([outputs[k]['slip'] for k in traction])
    force = np.array([outputs[k]['normalized_force'] for k in traction])
    load = np.array([outputs[k]['front_axle_load'] for k in traction])
    assert abs(np.mean(slip - drive.true_kappa[traction])) < 3e-4
    assert np.std(slip - drive.true_kappa[traction]) < 1.5e-3
    assert np.std(force - drive.true_normalized_force[traction]) < 0.02
    assert np.max(np.abs(load - drive.true_front_axle_load[traction])) < 200.0


def test_no_mu_from_braking_or_cornering_and_the_lower_bound_holds(paper_run):
    drive, est, outputs, valid = paper_run
    assert est.counters['condition_braking'] > 1000
    assert all(outputs[k]['driving_condition'] not in (cond.BRAKING, cond.INVALID_INPUT) for k in valid)
    lower = np.array([o['mu_lower_bound'] for o in outputs])
    # physically a lower bound, except within its window after the road changed under the car
    hold = int(est.p['lower_bound_window'] * 100)
    changes = np.flatnonzero(np.diff(drive.true_surface) != 0) + 1
    fresh = np.ones(len(lower), dtype=bool)
    for c in changes:
        fresh[c:c + hold] = False
    assert np.mean(lower[fresh] <= drive.true_mu[fresh] + 0.03) > 0.999
    assert np.mean(lower[fresh] <= drive.true_mu[fresh]) > 0.99


def test_low_friction_detected_on_snow_and_ice_never_on_tarmac(paper_run):
    drive, _, outputs, _ = paper_run
    flags = {}
    for k, o in enumerate(outputs):
        if o['driving_condition'] == cond.TRACTION:
            flags.setdefault(int(drive.true_surface[k]), []).append(o['low_friction_detected'])
    assert not any(flags[1]) and not any(flags[2])          # dry and wet tarmac
    assert np.mean(flags[3]) > 0.4 and np.mean(flags[4]) > 0.4


def test_a_tyre_the_estimator_does_not_assume_magic_formula_with_combined_slip():
    """test/scenarios/magic_formula_curves.yaml, seed 0: Magic Formula tyres, frequent curves with
    the friction ellipse. Valid mu: median |error| <= 0.05, none above its truth by more than 0.1,
    each error within 3 of its published std (which carries the model-error floor); every lower
    bound below the truth of its span."""
    from pathlib import Path
    from vehicle_dynamics_estimator.truth import mu_errors
    scenario = load_scenario(Path(__file__).parent / 'scenarios' / 'magic_formula_curves.yaml')
    drive = simulate_drive(scenario, seed=0)
    est = VehicleDynamicsEstimator.from_params(None)
    valid, bounds = [], []
    for k in range(len(drive.chassis_stamp_ns)):
        sample = {**chassis_fields(drive, k), 'stamp_ns': int(drive.chassis_stamp_ns[k])}
        for o in est.process(sample):
            if o['mu_valid'] and o['source'] == SOURCE_LONGITUDINAL:
                valid.append(o)
            if o['mu_lower_bound_valid']:
                bounds.append(o)
    assert len(valid) >= 3 and len(bounds) >= 10
    err, excess = mu_errors([o['mu'] for o in valid], [o['stamp_ns'] for o in valid],
                            [o['excitation_start_ns'] for o in valid], [o['excitation_end_ns'] for o in valid],
                            drive.chassis_stamp_ns, drive.true_mu)
    assert np.median(np.abs(err)) <= 0.05
    assert np.max(excess) <= 0.1
    assert np.all(np.abs(err) <= 3.0 * np.sqrt([o['mu_variance'] for o in valid]))
    at_peak = np.searchsorted(drive.chassis_stamp_ns, [o['excitation_end_ns'] for o in bounds])
    assert np.all(np.array([o['mu_lower_bound'] for o in bounds]) <= drive.true_mu[at_peak])
