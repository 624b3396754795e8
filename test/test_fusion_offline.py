"""friction_fusion offline on the paper-like drive: coverage, accuracy, Fig. 7-8 behaviour; the
fusion node reproduces the offline estimates exactly; the command line."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT, run_exe, spin_until
from test_fusion_node import fusion_context  # noqa: F401 - fixture: in-process graph on its own domain
from test_fusion_node import patient_fusion_node

PAPER = ROOT / 'bags' / 'paper'
CALIBRATION = ROOT / 'bags' / 'calibration'
WET = 2


def read_topics(path, topics):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    out = {topic: [] for topic in topics}
    for message in read_bag(path, topics):
        out[message.topic].append(message_to_fields(message.msg))
    for messages in out.values():
        messages.sort(key=lambda fields: fields['stamp_ns'])
    return out


@pytest.fixture(scope='module')
def paper_out(tmp_path_factory):
    """offline on bags/paper as README's example runs it (seed 0, 100 particles): its bag and summary."""
    from friction_fusion.offline.pipeline import run_offline
    out = tmp_path_factory.mktemp('offline') / 'paper_out'
    return out, run_offline(PAPER, out, seed=0, particles=100, show_progress=False)


@pytest.fixture(scope='module')
def paper_run(paper_out):
    out, summary = paper_out
    topics = read_topics(out, ['/friction/estimate', '/ground_truth/road', '/road/classification',
                               '/road/classification_smoothed', '/road/classification_retrospective',
                               '/road/particles', '/friction/tyre'])
    return summary, topics


def test_readme_example_is_what_the_code_gives(paper_out):
    """README's example block (tools/readme_example.py writes it) equals evaluate on this run, line for line."""
    import importlib.util
    from friction_fusion.evaluation.evaluate import format_table
    from friction_fusion.evaluation.metrics import evaluate
    spec = importlib.util.spec_from_file_location('readme_example', ROOT / 'tools' / 'readme_example.py')
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert (example.SEED, example.PARTICLES) == (0, 100)
    table = format_table(evaluate(PAPER, paper_out[0]))
    readme = example.readme_table((ROOT / 'README.md').read_text())
    assert example.compare(readme, table) == [], 'README.md example differs: run tools/readme_example.py'
    assert 'misclassified (smoothed)' in readme and 'missing 0' in readme


def test_an_estimate_for_every_road_measurement_with_its_stamp(paper_run):
    summary, topics = paper_run
    truth = topics['/ground_truth/road']
    estimates = topics['/friction/estimate']
    assert len(truth) == 5000
    assert [e['stamp_ns'] for e in estimates] == [t['stamp_ns'] for t in truth]
    for topic in ('/road/classification', '/road/classification_smoothed', '/road/classification_retrospective',
                  '/road/particles'):
        assert len(topics[topic]) == 5000, topic
    assert all(m['smoothed'] for m in topics['/road/classification_smoothed'])
    assert summary['written']['/friction/tyre'] == len(topics['/friction/tyre']) >= 25000
    assert all(np.all(np.isfinite(e['type_mu'])) and np.isfinite(e['mu_lower_quantile']) for e in estimates)
    assert all(e['mu_lower_quantile'] < e['mu'] for e in estimates)
    assert summary['fusion']['forced_steps'] <= 1   # at most the last step waits for the end of the bag


def test_current_road_mu_rmse_over_the_second_half(paper_run):
    summary, topics = paper_run
    estimates, truth = topics['/friction/estimate'], topics['/ground_truth/road']
    half = len(truth) // 2
    error = np.array([e['mu'] - t['mu_max'] for e, t in zip(estimates[half:], truth[half:])])
    rmse = float(np.sqrt(np.mean(error ** 2)))
    assert rmse == pytest.approx(summary['truth']['rmse_mu_second_half'], abs=1e-12)
    # Snow and ice: priors whose std is 0.4 of their mu keep the truncated mean within 0.7 % of the
    # prior mu until measured (an absolute std 0.32 truncated at 0 would report 0.29 for ice's
    # 0.1: RMSE 0.117). Measured 0.017 on this drive, seed 0.
    assert rmse <= 0.04


def test_each_excited_type_ends_within_0_05_of_truth(paper_run):
    summary, _ = paper_run
    per_type = summary['truth']['per_type']
    excited = {name: entry for name, entry in per_type.items() if entry['valid_mu_on_type'] >= 1}
    assert excited, f'the drive excited no type: {per_type}'
    for name, entry in excited.items():
        assert abs(entry['final_mu'] - entry['truth_mu']) <= 0.05, (name, entry)


