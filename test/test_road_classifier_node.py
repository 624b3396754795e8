"""road_classifier classifier_node: the live shell gives the core's results (same seed, same
numbers), stamps copied, the fixed-lag output stamped with the measurement it classifies,
bad input rejected and counted while the node keeps running, diagnostics, bad parameters."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import run_exe, spin_until

from road_classifier.params import default_params_path, load_params
from road_classifier.rbmcda import RBMCDAFilter

LAG = 4
N = 20


def _graph(ros_context, end_of_drive_s):
    from diagnostic_msgs.msg import DiagnosticArray
    from friction_msgs.msg import ParticleSet, RoadClassification, RoadSurfaceMeasurement
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from road_classifier.node import ClassifierNode
    context, executor = ros_context
    node = ClassifierNode(context=context, parameter_overrides=[
        Parameter('particles', value=N), Parameter('fixed_lag', value=LAG),
        Parameter('seed', value=5), Parameter('end_of_drive_s', value=end_of_drive_s)])
    probe = Node('classifier_probe', context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    got = {'classification': [], 'smoothed': [], 'particles': [], 'diagnostics': []}
    pub = probe.create_publisher(RoadSurfaceMeasurement, '/road/surface', qos)
    probe.create_subscription(RoadClassification, '/road/classification',
                              got['classification'].append, qos)
    probe.create_subscription(RoadClassification, '/road/classification_smoothed',
                              got['smoothed'].append, qos)
    probe.create_subscription(ParticleSet, '/road/particles', got['particles'].append, qos)
    probe.create_subscription(DiagnosticArray, '/diagnostics', got['diagnostics'].append, 10)
    executor.add_node(node)
    executor.add_node(probe)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                      and node.pub_class.get_subscription_count() > 0
                      and node.pub_smooth.get_subscription_count() > 0)
    return executor, node, pub, got


@pytest.fixture
def graph(ros_context):
    """The node with the end-of-drive flush off: the last fixed-lag outputs only at shutdown."""
    return _graph(ros_context, 0.0)


def surface(stamp_ns, values):
    from friction_io.convert import to_rclpy
    from friction_msgs.msg import RoadSurfaceMeasurement
    return to_rclpy(RoadSurfaceMeasurement, {'values': np.asarray(values, float)}, stamp_ns,
                    frame_id='road_sensor')


def test_node_matches_the_core_and_survives_bad_input(graph):
    executor, node, pub, got = graph
    params = load_params(default_params_path())
    means = params['region_means']
    rng = np.random.default_rng(9)
    truth = np.repeat([1, 2, 3, 4], 8)
    ys = means[truth - 1] + rng.normal(0, 0.03, (len(truth), 3))
    stamps = [2_000_000_000 + k * 50_000_000 for k in range(len(ys))]
    for k, (stamp, y) in enumerate(zip(stamps, ys)):
        pub.publish(surface(stamp, y))
        if k == 10:   # bad ones in between: NaN, wrong dimension, stamp going backwards
            pub.publish(surface(stamp + 1, [np.nan, 0.5, 0.5]))
            pub.publish(surface(stamp + 2, [0.5, 0.5]))
            pub.publish(surface(stamp - 10, [0.5, 0.5, 0.5]))
    assert spin_until(executor, lambda: len(got['classification']) == len(ys)
                      and len(got['smoothed']) == len(ys) - LAG
                      and len(got['diagnostics']) >= 1, timeout=15)
    assert node.rejected == {'stamp_backwards': 1, 'invalid_values': 2, 'filter_error': 0}
    core = RBMCDAFilter.from_params(params, n_particles=N, rng=np.random.default_rng(5),
                                    fixed_lag=LAG)
    from friction_io.convert import stamp_to_ns
    for k, (msg, parts) in enumerate(zip(got['classification'], got['particles'])):
        res = core.step(ys[k])
        assert stamp_to_ns(msg.header.stamp) == stamps[k] and msg.header.frame_id == 'road_sensor'
        assert msg.road_type == res.road_type and not msg.smoothed
        np.testing.assert_allclose(msg.probabilities, res.probabilities, rtol=0, atol=1e-12)
        assert msg.effective_sample_size == pytest.approx(res.ess, abs=1e-9)
        assert parts.step == k and stamp_to_ns(parts.header.stamp) == stamps[k]
        np.testing.assert_array_equal(parts.ancestors, res.ancestors)
        np.testing.assert_array_equal(parts.associations, res.associations)
        np.testing.assert_allclose(parts.weights, res.weights, rtol=0, atol=1e-15)
        assert msg.best_particle_type == res.best_particle_type
        assert msg.log_evidence == res.log_evidence and np.isfinite(msg.log_evidence)
        if k >= LAG:
            smoothed = got['smoothed'][k - LAG]
            assert stamp_to_ns(smoothed.header.stamp) == stamps[res.smoothed[0]]
            np.testing.assert_allclose(smoothed.probabilities, res.smoothed[1], rtol=0, atol=1e-12)
            assert smoothed.smoothed and smoothed.road_type == int(np.argmax(res.smoothed[1]))
    assert len({p.run_id for p in got['particles']}) == 1
    assert [m.road_type for m in got['smoothed']] == truth[:-LAG].tolist()
    # at shutdown the last LAG measurements get theirs from the final posterior
    assert node.publish_final_fixed_lag() == LAG and node.publish_final_fixed_lag() == 0
    assert spin_until(executor, lambda: len(got['smoothed']) == len(ys), timeout=5)
    assert [stamp_to_ns(m.header.stamp) for m in got['smoothed']] == stamps
    assert [m.road_type for m in got['smoothed']] == truth.tolist()
    for (_, marginal, _), msg in zip(core.fixed_lag(), got['smoothed'][-LAG:]):
        np.testing.assert_allclose(msg.probabilities, marginal, rtol=0, atol=1e-12)
    # diagnostics carry the counts; the node keeps classifying after bad input
    assert spin_until(executor, lambda: any(
        {kv.key: kv.value for kv in d.status[0].values}.get('outputs') == str(len(ys))
        for d in got['diagnostics']), timeout=3)
    last = {kv.key: kv.value for kv in got['diagnostics'][-1].status[0].values}
    assert last['rejected_invalid_values'] == '2' and last['rejected_stamp_backwards'] == '1'
    assert float(last['effective_sample_size']) > 0


def test_the_end_of_a_drive_gives_every_measurement_its_smoothed_output(ros_context):
    """/road/surface silent for end_of_drive_s: the last LAG measurements get their fixed-lag
    output while the subscriber listens, no shutdown needed; a drive that goes on after the pause
    continues, each measurement smoothed exactly once."""
    from friction_io.convert import stamp_to_ns
    executor, node, pub, got = _graph(ros_context, 0.3)
    params = load_params(default_params_path())
    rng = np.random.default_rng(4)
    truth = np.repeat([1, 3, 2], [6, 6, 4])
    ys = params['region_means'][truth - 1] + rng.normal(0, 0.03, (len(truth), 3))
    stamps = [3_000_000_000 + k * 50_000_000 for k in range(len(ys))]
    for stamp, y in zip(stamps[:10], ys[:10]):
        pub.publish(surface(stamp, y))
    assert spin_until(executor, lambda: len(got['smoothed']) == 10, timeout=10)
    assert len(got['classification']) == 10
    assert node.publish_final_fixed_lag() == 0          # nothing left for shutdown
    for stamp, y in zip(stamps[10:], ys[10:]):
        pub.publish(surface(stamp, y))
    assert spin_until(executor, lambda: len(got['smoothed']) == len(ys), timeout=10)
    executor.spin_once(timeout_sec=0.5)                # nothing more arrives
    assert [stamp_to_ns(m.header.stamp) for m in got['smoothed']] == stamps
    assert all(m.smoothed for m in got['smoothed'])
    assert sum(m.road_type == t for m, t in zip(got['smoothed'], truth)) >= len(ys) - 2


def test_node_warns_when_the_input_falls_silent(graph):
    from diagnostic_msgs.msg import DiagnosticStatus
    executor, node, pub, got = graph
    pub.publish(surface(1_000_000_000, [0.6, 0.55, 0.5]))
    assert spin_until(executor, lambda: len(got['classification']) == 1)
    got['diagnostics'].clear()
    assert spin_until(executor, lambda: any(d.status[0].level == DiagnosticStatus.WARN
                                            for d in got['diagnostics']), timeout=5)


@pytest.mark.parametrize('override, needle', [('particles:=0', 'particles'),
                                              ('prior:=sometimes', 'prior')])
def test_node_refuses_bad_parameters(override, needle):
    out = run_exe('road_classifier', 'classifier_node', '--ros-args', '-p', override, timeout=30)
    assert out.returncode != 0
    assert needle in out.stderr and 'Traceback' not in out.stderr


def test_node_takes_a_parameter_file_with_params(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    particles: 0\n')
    out = run_exe('road_classifier', 'classifier_node', '--params', bad, timeout=30)
    assert out.returncode == 2 and 'particles' in out.stderr and 'Traceback' not in out.stderr
    out = run_exe('road_classifier', 'classifier_node', '--params', tmp_path / 'none.yaml',
                  timeout=30)
    assert out.returncode == 2 and 'not found' in out.stderr and 'Traceback' not in out.stderr
    shape = tmp_path / 'shape.yaml'    # a valid ROS value the road model refuses
    shape.write_text('/**:\n  ros__parameters:\n    region_means: [0.1, 0.2]\n')
    out = run_exe('road_classifier', 'classifier_node', '--params', shape, timeout=30)
    assert out.returncode == 2 and 'region_means' in out.stderr and 'Traceback' not in out.stderr


def test_node_warns_when_the_road_is_unlike_the_trained_model(graph):
    """Measurements far from every trained region (another surface, a sensor out of calibration)
    are clutter to the filter, then a road type born on line; once 200 in a row are mostly
    either, the node says so."""
    from diagnostic_msgs.msg import DiagnosticStatus
    executor, node, pub, got = graph
    rng = np.random.default_rng(4)
    ys = np.array([1.4, 0.1, 1.3]) + rng.normal(0, 0.01, (220, 3))    # nowhere near a region
    for k, y in enumerate(ys):
        pub.publish(surface(3_000_000_000 + k * 50_000_000, y))
    assert spin_until(executor, lambda: len(got['classification']) == len(ys), timeout=20)
    assert sum(m.road_type == 0 or m.road_type > 4 for m in got['classification']) >= 200
    assert list(got['classification'][-1].type_names)[-1] == 'new_1'
    watch = node.intake.clutter
    assert watch.alarm and watch.fraction > 0.9 and watch.alarm_steps >= 1
    got['diagnostics'].clear()
    assert spin_until(executor, lambda: any(d.status[0].level == DiagnosticStatus.WARN
                                            and 'differs from the trained model' in d.status[0].message
                                            for d in got['diagnostics']), timeout=5)


def test_node_warns_when_the_sensor_is_noisier_than_trained(graph):
    """Dry-tarmac measurements 1.6x wider (standard deviation) than the trained region: the
    noise watch measures the factor and the diagnostics say recalibrate."""
    from diagnostic_msgs.msg import DiagnosticStatus
    executor, node, pub, got = graph
    model = node.filter.model
    rng = np.random.default_rng(5)
    ys = rng.multivariate_normal(model.means[0], 1.6 ** 2 * model.covariances[0], 230)
    got['classification'].clear()
    for k, y in enumerate(ys):
        pub.publish(surface(30_000_000_000 + k * 50_000_000, y))
    assert spin_until(executor, lambda: len(got['classification']) == len(ys), timeout=20)
    noise = node.intake.noise
    assert noise.alarm and noise.ratio == pytest.approx(1.6, rel=0.15)
    got['diagnostics'].clear()

    def warned(d):
        values = {kv.key: kv.value for kv in d.status[0].values}
        return (d.status[0].level == DiagnosticStatus.WARN and 'recalibrate' in d.status[0].message
                and float(values['sensor_noise_ratio']) > noise.high)
    assert spin_until(executor, lambda: any(warned(d) for d in got['diagnostics']), timeout=5)
