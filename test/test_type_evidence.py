"""Friction evidence as road-type evidence: the fusion's per-particle likelihood of a valid mu or
a lower bound (friction_fusion.fusion.type_evidence), and the classifier applying it to its
weights at the step the measurement's stamp fixes (road_classifier.type_evidence)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

MS = 1_000_000


def _pipeline(**overrides):
    from friction_fusion.fusion import FusionParameters
    from friction_fusion.fusion.fusion import FusionPipeline
    return FusionPipeline(FusionParameters(attribution_horizon=0.0, **overrides))


def _steps(pipeline, associations, first_step=0, start_ms=0, n_steps=3):
    for k in range(n_steps):
        stamp = (start_ms + 50 * k) * MS
        pipeline.add_particles({'stamp_ns': stamp, 'run_id': 'run', 'step': first_step + k,
                                'ancestors': np.arange(len(associations)),
                                'associations': np.asarray(associations), 'weights': np.full(len(associations), 0.25)})
        pipeline.add_tyre({'stamp_ns': stamp + 10 * MS, 'mu_valid': False})


def test_a_valid_mu_is_evidence_of_the_particles_type_and_of_a_road_of_no_known_type():
    """Four particles on wet (0.70 +- 0.28 prior), ice (0.10 +- 0.04), wet again and none yet
    (clutter from the start); mu 0.15 +- 0.03. Wet's factor is the three-explanation mixture
    (same, wrong fit uniform on [0, 2], changed surface), ice's mostly the Kalman predictive,
    the particle with no type the born prior's predictive N(0.65, 0.16 + r)."""
    pipeline = _pipeline()
    _steps(pipeline, [2, 4, 2, 0])
    stamp = 120 * MS
    pipeline.add_tyre({'stamp_ns': stamp, 'mu': 0.15, 'mu_variance': 0.03 ** 2, 'mu_valid': True})
    _steps(pipeline, [2, 4, 2, 0], first_step=3, start_ms=150, n_steps=1)
    (evidence,) = pipeline.take_type_evidence()
    assert evidence['kind'] == 1 and evidence['step'] == 2 and evidence['stamp_ns'] == stamp
    got = evidence['log_likelihood']
    r = 0.03 ** 2
    p = pipeline.params

    def mixture(m, P):
        same = norm.pdf(0.15, m, math.sqrt(P + r))
        changed = norm.pdf(0.15, m, math.sqrt(P + p.surface_change_variance + r))
        return math.log((1 - p.mu_outlier_probability - p.surface_change_probability) * same
                        + p.mu_outlier_probability / p.mu_outlier_range + p.surface_change_probability * changed)
    # the prior has drifted by 0.15 s of process noise: negligible beside the prior variance
    assert got[0] == pytest.approx(mixture(0.7, 0.0784), abs=1e-4)
    assert got[2] == pytest.approx(got[0], abs=1e-12)
    assert got[1] == pytest.approx(mixture(0.1, 0.0016), abs=1e-4)
    assert got[3] == pytest.approx(norm.logpdf(0.15, 0.65, math.sqrt(0.16 + r)), abs=1e-12)
    assert got[1] > got[3] > got[0]          # ice explains 0.15 best, a wet road worst