def test_mixture_uncertainty_shrinks_where_a_type_is_measured(paper_run):
    """Fig. 8 on the chained pipeline: each type the drive excited has a narrower mixture at the end
    than its prior, and its 5 % quantile lies below its mean; a type without valid μ keeps its
    prior's mean or, bounded from below by an excitation (a censored update), only rises."""
    summary, topics = paper_run
    first, last = topics['/friction/estimate'][0], topics['/friction/estimate'][-1]
    per_type = summary['truth']['per_type']
    for j, (name, entry) in enumerate(per_type.items()):
        if entry['valid_mu_on_type'] >= 1:
            assert last['type_mu_variance'][j] < 0.5 * first['type_mu_variance'][j], name
        else:
            assert last['type_mu'][j] >= first['type_mu'][j] - 1e-12, name
            assert last['type_mu_lower_quantile'][j] >= first['type_mu_lower_quantile'][j] - 1e-12, name
        assert last['type_mu_lower_quantile'][j] < last['type_mu'][j]


def test_fusion_node_reproduces_the_offline_estimates(fusion_context, tmp_path):
    """The offline bag's /friction/tyre and /road/particles through the live node, with the
    classifier lagging the tyre stream, give the offline /friction/estimate exactly."""
    from friction_io.convert import message_to_fields, to_rclpy
    from friction_msgs.msg import FrictionEstimate, ParticleSet, TyreFrictionMeasurement
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from friction_fusion.offline.pipeline import run_offline
    out = tmp_path / 'calib_out'
    run_offline(CALIBRATION, out, seed=3, particles=20, show_progress=False)
    topics = read_topics(out, ['/friction/tyre', '/road/particles', '/friction/estimate'])
    steps = topics['/road/particles'][:300]
    last = steps[-1]['stamp_ns']
    tyres = [t for t in topics['/friction/tyre'] if t['stamp_ns'] <= last]
    offline = topics['/friction/estimate'][:300]

    context, executor = fusion_context
    node = patient_fusion_node(context)
    probe = Node('offline_probe', context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    tyre_pub = probe.create_publisher(TyreFrictionMeasurement, '/friction/tyre', qos)
    particle_pub = probe.create_publisher(ParticleSet, '/road/particles', qos)
    received = []
    probe.create_subscription(FrictionEstimate, '/friction/estimate', received.append, qos)
    executor.add_node(node)
    executor.add_node(probe)
    assert spin_until(executor, lambda: tyre_pub.get_subscription_count() and particle_pub.get_subscription_count())
    lag_ns = 120_000_000   # the classifier's output reaches the node 120 ms of stamp time late
    events = sorted([(t['stamp_ns'], 0, t) for t in tyres] + [(s['stamp_ns'] + lag_ns, 1, s) for s in steps],
                    key=lambda e: (e[0], e[1]))
    for i, (_, kind, fields) in enumerate(events):
        if kind == 0:
            tyre_pub.publish(to_rclpy(TyreFrictionMeasurement, fields, fields['stamp_ns']))
        else:
            particle_pub.publish(to_rclpy(ParticleSet, fields, fields['stamp_ns']))
        if i % 20 == 0:
            executor.spin_once(timeout_sec=0)
    assert spin_until(executor, lambda: len(received) >= len(offline), timeout=20)
    for message, expected in zip(received, offline):
        got = message_to_fields(message)
        assert got['stamp_ns'] == expected['stamp_ns']
        for key in ('type_mu', 'type_mu_variance', 'type_mu_lower_quantile'):
            np.testing.assert_array_equal(got[key], expected[key])
        for key in ('road_type', 'mu', 'mu_lower_quantile', 'mu_best_particle', 'mu_measurements_fused'):
            assert got[key] == expected[key], key


def test_command_line_summary_and_user_errors(tmp_path):
    out = tmp_path / 'out'
    params = tmp_path / 'params.yaml'
    params.write_text('fusion_node:\n  ros__parameters:\n    quantile_level: 0.1\n    queue_depth: 10\n'
                      'other_node:\n  ros__parameters:\n    anything: 1\n')
    proc = run_exe('friction_fusion', 'offline', CALIBRATION, '-o', out, '--particles', '10', '--seed', '1',
                   '--storage', 'sqlite3', '--params', params, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert summary['particles'] == 10
    assert summary['written']['/friction/estimate'] == summary['counts']['road'] == 1600
    assert summary['truth']['estimates_with_truth'] == 1600
    estimate = read_topics(out, ['/friction/estimate'])['/friction/estimate'][-1]
    assert estimate['quantile_level'] == 0.1
    # the user's mistakes: one line, exit 2, no traceback
    for args in ([tmp_path / 'missing', '-o', tmp_path / 'x'], [CALIBRATION, '-o', out],
                 [CALIBRATION, '-o', tmp_path / 'y', '--particles', '0']):
        proc = run_exe('friction_fusion', 'offline', *args, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert 'Traceback' not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    params.write_text('fusion_node:\n  ros__parameters:\n    quantile_level: 0.9\n')
    proc = run_exe('friction_fusion', 'offline', CALIBRATION, '-o', tmp_path / 'z', '--params', params, timeout=60)
    assert proc.returncode == 2 and 'quantile_level' in proc.stderr and 'Traceback' not in proc.stderr


def test_paper_experiment_simulated_mu_measurements(paper_run):
    """The paper's own Fig. 7-8 set-up: the classifier's particles over the paper-like drive, and mu
    measurements simulated from each surface's fixed value (one per road step, std 0.05) instead
    of the vehicle dynamics. Checks the fusion alone, whatever the estimator excites, as the paper
    has it: every mu a measurement of its type (no outlier or changed-surface hypothesis: a
    measurement per road step from whatever type the classifier says is the paper's experiment,
    not a drive; test_evidence.py tests the robust update)."""
    from friction_fusion.fusion import FusionParameters, FusionPipeline
    _, topics = paper_run
    truth, steps = topics['/ground_truth/road'], topics['/road/particles']
    rng = np.random.default_rng(8)
    pipeline = FusionPipeline(FusionParameters(mu_outlier_probability=0.0, surface_change_probability=0.0))
    estimates = []
    for step, true in zip(steps, truth):
        estimates += pipeline.add_particles(step)
        mu = true['mu_max'] + 0.05 * rng.standard_normal()
        estimates += pipeline.add_tyre({'stamp_ns': step['stamp_ns'] + 25_000_000, 'mu_valid': True,
                                        'mu': mu, 'mu_variance': 0.05 ** 2})
    estimates += pipeline.flush()
    assert len(estimates) == len(truth)
    mu = np.array([e['mu'] for e in estimates])
    true_mu = np.array([t['mu_max'] for t in truth])
    true_type = np.array([t['road_type'] for t in truth])
    half = len(truth) // 2
    assert np.sqrt(np.mean((mu[half:] - true_mu[half:]) ** 2)) <= 0.1
    final = estimates[-1]['type_mu']
    for j in (WET, 3, 4):
        assert abs(final[j - 1] - true_mu[true_type == j][0]) <= 0.05, j
    # dry keeps the pull of the wet measurements the classifier took for dry (its dry/wet
    # confusion): below its truth, but far nearer to it than to wet
    dry_truth, wet_truth = true_mu[true_type == 1][0], true_mu[true_type == WET][0]
    assert abs(final[0] - dry_truth) < 0.5 * (dry_truth - wet_truth)
    wet_mu = np.array([e['type_mu'][WET - 1] for e in estimates])
    wet_truth = true_mu[true_type == WET][0]
    dry = true_type == 1
    assert np.max(wet_mu[dry]) > 0.85                        # pulled toward dry (1.25) while misclassified
    first_wet = np.flatnonzero(true_type == WET)[0]
    assert abs(wet_mu[first_wet + 400] - wet_truth) <= 0.05   # converged 20 s into wet tarmac


def test_bags_without_truth_or_without_an_input(tmp_path):
    from friction_io.bag import BagWriter, read_bag

    from friction_fusion.offline.pipeline import run_offline
    from friction_io.cli import UserError
    no_truth, chassis_only = tmp_path / 'no_truth', tmp_path / 'chassis_only'
    messages = [m for m in read_bag(CALIBRATION, ['/vehicle/chassis', '/road/surface'])][:600]
    with BagWriter(no_truth) as writer:
        for m in messages:
            writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)
    with BagWriter(chassis_only) as writer:
        for m in messages:
            if m.topic == '/vehicle/chassis':
                writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)
    summary = run_offline(no_truth, tmp_path / 'out', particles=10, show_progress=False)
    assert 'truth' not in summary and '/ground_truth/road' not in summary['written']
    roads = sum(m.topic == '/road/surface' for m in messages)
    assert summary['written']['/friction/estimate'] == roads == summary['fusion']['estimates']
    with pytest.raises(UserError, match='lacks topic'):
        run_offline(chassis_only, tmp_path / 'out2', particles=10, show_progress=False)
