"""A simulated drive through our DBC and back: the CAN log route gives the bag route's results.

Offline: simulate -> CAN log (.blf) -> import_can (--with the drive's bag) -> offline, against
offline on the drive's bag. Live: can_bridge on a python-can virtual bus fed by a player of the
same log at its recorded timing, the estimator node after it, against the estimator over the
imported bag.
"""
from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from conftest import spin_until

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / 'test' / 'scenarios'


def drive_with_log(tmp_path, scenario: str, seed: int):
    from friction_fusion.sim.can_log import write_can_log
    from friction_fusion.sim.drive import simulate_drive, write_bag
    from friction_fusion.sim.scenario import load_scenario
    drive = simulate_drive(load_scenario(SCENARIOS / scenario), seed=seed)
    write_bag(drive, tmp_path / 'drive')
    frames = write_can_log(drive, tmp_path / 'drive.blf')
    return drive, frames


def test_offline_through_the_can_log_matches_offline_on_the_bag(tmp_path):
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.evaluation.compare import compare_runs
    from vehicle_dynamics_estimator.can_import import import_can
    _, frames = drive_with_log(tmp_path, 'can_round_trip.yaml', seed=3)
    imported = import_can([tmp_path / 'drive.blf'], tmp_path / 'can', with_bag=tmp_path / 'drive')
    assert imported['decoder']['mapped_frames'] == frames and imported['decoder']['stale_samples'] == 0
    assert imported['written']['/vehicle/chassis'] == 5000 and imported['written']['/road/surface'] == 1000
    run_offline(tmp_path / 'drive', tmp_path / 'out_bag', show_progress=False)
    run_offline(tmp_path / 'can', tmp_path / 'out_can', show_progress=False)
    c = compare_runs(tmp_path / 'drive', tmp_path / 'out_bag', tmp_path / 'out_can')
    assert c['valid_mu_a'] >= 2 and abs(c['valid_mu_a'] - c['valid_mu_b']) <= 1, c
    assert c['max_mu_difference'] <= 0.01 and c['max_start_difference_s'] <= 0.05, c
    assert c['estimates_compared'] == 1000 and c['max_lower_quantile_difference'] <= 0.01, c
    for kind, wrong in c['misclassified_a'].items():
        assert abs(wrong - c['misclassified_b'][kind]) <= 2, c


def valid_mu_of(chassis_fields):
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    estimator = VehicleDynamicsEstimator.from_params({})
    out = []
    for fields in chassis_fields:
        out += [(o['mu'], o['mu_variance']) for o in estimator.process(fields) if o.get('mu_valid')]
    return out


