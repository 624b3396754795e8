"""friction_fusion fusion_node: the live shell gives exactly the core's estimates, survives bad
input and classifier restarts, and reports it in diagnostics."""
from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import private_context, run_exe, spin_until

MS = 1_000_000
# in-process graphs on a domain of their own: other suites' nodes on the shared test domain
# must not publish into these topics
DOMAIN_ID = 88
# equality tests must not depend on the machine's load: a long wait for the tyre stream, so a
# starved executor never releases a road step early (that rule has its own test)
PATIENT = 2.0


def patient_fusion_node(context):
    from rclpy.parameter import Parameter

    from friction_fusion.fusion.node import FusionNode
    return FusionNode(context=context, parameter_overrides=[Parameter('tyre_wait_timeout', value=PATIENT)])


@pytest.fixture
def fusion_context():
    """Like conftest's ros_context, on DOMAIN_ID: yields (context, executor)."""
    yield from private_context(DOMAIN_ID)


def particle_fields(stamp_ns, step, n, rng, run_id='run-a'):
    weights = rng.random(n) + 0.05
    ancestors = np.sort(rng.integers(0, n, n)) if step % 7 == 3 else np.arange(n)
    return {'stamp_ns': stamp_ns, 'run_id': run_id, 'step': step, 'ancestors': ancestors.astype(np.uint32),
            'associations': rng.integers(0, 5, n).astype(np.uint8), 'weights': weights / weights.sum(),
            'type_names': []}


def tyre_fields(stamp_ns, rng):
    valid = bool(rng.random() < 0.3)
    return {'stamp_ns': stamp_ns, 'source': 0, 'slip': 0.0, 'normalized_force': 0.0, 'slip_stiffness': 0.0,
            'slip_stiffness_variance': 0.0, 'mu_valid': valid, 'mu': float(rng.uniform(0.1, 1.2)),
            'mu_variance': float(rng.uniform(0.002, 0.05)), 'driving_condition': 3, 'utilization': 0.0,
            'mu_lower_bound': 0.0, 'low_friction_detected': False, 'ground_speed': 20.0,
            'longitudinal_acceleration_used': 0.0, 'front_axle_load': 8000.0, 'longitudinal_force': 0.0,
            'rolling_radius_ratio': 1.0, 'rolling_radius_ratio_variance': 0.0, 'slip_offset': 0.0,
            'yaw_rate_nominal': 0.0, 'yaw_rate_error': 0.0, 'excitation_start_ns': 0, 'excitation_end_ns': 0,
            'mu_lower_bound_valid': False, 'mu_lower_bound_variance': float('nan'),
            'effective_mass': 1500.0, 'effective_mass_std': 150.0}


@pytest.fixture
def graph(fusion_context):
    from diagnostic_msgs.msg import DiagnosticArray
    from friction_msgs.msg import FrictionEstimate, ParticleSet, TyreFrictionMeasurement
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    context, executor = fusion_context
    node = patient_fusion_node(context)
    probe = Node('fusion_probe', context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    received = {'estimates': [], 'diagnostics': []}
    pubs = {'tyre': probe.create_publisher(TyreFrictionMeasurement, '/friction/tyre', qos),
            'particles': probe.create_publisher(ParticleSet, '/road/particles', qos)}
    probe.create_subscription(FrictionEstimate, '/friction/estimate', received['estimates'].append, qos)
    probe.create_subscription(DiagnosticArray, '/diagnostics', received['diagnostics'].append, 10)
    executor.add_node(node)
    executor.add_node(probe)
    assert spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs.values()))
    return executor, node, pubs, received


def publish(pubs, kind, fields):
    from friction_io.convert import to_rclpy
    from friction_msgs.msg import ParticleSet, TyreFrictionMeasurement
    cls = TyreFrictionMeasurement if kind == 'tyre' else ParticleSet
    pubs[kind].publish(to_rclpy(cls, fields, fields['stamp_ns']))


def diagnostic_values(received):
    status = received['diagnostics'][-1].status[0]
    return status, {kv.key: kv.value for kv in status.values}


