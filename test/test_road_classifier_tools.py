"""road_classifier executables: train, classify, bench; bad input handled without tracebacks."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from conftest import run_exe
from friction_io.bag import BagWriter, read_bag

from road_classifier.params import load_params

MEANS = np.array([[0.6, 0.55, 0.5], [0.3, 0.4, 0.2], [0.9, 0.9, 0.8]])
STD = 0.03


def write_drive(path, truth, rng, clutter_every=25, extra=()):
    """A labelled bag: /road/surface (Gaussian regions, some clutter) and /ground_truth/road."""
    with BagWriter(path) as writer:
        for k, t in enumerate(truth):
            stamp = 1_000_000_000 + k * 50_000_000
            clutter = k % clutter_every == 7
            y = rng.uniform(0, 1.1, 3) if clutter else MEANS[t - 1] + rng.normal(0, STD, 3)
            writer.write('/road/surface', {'values': y}, stamp)
            writer.write('/ground_truth/road', {'road_type': t, 'mu_max': 1.0,
                                                'clutter': clutter}, stamp)
        for stamp, values in extra:
            writer.write('/road/surface', {'values': values}, stamp)


@pytest.fixture(scope='module')
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('rc')
    rng = np.random.default_rng(0)
    write_drive(tmp / 'calib', np.repeat([1, 2, 3], 150), rng)
    out = run_exe('road_classifier', 'train', tmp / 'calib', '-o', tmp / 'params.yaml',
                  '--type-names', 'a,b,c', check=True)
    return tmp, json.loads(out.stdout)


def test_train_writes_a_loadable_parameter_file(trained):
    tmp, summary = trained
    assert summary['measurements'] == 450 - len(range(7, 450, 25))
    params = load_params(tmp / 'params.yaml')
    assert params['type_names'] == ['a', 'b', 'c']
    np.testing.assert_allclose(params['region_means'], MEANS, atol=0.01)
    np.testing.assert_allclose(np.sqrt(np.diagonal(params['region_covariances'], axis1=1,
                                                   axis2=2)), STD, rtol=0.2)
    doc = yaml.safe_load((tmp / 'params.yaml').read_text())
    assert 'ros__parameters' in doc['classifier_node']
    # p_c from the labelled clutter: 18 of 450 measurements, Laplace's rule (18 + 1) / (450 + 2)
    assert summary['clutter_probability'] == pytest.approx(19 / 452)
    assert params['clutter_probability'] == pytest.approx(19 / 452)


def test_train_writes_the_fusion_section_for_the_same_types(trained, tmp_path):
    tmp, _ = trained
    fusion = yaml.safe_load((tmp / 'params.yaml').read_text())['fusion_node']['ros__parameters']
    # names fusion.yaml does not know get the broad prior (0.65, variance 0.16)
    assert fusion == {'type_names': ['a', 'b', 'c'], 'prior_mu': [0.65] * 3,
                      'prior_mu_variance': [0.16] * 3, 'process_noise': [4e-6] * 3}
    run_exe('road_classifier', 'train', tmp / 'calib', '-o', tmp_path / 'named.yaml',
            '--type-names', 'ice,gravel,dry_tarmac', check=True)
    fusion = yaml.safe_load((tmp_path / 'named.yaml').read_text())['fusion_node']['ros__parameters']
    assert fusion['prior_mu'] == [0.1, 0.65, 1.0]            # ice and dry from config/fusion.yaml
    assert fusion['prior_mu_variance'] == [0.0016, 0.16, 0.16]   # (0.4 mu)^2 for ice and dry
    run_exe('road_classifier', 'train', tmp / 'calib', '-o', tmp_path / 'only.yaml',
            '--type-names', 'a,b,c', '--no-fusion-section', check=True)
    assert list(yaml.safe_load((tmp_path / 'only.yaml').read_text())) == ['classifier_node']


def test_a_calibration_without_clutter_keeps_clutter_possible(tmp_path):
    write_drive(tmp_path / 'calib', np.repeat([1, 2, 3], 150), np.random.default_rng(1),
                clutter_every=10**6)
    out = run_exe('road_classifier', 'train', tmp_path / 'calib', '-o', tmp_path / 'p.yaml',
                  '--type-names', 'a,b,c', check=True)
    assert json.loads(out.stdout)['clutter_probability'] == pytest.approx(0.005)  # floor over 1/452


def test_train_with_two_components_per_type(trained, tmp_path):
    tmp, _ = trained
    run_exe('road_classifier', 'train', tmp / 'calib', '-o', tmp_path / 'k2.yaml',
            '--components', 2, '--type-names', 'a,b,c', check=True)
    params = load_params(tmp_path / 'k2.yaml')
    assert params['component_type'].tolist() == [1, 1, 2, 2, 3, 3]
    np.testing.assert_allclose(params['component_weight'].reshape(3, 2).sum(1), 1.0)


def test_classify_writes_every_measurement_and_counts_errors(trained, tmp_path):
    tmp, _ = trained
    truth = np.repeat([3, 1, 2, 1], 60)
    extra = [(1_000_000_000 + 5 * 50_000_000, [0.5, 0.5, 0.5]),          # stamp backwards
             (1_000_000_000 + 10_000 * 50_000_000, [np.nan, 0.5, 0.5]),   # NaN
             (1_000_000_000 + 10_001 * 50_000_000, [0.5, 0.5])]           # wrong dimension
    write_drive(tmp_path / 'drive', truth, np.random.default_rng(1), extra=extra)
    out = run_exe('road_classifier', 'classify', tmp_path / 'drive', '-o', tmp_path / 'out',
                  '--params', tmp / 'params.yaml', '--seed', 3, '--particles', 30, check=True)
    summary = json.loads(out.stdout)
    assert summary['classified'] == 240
    assert summary['rejected'] == {'stamp_backwards': 1, 'invalid_values': 2}
    assert summary['labelled_road_steps'] == 240 - len(range(7, 240, 25))
    assert summary['misclassified_smoothed'] <= 2 and summary['misclassified_filtered'] <= 10
    assert summary['misclassified_retrospective'] <= 2 and math.isfinite(summary['log_evidence'])
    messages = list(read_bag(tmp_path / 'out'))
    by_topic = {}
    for m in messages:
        by_topic.setdefault(m.topic, []).append(m)
    assert {t: len(v) for t, v in by_topic.items()} == {
        '/road/classification': 240, '/road/classification_smoothed': 240, '/road/particles': 240,
        '/road/classification_retrospective': 240}
    first = by_topic['/road/classification'][0].msg
    assert list(first.type_names) == ['clutter', 'a', 'b', 'c'] and first.road_type == 3
    assert abs(sum(first.probabilities) - 1) < 1e-9 and not first.smoothed
    stamps = [m.stamp_ns for m in by_topic['/road/classification_smoothed']]
    assert stamps == [m.stamp_ns for m in by_topic['/road/classification']]
    assert all(m.msg.smoothed for m in by_topic['/road/classification_smoothed'])
    # the fixed-lag marginal, the last fixed_lag ones from the final posterior
    for m in by_topic['/road/classification_smoothed']:
        assert abs(sum(m.msg.probabilities) - 1) < 1e-9
        assert m.msg.road_type == int(np.argmax(m.msg.probabilities))
    assert [m.stamp_ns for m in by_topic['/road/classification_retrospective']] == stamps
    assert all(max(m.msg.probabilities) == 1.0 for m in by_topic['/road/classification_retrospective'])
    evidence = [m.msg.log_evidence for m in by_topic['/road/classification']]
    assert all(map(math.isfinite, evidence)) and evidence[-1] == summary['log_evidence']
    steps = [m.msg.step_log_likelihood for m in by_topic['/road/classification']]
    np.testing.assert_allclose(np.cumsum(steps), evidence, rtol=1e-12, atol=1e-9)
    # same seed, same output
    again = run_exe('road_classifier', 'classify', tmp_path / 'drive', '-o', tmp_path / 'out2',
                    '--params', tmp / 'params.yaml', '--seed', 3, '--particles', 30, check=True)
    assert {k: v for k, v in json.loads(again.stdout).items() if k not in ('output', 'seconds')} \
        == {k: v for k, v in summary.items() if k not in ('output', 'seconds')}


def test_classify_refuses_bad_bags_and_params_in_one_line(trained, tmp_path):
    tmp, _ = trained
    # (a cut bag is read up to the cut: test_bad_bags.py; a file that is no MCAP is refused)
    garbage = tmp_path / 'garbage'
    garbage.mkdir()
    (garbage / 'garbage.mcap').write_bytes(b'not an mcap file' * 10)
    (garbage / 'metadata.yaml').write_text((tmp / 'calib' / 'metadata.yaml').read_text()
                                           .replace('calib.mcap', 'garbage.mcap'))
    no_topic = tmp_path / 'no_topic'
    with BagWriter(no_topic) as writer:
        writer.write('/ground_truth/road', {'road_type': 1, 'mu_max': 1.0, 'clutter': False}, 1)
    bad_params = tmp_path / 'bad.yaml'
    bad_params.write_text('/**:\n  ros__parameters:\n    prior: sometimes\n')
    cases = [(tmp_path / 'missing', [], 'not found'), (garbage, [], 'not an MCAP file'),
             (no_topic, [], '/road/surface'),
             (tmp / 'calib', ['--params', bad_params], 'prior'),
             (tmp / 'calib', ['--particles', 0], 'particles')]
    for i, (bag, extra, needle) in enumerate(cases):
        out = run_exe('road_classifier', 'classify', bag, '-o', tmp_path / f'o{i}', *extra)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and 'Traceback' not in out.stderr
    out = run_exe('road_classifier', 'train', tmp_path / 'missing', '-o', tmp_path / 'x.yaml')
    assert out.returncode == 2 and 'not found' in out.stderr and 'Traceback' not in out.stderr


def test_bench_prints_one_json_line():
    out = run_exe('road_classifier', 'bench', '--particles', 50, '--steps', 200,
                  '--noise', 'vb-full', '--dim', 2, '--types', 3, check=True)
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    assert result['particles'] == 50 and result['us_per_step'] > 0 and result['dim'] == 2