def test_a_lower_bound_is_evidence_too_bounded_by_its_odds_of_being_wrong():
    """A bound of 0.4 +- 0.01: ice (0.10 +- 0.04) gets log eps (a wrong bound is its only
    explanation), dry almost log 1, the particle with no type the born prior's P(mu >= u)."""
    pipeline = _pipeline()
    _steps(pipeline, [1, 4, 0, 1])
    pipeline.add_tyre({'stamp_ns': 120 * MS, 'mu_valid': False, 'mu_lower_bound_valid': True,
                       'mu_lower_bound': 0.4, 'mu_lower_bound_variance': 0.01 ** 2})
    _steps(pipeline, [1, 4, 0, 1], first_step=3, start_ms=150, n_steps=1)
    (evidence,) = pipeline.take_type_evidence()
    assert evidence['kind'] == 2
    got = evidence['log_likelihood']
    eps = pipeline.params.bound_outlier_probability
    assert got[1] == pytest.approx(math.log(eps), abs=1e-6)
    dry_above = norm.sf(0.4, 1.0, math.sqrt(0.16 + 1e-4)) / norm.cdf(1.0 / 0.4)
    assert got[0] == pytest.approx(math.log((1 - eps) * dry_above + eps), abs=1e-4)
    born_above = norm.sf(0.4, 0.65, math.sqrt(0.16 + 1e-4)) / norm.cdf(0.65 / 0.4)
    assert got[2] == pytest.approx(math.log((1 - eps) * born_above + eps), abs=1e-9)


def test_no_evidence_from_a_mirror_out_of_step_or_when_switched_off():
    """A mirror that has just joined a run midway (not synchronised: its particles are not yet the
    classifier's) and road_type_evidence false publish nothing; a measurement all particles
    explain alike (one type everywhere) tells them nothing either."""
    for pipeline, first, associations in ((_pipeline(), 5, [2, 4, 2, 0]),
                                          (_pipeline(road_type_evidence=False), 0, [2, 4, 2, 0]),
                                          (_pipeline(), 0, [2, 2, 2, 2])):
        _steps(pipeline, associations, first_step=first, n_steps=1)
        pipeline.add_tyre({'stamp_ns': 20 * MS, 'mu': 0.15, 'mu_variance': 1e-3, 'mu_valid': True})
        _steps(pipeline, associations, first_step=first + 1, start_ms=50, n_steps=1)
        assert pipeline.take_type_evidence() == []
        assert pipeline.fusion.fused == 1


class _Filter:
    """What TypeEvidence needs of RBMCDAFilter: n and apply_log_factor (recorded)."""

    def __init__(self, n):
        self.n = n
        self.applied = []

    def apply_log_factor(self, log_factor):
        log_factor = np.asarray(log_factor, dtype=float)
        if not np.isfinite(log_factor).any():
            raise ValueError('no particle with weight')
        self.applied.append(log_factor.copy())
        return 0.0


class _Result:
    def __init__(self, step, ancestors):
        self.step, self.ancestors = step, np.asarray(ancestors)


def test_the_factor_follows_the_particles_ancestry_and_waits_for_its_stamp():
    """Evidence of step 1's particles, stamped 1.0 s, delay 0.5 s: applied before the first road
    measurement stamped >= 1.5 s, each current particle getting its ancestor's factor through the
    resamplings of steps 2 and 3."""
    from road_classifier.type_evidence import TypeEvidence
    filt = _Filter(4)
    evidence = TypeEvidence(filt, 0.5, run_id='run')
    evidence.apply_due(900 * MS)
    evidence.record(900 * MS, _Result(0, [0, 1, 2, 3]))
    evidence.apply_due(1000 * MS)
    evidence.record(1000 * MS, _Result(1, [0, 1, 2, 3]))
    factor = np.log([0.1, 0.2, 0.3, 0.4])
    assert evidence.add({'stamp_ns': 1000 * MS, 'run_id': 'run', 'step': 1, 'log_likelihood': factor}) is None
    for step, stamp, ancestors in ((2, 1200, [3, 3, 0, 1]), (3, 1400, [2, 0, 0, 1])):
        assert evidence.apply_due(stamp * MS) == 0          # not yet due
        evidence.record(stamp * MS, _Result(step, ancestors))
    assert evidence.apply_due(1500 * MS) == 1
    lineage = np.array([3, 3, 0, 1])[np.array([2, 0, 0, 1])]       # step 3 -> step 2 -> step 1
    np.testing.assert_array_equal(filt.applied[0], factor[lineage])
    assert evidence.counters()['type_evidence_applied'] == 1 and evidence.late == 0