def test_live_bridge_on_a_virtual_bus_gives_the_bag_routes_valid_mu(ros_context, tmp_path):
    import can
    from diagnostic_msgs.msg import DiagnosticArray
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    from friction_msgs.msg import TyreFrictionMeasurement
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    from vehicle_dynamics_estimator.can_import import import_can
    from vehicle_dynamics_estimator.node import EstimatorNode

    drive_with_log(tmp_path, 'can_tiny.yaml', seed=1)
    import_can([tmp_path / 'drive.blf'], tmp_path / 'can')
    bag_route = valid_mu_of({**message_to_fields(m.msg), 'stamp_ns': m.stamp_ns, 'frame_id': ''}
                            for m in read_bag(tmp_path / 'can'))
    assert len(bag_route) == 1

    context, executor = ros_context
    channel = f'live_{tmp_path.name}'
    bridge = CanBridgeNode(bus_factory=lambda: can.Bus(interface='virtual', channel=channel), context=context)
    estimator = EstimatorNode(context=context)
    probe = Node('can_probe', context=context)
    tyre, diagnostics = [], []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probe.create_subscription(TyreFrictionMeasurement, '/friction/tyre', tyre.append, qos)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 100)
    for node in (bridge, estimator, probe):
        executor.add_node(node)
    assert spin_until(executor, lambda: bridge.publisher.get_subscription_count() > 0 and bridge.reader.connected, 10.0)

    done = threading.Event()

    def play():
        from vehicle_dynamics_estimator.can_player import play as play_log
        bus = can.Bus(interface='virtual', channel=channel, preserve_timestamps=True)

        def corrupt(k):           # corrupt frames mid-drive: a short wheel-speed frame, an unknown ID
            if k == 1000:
                now = time.time()
                bus.send(can.Message(timestamp=now, arbitration_id=176, data=b'\x01\x02', is_extended_id=False))
                bus.send(can.Message(timestamp=now, arbitration_id=0x555, data=b'\x00' * 8, is_extended_id=False))
        try:
            play_log(can.LogReader(str(tmp_path / 'drive.blf')), bus, after_send=corrupt)
        finally:
            bus.shutdown()
            done.set()

    player = threading.Thread(target=play, daemon=True)
    player.start()
    assert spin_until(executor, done.is_set, 30.0)
    valid = lambda: [m for m in tyre if m.mu_valid and m.source == TyreFrictionMeasurement.SOURCE_LONGITUDINAL]
    spin_until(executor, lambda: len(valid()) >= len(bag_route), 3.0)

    def bridge_values():
        for array in reversed(diagnostics):
            for status in array.status:
                if status.name == 'vehicle_dynamics_estimator: can_bridge':
                    return {kv.key: kv.value for kv in status.values}
        return {}

    # /diagnostics once per second: one from after the last frame
    assert spin_until(executor, lambda: int(bridge_values().get('mapped_frames', 0)) == 6000, 3.0)
    values = bridge_values()
    assert int(values['wrong_length']) == 1 and int(values['unknown_id']) == 1 and values['connected'] == 'True'
    assert int(values['published']) >= 1150
    # the live sample grid's phase against the frames is not the log's, so a fit window can close
    # a sample apart and its mu differ from the bag route's by a few thousandths (0.741 against
    # 0.753 has been seen, sigma 0.046): each route must read the wet road (0.75) within its own
    # stated 3 sigma, and the two routes, which see the same frames, agree within one sigma
    live = [(m.mu, m.mu_variance) for m in tyre
            if m.mu_valid and m.source == TyreFrictionMeasurement.SOURCE_LONGITUDINAL]
    assert len(live) >= 1
    for mu, variance in live + bag_route:
        assert 0.0 < variance < 0.01 and abs(mu - 0.75) <= 3.0 * variance ** 0.5, (live, bag_route)
    (bag_mu, bag_variance), = bag_route
    assert any(abs(mu - bag_mu) <= bag_variance ** 0.5 for mu, _ in live), (live, bag_route)


def test_bridge_parameters_carry_ranges_and_a_bad_mapping_is_one_line(ros_context, tmp_path):
    from friction_io.cli import UserError
    from rclpy.parameter import Parameter
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    context, _ = ros_context
    config = ROOT / 'src' / 'vehicle_dynamics_estimator' / 'config'
    lacking = tmp_path / 'lacking.yaml'
    lacking.write_text((config / 'friction_sim_can.yaml').read_text().replace('WHEEL_SPEED_RR', 'WHEEL_SPEED_RR2'))
    with pytest.raises(UserError, match="no signal 'WHEEL_SPEED_RR2' in message WHEEL_SPEEDS"):
        CanBridgeNode(context=context, bus_factory=lambda: None, parameter_overrides=[
            Parameter('dbc_file', value=str(config / 'friction_sim.dbc')), Parameter('mapping_file', value=str(lacking))])
    node = CanBridgeNode(context=context, bus_factory=lambda: (_ for _ in ()).throw(OSError('no device')))
    try:
        rate = node.describe_parameter('publish_rate')
        assert (rate.floating_point_range[0].from_value, rate.floating_point_range[0].to_value) == (1.0, 1000.0)
        assert 'Hz' in rate.description and node.describe_parameter('queue_depth').integer_range[0].to_value == 100000
        assert node.get_parameter('interface').value == 'socketcan'
    finally:
        node.destroy_node()
