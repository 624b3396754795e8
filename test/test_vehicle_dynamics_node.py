"""vehicle_dynamics_estimator executables: estimator_node in-process and as a process, the estimate tool."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import run_exe, spin_until
from test_vehicle_dynamics_synthetic import traction_drive


def chassis_msg(row):
    from friction_io.convert import to_rclpy
    from friction_msgs.msg import ChassisSignals
    fields = {k: v for k, v in row.items() if not k.startswith('true_')}
    return to_rclpy(ChassisSignals, fields, row['stamp_ns'], frame_id='base_link')


def node_and_probe(ros_context, probe_name, depth):
    """The estimator node and a probe node in the test's executor, and the probe's chassis publisher."""
    from friction_msgs.msg import ChassisSignals
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vehicle_dynamics_estimator.node import EstimatorNode

    context, executor = ros_context
    node = EstimatorNode(context=context)
    probe = Node(probe_name, context=context)
    executor.add_node(node)
    executor.add_node(probe)
    qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
    return executor, node, probe, qos, probe.create_publisher(ChassisSignals, '/vehicle/chassis', qos)


def test_node_publishes_one_measurement_per_sample_with_stamps_and_diagnostics(ros_context):
    from diagnostic_msgs.msg import DiagnosticArray
    from friction_io.convert import stamp_to_ns
    from friction_msgs.msg import TyreFrictionMeasurement

    executor, node, probe, qos, pub = node_and_probe(ros_context, 'probe', 1000)
    received, diagnostics = [], []
    probe.create_subscription(TyreFrictionMeasurement, '/friction/tyre', received.append, qos)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 5.0)
    rows = traction_drive(np.random.default_rng(0), utilisations=(0.8,), ratio=1.004, cruise=1.0)[:300]
    rows[50] = {**rows[50], 'driveshaft_torque': float('nan')}      # malformed: counted, still answered
    for row in rows:
        pub.publish(chassis_msg(row))
    longitudinal = lambda: [m for m in received if m.source == TyreFrictionMeasurement.SOURCE_LONGITUDINAL]
    assert spin_until(executor, lambda: len(longitudinal()) >= len(rows), 20.0)
    stamps = [stamp_to_ns(m.header.stamp) for m in longitudinal()]
    assert stamps == [r['stamp_ns'] for r in rows]
    assert longitudinal()[0].header.frame_id == 'base_link'
    assert longitudinal()[50].driving_condition == TyreFrictionMeasurement.CONDITION_INVALID_INPUT
    assert longitudinal()[-1].ground_speed == pytest.approx(rows[-1]['true_speed'], rel=0.01)
    # a diagnostics message published while the burst was still being processed counts fewer inputs:
    # wait for one from after the last sample (published once per second)
    inputs = lambda: int({kv.key: kv.value for kv in diagnostics[-1].status[0].values}['inputs'])
    assert spin_until(executor, lambda: len(diagnostics) > 0 and inputs() == len(rows), 5.0)
    values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
    assert int(values['inputs']) == len(rows)
    assert int(values['rejected_nan_torque']) == 1
    assert 'mean_step_us' in values and 'input_rate_hz' in values
    assert float(values['effective_mass_prior']) == 1500.0 and float(values['effective_mass_std']) > 0
    assert longitudinal()[-1].effective_mass == pytest.approx(float(values['effective_mass']), rel=0.01)


def test_node_refuses_an_invalid_parameter_with_one_clear_line():
    proc = run_exe('vehicle_dynamics_estimator', 'estimator_node', '--ros-args', '-p', 'vehicle.wheelbase:=0.3',
                   timeout=60)
    assert proc.returncode != 0
    assert 'vehicle.wheelbase' in proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    from friction_io.bag import BagWriter
    path = tmp_path_factory.mktemp('vde') / 'in'
    rows = traction_drive(np.random.default_rng(1), utilisations=(0.75, 0.9), ratio=1.004)
    with BagWriter(path) as writer:
        for k, row in enumerate(rows):
            fields = {key: v for key, v in row.items() if not key.startswith('true_')}
            writer.write('/vehicle/chassis', fields, row['stamp_ns'])
            if k % 5 == 0:
                writer.write('/ground_truth/road', {'road_type': 1, 'mu_max': 1.25, 'clutter': False}, row['stamp_ns'])
    return path, len(rows)


def test_estimate_tool_summary_and_output_bag(small_bag, tmp_path):
    from friction_io.bag import read_bag
    bag, n = small_bag
    out = tmp_path / 'out'
    proc = run_exe('vehicle_dynamics_estimator', 'estimate', bag, '-o', out, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert summary['chassis_samples'] == n and summary['longitudinal_outputs'] == n
    assert summary['truth'] is True and summary['mu_valid'] >= 2
    assert summary['median_abs_error'] <= 0.05 and summary['overestimates_gt_0_2'] == 0
    assert summary['mean_step_us'] > 0
    # the simulator's CAN noise is what the default parameters assume: measured ratios near 1
    assert all(1.0 <= r < 1.1 for r in summary['noise_ratio'].values()), summary['noise_ratio']
    mass = summary['effective_mass']      # the synthetic car is the configured one: 1500 kg
    assert mass['prior'] == 1500.0 and mass['converged'] is True
    assert abs(mass['mass'] - 1500.0) <= max(3.0 * mass['std'], 15.0) and 0 < mass['std'] < 30.0
    outputs = list(read_bag(out, ['/friction/tyre']))
    assert len(outputs) == n
    valid = [m.msg.mu for m in outputs if m.msg.mu_valid]
    assert len(valid) == summary['mu_valid'] and all(math.isfinite(m) for m in valid)


def test_estimate_tool_errors_are_one_line(small_bag, tmp_path):
    bag, _ = small_bag
    missing = run_exe('vehicle_dynamics_estimator', 'estimate', tmp_path / 'nope', '-o', tmp_path / 'o1')
    assert missing.returncode == 2 and 'not found' in missing.stderr and 'Traceback' not in missing.stderr
    params = tmp_path / 'bad.yaml'
    params.write_text('/**:\n  ros__parameters:\n    vehicle:\n      mass: -3.0\n')
    bad = run_exe('vehicle_dynamics_estimator', 'estimate', bag, '-o', tmp_path / 'o2', '--params', params)
    assert bad.returncode == 2 and 'vehicle.mass' in bad.stderr and 'Traceback' not in bad.stderr
    (tmp_path / 'o3').mkdir()
    exists = run_exe('vehicle_dynamics_estimator', 'estimate', bag, '-o', tmp_path / 'o3')
    assert exists.returncode == 2 and 'exists' in exists.stderr


def test_diagnostics_warn_when_the_chassis_input_falls_silent(ros_context):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    executor, node, probe, _, pub = node_and_probe(ros_context, 'probe_silent', 100)
    levels = []
    probe.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: levels.append(m.status[0].level), 10)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 5.0)
    for row in traction_drive(np.random.default_rng(0), utilisations=(0.5,), cruise=0.5)[:20]:
        pub.publish(chassis_msg(row))
    assert spin_until(executor, lambda: node.inputs == 20, 5.0)
    assert spin_until(executor, lambda: levels and levels[-1] == DiagnosticStatus.WARN, 6.0)
