"""CAN faults during excitation on snow and ice (friction_fusion.sim.can_faults) against the
estimator's consistency checks and sustained bounds (vehicle_dynamics_estimator.consistency,
.lower_bound) and the fusion's evidence that may be wrong: the lower quantile stays below the
true mu. The benchmark over more drives and seeds is tools/bench/evidence_faults.py."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT, run_exe

SCENARIO = ROOT / 'test' / 'scenarios' / 'can_faults_ice.yaml'


def test_the_scenario_places_every_kind_of_fault_during_excitation_on_low_mu():
    from friction_fusion.sim import load_scenario, simulate_drive
    drive = simulate_drive(load_scenario(SCENARIO), seed=3)
    kinds = {f.kind for f in drive.faults}
    assert kinds == {'torque_spikes', 'stuck_wheel', 'gaps', 'bias'}
    starts = np.array([f.start for f in drive.faults])
    assert set(drive.true_surface[starts].tolist()) <= {3, 4}                 # snow, ice
    assert np.all(np.abs(drive.true_normalized_force[starts]) >= 0.5 * drive.true_mu[starts])
    assert 0.9 < drive.chassis_present.mean() < 1.0                          # gaps leave frames out
    spikes = [f for f in drive.faults if f.kind == 'torque_spikes']
    assert len(spikes) == 20 and all(abs(drive.driveshaft_torque[f.start]) >= 1800.0 for f in spikes)   # (+ a bias)
    clean = simulate_drive(load_scenario('paper'), seed=3)                     # no faults: untouched streams
    assert clean.faults == [] and clean.chassis_present.all()


def test_checks_reject_the_faulted_samples_with_their_reasons():
    """Through the estimator core: stuck-wheel and torque-spike samples are published invalid and
    counted by reason; no bound on snow or ice lies above its truth."""
    from friction_fusion.sim import load_scenario, simulate_drive
    from friction_fusion.sim.drive import chassis_fields
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    drive = simulate_drive(load_scenario(SCENARIO), seed=3)
    est = VehicleDynamicsEstimator.from_params(None)
    bounds = []
    for k in np.flatnonzero(drive.chassis_present).tolist():
        for out in est.process({**chassis_fields(drive, k), 'stamp_ns': int(drive.chassis_stamp_ns[k])}):
            assert not math.isnan(out['mu']) or not out['mu_valid']
            if out['mu_lower_bound_valid']:
                end = np.searchsorted(drive.chassis_stamp_ns, out['excitation_end_ns'])
                bounds.append((out['mu_lower_bound'], drive.true_mu[end], out['mu_lower_bound_variance']))
    c = est.counters
    stuck = sum(int(drive.chassis_present[f.start:f.stop].sum()) for f in drive.faults if f.kind == 'stuck_wheel')
    assert c['rejected_wheel_disagreement'] >= 0.75 * stuck     # (not at crawling speed, where nothing is checked)
    # spikes on samples in traction; the rest fall in a torque transient or braking, unused as well
    assert c['rejected_torque_acceleration'] >= 2
    assert c['filter_restarts'] >= 1             # gaps over max_sample_gap restart the filters (and the bound)
    assert bounds and all(b <= mu for b, mu, _ in bounds)
    assert all(v > 0.0 for _, _, v in bounds)


def test_a_fault_drive_keeps_the_lower_quantile_below_the_truth(tmp_path):
    from friction_fusion.evaluation.honesty import honesty_figures, read_run
    run_exe('friction_fusion', 'simulate', '--scenario', SCENARIO, '--seed', '3', '-o', tmp_path / 'in', check=True)
    run_exe('friction_fusion', 'offline', tmp_path / 'in', '-o', tmp_path / 'out', '--seed', '3',
            '--particles', '50', check=True)
    figures = honesty_figures(read_run(tmp_path / 'in', tmp_path / 'out'))
    assert figures['above_fraction'] <= 0.01
    assert figures['per_surface'][4]['above_fraction'] <= 0.01               # ice
    assert figures['bounds'] >= 3 and figures['bounds_above_truth'] == 0
    if figures['valid_max_over'] is not None:
        assert figures['valid_max_over'] <= 0.1


def test_sustained_bound_ignores_a_one_sample_spike_and_no_run_spans_a_cut():
    from vehicle_dynamics_estimator.lower_bound import ExcitationBound
    from vehicle_dynamics_estimator.params import defaults
    p = defaults()
    bound = ExcitationBound(p)
    t = 0.0
    for k in range(100):                      # 1 s at 0.3, one sample at 0.9
        bound.add(t, int(t * 1e9), 0.9 if k == 50 else 0.3, 0.005)
        t += 0.01
    assert bound.peak == pytest.approx(0.3)
    bound.add(t, int(t * 1e9), 0.6, 0.005)
    for k in range(20):                       # 0.2 s at 0.6, a cut, 0.2 s more: never 0.3 s in one run
        t += 0.01
        if k == 10:
            bound.cut()
        bound.add(t, int(t * 1e9), 0.6, 0.005)
    assert bound.peak == pytest.approx(0.3)
    episode = bound.poll(t + 1.0)
    assert episode.peak == pytest.approx(0.3)
    assert episode.bound == pytest.approx(0.3 * (1 - p['force_scale_error_relative']) - 2.0 * 0.005)


def test_consistency_checks_on_their_own():
    from vehicle_dynamics_estimator.consistency import SampleConsistency
    from vehicle_dynamics_estimator.params import defaults
    check = SampleConsistency(defaults(), 0.3)
    assert check.wheels((66.0, 66.1, 66.0, 66.05), 0.0, 0.03)
    assert check.wheels((64.0, 68.0, 64.0, 68.0), -0.8, 0.03)                 # a curve explains it
    assert not check.wheels((0.0, 66.0, 66.0, 66.0), 0.0, 0.03)              # stuck at 0
    assert not check.wheels((66.0, 66.0, 66.0, 40.0), 0.0, 0.03)
    assert check.torque(3000.0, 2950.0, 9000.0, 60.0)
    assert not check.torque(2000.0 / 0.3, 2950.0, 9000.0, 60.0)              # a 2000 N m spike
    rng = np.random.default_rng(0)
    noise = np.full(200, 0.012)
    assert check.window_agrees(rng.normal(0.0, 0.012, 200), noise, np.zeros(200))
    assert not check.window_agrees(rng.normal(0.047, 0.012, 200), noise, np.zeros(200))   # +120 N m