def test_node_estimates_equal_the_core_and_restarts_resynchronise(graph):
    from friction_io.convert import message_to_fields

    from friction_fusion.fusion import FusionParameters, FusionPipeline
    executor, node, pubs, received = graph
    rng = np.random.default_rng(11)
    events = []
    for k in range(40):
        events.append(('particles', particle_fields(50 * MS * k, k, 20, rng)))
        events += [('tyre', tyre_fields(50 * MS * k + 10 * MS * j, rng)) for j in range(5)]
    # the classifier restarts (new run, fewer particles), then a malformed set arrives
    events.append(('particles', particle_fields(2000 * MS, 0, 12, rng, run_id='run-b')))
    events += [('tyre', tyre_fields(2000 * MS + 10 * MS * j, rng)) for j in range(5)]
    events.append(('particles', particle_fields(2050 * MS, 1, 12, rng, run_id='run-b')))
    events.append(('tyre', tyre_fields(2050 * MS, rng)))
    bad = particle_fields(2100 * MS, 2, 12, rng, run_id='run-b')
    bad['ancestors'] = bad['ancestors'][:5]

    reference = FusionPipeline(FusionParameters())
    expected = []
    for kind, fields in events:
        expected += reference.add_tyre(fields) if kind == 'tyre' else reference.add_particles(fields)
        publish(pubs, kind, fields)
        executor.spin_once(timeout_sec=0)
    publish(pubs, 'particles', bad)
    assert spin_until(executor, lambda: len(received['estimates']) >= len(expected), timeout=10)
    assert len(expected) == 42
    for message, estimate in zip(received['estimates'], expected):
        got = message_to_fields(message)
        assert got['stamp_ns'] == estimate['stamp_ns']
        for key in ('type_mu', 'type_mu_variance', 'type_mu_lower_quantile'):
            np.testing.assert_array_equal(got[key], estimate[key])
        for key in ('road_type', 'mu', 'mu_variance', 'mu_lower_quantile', 'mu_best_particle',
                    'mu_measurements_fused', 'synchronized'):
            assert got[key] == estimate[key], key
        assert list(got['type_names']) == estimate['type_names']
    assert [m.synchronized for m in received['estimates'][38:42]] == [True, True, False, True]
    received['diagnostics'].clear()
    assert spin_until(executor, lambda: received['diagnostics'], timeout=3)
    status, values = diagnostic_values(received)
    assert values['resyncs'] == '1'
    assert values['rejected_particles_malformed'] == '1'
    assert values['particle_sets'] == '42'
    assert int(values['mu_fused']) == expected[-1]['mu_measurements_fused'] > 0
    assert 'step_time_mean_ms' in values


def test_a_silent_tyre_stream_releases_the_step_after_the_wait(graph):
    executor, node, pubs, received = graph
    rng = np.random.default_rng(12)
    start = time.monotonic()
    publish(pubs, 'particles', particle_fields(0, 0, 10, rng))
    # no tyre message at all: the step is fused after tyre_wait_timeout anyway
    assert spin_until(executor, lambda: received['estimates'], timeout=PATIENT + 3)
    assert time.monotonic() - start > PATIENT
    estimate = received['estimates'][0]
    assert estimate.header.stamp.sec == 0 and estimate.header.stamp.nanosec == 0
    # the priors (std 0.4 of each mu), truncated at 0: friction is not negative
    from friction_fusion.fusion.mixture import truncated_moments
    prior = np.array([1.0, 0.7, 0.3, 0.1])
    np.testing.assert_allclose(estimate.type_mu, truncated_moments(prior, (0.4 * prior) ** 2, np.zeros(4))[0])
    assert np.all(np.asarray(estimate.type_mu_lower_quantile) >= 0.0)
    assert node.pipeline.counters()['forced_steps'] == 1


def test_invalid_parameters_refuse_to_start_without_traceback():
    proc = run_exe('friction_fusion', 'fusion_node', '--ros-args', '-p', 'prior_mu:=[1.0, 0.5]', timeout=60)
    assert proc.returncode == 2
    assert 'prior_mu has 2 values' in proc.stderr and 'Traceback' not in proc.stderr


def test_classifier_with_other_road_types_is_an_error_in_diagnostics(graph):
    from friction_msgs.msg import RoadClassification
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    executor, node, pubs, received = graph
    probe = [n for n in executor.get_nodes() if n.get_name() == 'fusion_probe'][0]
    pub = probe.create_publisher(RoadClassification, '/road/classification',
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    msg = RoadClassification(type_names=['clutter', 'dry', 'wet', 'snow'])
    pub.publish(msg)
    assert spin_until(executor, lambda: node.classifier_types is not None)
    received['diagnostics'].clear()
    assert spin_until(executor, lambda: received['diagnostics'], timeout=3)
    status, _ = diagnostic_values(received)
    assert status.level == status.ERROR and 'differ' in status.message