def test_late_evidence_is_applied_at_once_and_counted_and_bad_evidence_refused():
    from road_classifier.type_evidence import TypeEvidence
    filt = _Filter(3)
    evidence = TypeEvidence(filt, 0.1, run_id='run', horizon=3)
    for step in range(5):
        evidence.record((1000 + 50 * step) * MS, _Result(step, [0, 0, 2] if step == 4 else [0, 1, 2]))
    # stamped 1.0 s: due at 1.1 s, but step 4 (1.2 s) is already classified
    good = {'stamp_ns': 1000 * MS, 'run_id': 'run', 'step': 3, 'log_likelihood': [0.0, -1.0, -2.0]}
    assert evidence.add(good) is None
    assert evidence.late == 1
    np.testing.assert_array_equal(filt.applied[-1], [0.0, 0.0, -2.0])
    refused = {
        'other_run': dict(good, run_id='old'),
        'wrong_size': dict(good, log_likelihood=[0.0, 1.0]),
        'bad_values': dict(good, log_likelihood=[0.0, math.nan, 1.0]),
        'unknown_step': dict(good, step=1),          # older than the 3 steps kept
    }
    for reason, fields in refused.items():
        assert evidence.add(fields) == reason
        assert evidence.rejected[reason] == 1
    assert evidence.add(dict(good, step=9)) == 'unknown_step'          # a step not classified yet
    assert evidence.add(dict(good, log_likelihood=[-math.inf] * 3)) == 'bad_values'
    assert len(filt.applied) == 1 and evidence.received == 7


def test_offline_applies_the_fusions_evidence_to_the_classifier(tmp_path):
    """A short seeded drive through offline: every valid mu and bound the fusion fused from a
    mirror in step becomes evidence, written to the bag and applied (none late: the delay
    outlasts the fusion's lag); switched off in the classifier, the same evidence is written and
    none applied, and the log evidence differs by what the factors added."""
    import yaml

    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    from friction_io.bag import read_bag
    from road_classifier.params import default_params_path
    scenario = tmp_path / 'drive.yaml'
    # an untrained surface near wet tarmac (tools/bench/untrained_near_wet.yaml's black ice)
    scenario.write_text('surfaces:\n  black_ice: {mu: 0.15, slip_stiffness: 8.0, cornering_stiffness: 4.0, '
                        'region: {mean: [0.42, 0.467, 0.314], std: [0.04, 0.04, 0.04], correlation: 0.6}}\n'
                        'driver:\n  strong_episodes_per_segment: 1\n'
                        'segments:\n  - {surface: wet_tarmac, duration: 10.0}\n'
                        '  - {surface: black_ice, duration: 20.0}\n  - {surface: wet_tarmac, duration: 6.0}\n')
    bag = tmp_path / 'drive'
    write_bag(simulate_drive(load_scenario(scenario), seed=5), bag)
    on = run_offline(bag, tmp_path / 'on', default_params_path(), seed=5, particles=30, show_progress=False)
    written = [m for m in read_bag(tmp_path / 'on', ['/friction/road_type_evidence'])]
    counters = on['type_evidence']
    assert len(written) == counters['type_evidence_received'] == on['fusion']['road_type_evidence'] >= 2
    assert counters['type_evidence_applied'] == len(written) and counters['type_evidence_late'] == 0
    assert all(len(m.msg.log_likelihood) == 30 for m in written)
    document = yaml.safe_load(default_params_path().read_text())
    document['classifier_node']['ros__parameters']['type_evidence'] = False
    off_params = tmp_path / 'off.yaml'
    off_params.write_text(yaml.safe_dump(document))
    off = run_offline(bag, tmp_path / 'off', off_params, seed=5, particles=30, show_progress=False)
    assert off['type_evidence'] == {}
    assert off['log_evidence'] != on['log_evidence']
