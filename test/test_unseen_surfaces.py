"""A road with a surface the bundled model has never seen: test/scenarios/five_surfaces.yaml.

Five road types (gravel added as type 5, μ 0.55, between wet tarmac and snow), sensor regions,
μ values and clutter (4 %) of its own, so nothing of the bundled classifier parameters applies.
A user's whole flow through the installed executables: simulate a labelled calibration drive
and the test drive, `road_classifier train --type-names ...` (one file: the classifier section
and a matching fusion section, priors by name, gravel the broad prior), `friction_fusion offline
--params` that one file, `friction_fusion evaluate --json`.

Measured (seeds 0-2 of the drive, calibration seeds 10-12): misclassified non-clutter smoothed
6-10 of ~4030 (<= 0.25 %), filtered 14-29 (<= 0.72 %); gravel's final μ within 0.001 of truth
(5-8 valid μ per drive), every type with a valid μ within 0.011 (one wet tarmac never excited:
prior 0.7); lower quantile above truth 0.07-0.5 %; coverage 100 %.
"""
from __future__ import annotations

import json

import pytest
import yaml

from conftest import ROOT, run_exe

SCENARIOS = ROOT / 'test' / 'scenarios'
NAMES = 'dry_tarmac,wet_tarmac,snow,ice,gravel'
TRUTH = {'dry_tarmac': 1.0, 'wet_tarmac': 0.62, 'snow': 0.28, 'ice': 0.12, 'gravel': 0.55}


@pytest.fixture(scope='module')
def five_surfaces(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('five')
    run_exe('friction_fusion', 'simulate', '--scenario', SCENARIOS / 'five_surfaces_calibration.yaml',
            '--seed', 11, '-o', tmp / 'calib', check=True)
    run_exe('friction_fusion', 'simulate', '--scenario', SCENARIOS / 'five_surfaces.yaml',
            '--seed', 1, '-o', tmp / 'drive', check=True)
    trained = run_exe('road_classifier', 'train', tmp / 'calib', '-o', tmp / 'params.yaml',
                      '--type-names', NAMES, check=True)
    offline = run_exe('friction_fusion', 'offline', tmp / 'drive', '-o', tmp / 'out', '--params',
                      tmp / 'params.yaml', check=True, timeout=600)
    evaluation = run_exe('friction_fusion', 'evaluate', tmp / 'drive', tmp / 'out', '--json', check=True)
    return tmp, json.loads(trained.stdout), json.loads(evaluation.stdout), json.loads(offline.stdout)


def test_one_trained_file_configures_classifier_and_fusion_for_five_types(five_surfaces):
    tmp, trained, _, _ = five_surfaces
    assert trained['types'] == 5 and trained['fusion_section']
    assert 0.03 < trained['clutter_probability'] < 0.06            # the scenario's 4 %, learnt
    fusion = yaml.safe_load((tmp / 'params.yaml').read_text())['fusion_node']['ros__parameters']
    assert fusion['type_names'] == NAMES.split(',')
    assert fusion['prior_mu'] == [1.0, 0.7, 0.3, 0.1, 0.65]


def test_the_unseen_surface_is_classified_and_its_friction_learnt(five_surfaces):
    _, _, ev, summary = five_surfaces
    non_clutter = ev['classification_smoothed']['steps']
    assert ev['classification_smoothed']['misclassified'] <= 0.01 * non_clutter
    assert ev['classification_filtered']['misclassified'] <= 0.02 * non_clutter
    final = ev['friction']['final_type_mu']
    assert set(final) == set(TRUTH)
    assert final['gravel']['truth'] == pytest.approx(TRUTH['gravel'])
    assert abs(final['gravel']['error']) <= 0.03 and final['gravel']['std'] < 0.05
    per_type = summary['truth']['per_type']
    for name, row in final.items():
        # a type whose μ was measured (its std no longer tells: a prior of std 0.4 mu truncated at
        # a lower bound narrows too, e.g. snow's 0.3 +- 0.12 bounded at 0.25 reports 0.34 +- 0.08)
        if per_type[name]['valid_mu_on_type'] > 0:
            assert abs(row['error']) <= 0.05, name
    assert ev['friction']['coverage'] == 1.0
    assert ev['friction']['quantile_above_truth_fraction'] <= 0.05


def test_the_bundled_model_on_this_road_raises_the_clutter_alarm(five_surfaces):
    """Without training, gravel and the other regions are unexplained: the classifier's clutter
    and noise watches say so (the node turns its diagnostics WARN); with the trained file the
    clutter watch stays quiet."""
    tmp, _, _, trained_run = five_surfaces
    assert trained_run['clutter_alarm_steps'] == 0
    untrained = run_exe('friction_fusion', 'offline', tmp / 'drive', '-o', tmp / 'untrained',
                        check=True, timeout=600)
    summary = json.loads(untrained.stdout)
    # the surfaces the bundled model lacks are born as types of their own, which the clutter
    # watch counts as unlike the trained model (measured 1524 of 4200 steps); the born regions
    # explain their measurements with the trained sensor noise, so the noise watch stays quiet
    # (measured 0 steps; 1526 with births off, when the widened regions took them)
    assert summary['clutter_alarm_steps'] >= 1000
    assert summary['noise_alarm_steps'] == 0


def test_an_untrained_surface_gets_the_conservative_friction(tmp_path):
    """test/scenarios/untrained_surface.yaml: dry, slush (μ 0.2, region far from every trained
    one), wet, slush, with the bundled four-type model. By default slush is born as a type of
    its own, whose friction is the conservative type's until a valid μ is attributed to it.
    Without births the classifier calls slush clutter, and after `unknown_road_after` (1 s) of
    that the fusion reports the most conservative type (road_type 0) instead of the last road
    seen (dry: lower quantile 0.48 on a μ 0.2 road). Measured (seed 2): lower quantile above
    truth 0.42 % of road measurements by default; without births 0.83 % with the rule and 25 %
    without it."""
    run_exe('friction_fusion', 'simulate', '--scenario', SCENARIOS / 'untrained_surface.yaml', '--seed', 2,
            '-o', tmp_path / 'drive', check=True)
    figures = {}
    for label, births, after in (('default', 0.002, 1.0), ('rule', 0.0, 1.0), ('neither', 0.0, 0.0)):
        params = tmp_path / f'{label}.yaml'
        params.write_text(f'fusion_node:\n  ros__parameters:\n    unknown_road_after: {after}\n'
                          f'classifier_node:\n  ros__parameters:\n    birth_probability: {births}\n')
        out = tmp_path / f'out_{label}'
        summary = run_exe('friction_fusion', 'offline', tmp_path / 'drive', '-o', out, '--params', params,
                          check=True, timeout=600)
        assert json.loads(summary.stdout)['clutter_alarm_steps'] >= 400        # the classifier notices
        ev = run_exe('friction_fusion', 'evaluate', tmp_path / 'drive', out, '--json', check=True)
        figures[label] = json.loads(ev.stdout)['friction']
    assert figures['default']['quantile_above_truth_fraction'] <= 0.02
    assert figures['rule']['quantile_above_truth_fraction'] <= 0.02
    assert figures['neither']['quantile_above_truth_fraction'] >= 0.15         # the danger removed
    for label in ('default', 'rule'):
        assert figures[label]['rmse'] < 0.5 * figures['neither']['rmse']
