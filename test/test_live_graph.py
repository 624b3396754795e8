"""The live node graph as separate processes: equal to offline, robust to restarts and bad input.

Every node is the installed executable started through ./run (what `ros2 run` runs); replay and
record are the project's own tools. Short drives keep the suite inside CI's budget.
"""
from __future__ import annotations

import json
import math
import os
import signal
import time

import numpy as np
import pytest

from conftest import run_exe, spin_until, start_exe, stop_process, wait_for_line

NODES = {'estimator_node': 'vehicle_dynamics_estimator', 'classifier_node': 'road_classifier',
         'fusion_node': 'friction_fusion'}
OUTPUTS = ['/friction/tyre', '/road/classification', '/road/classification_smoothed', '/road/particles',
           '/friction/estimate', '/friction/road_type_evidence']
SEED, PARTICLES = 11, 40


def start_node(name, *ros_args):
    args = ['--ros-args', *ros_args]
    if name == 'classifier_node':
        args += ['-p', f'seed:={SEED}', '-p', f'particles:={PARTICLES}']
    return start_exe(NODES[name], name, *args, pipe=False)


class Graph:
    def __init__(self):
        self.procs = {name: start_node(name) for name in NODES}

    def restart(self, name, sig=signal.SIGKILL):
        os.killpg(self.procs[name].pid, sig)
        self.procs[name].wait(timeout=10)
        self.procs[name] = start_node(name)

    def alive(self):
        return {name: proc.poll() is None for name, proc in self.procs.items()}

    def stop(self):
        return {name: stop_process(proc) for name, proc in self.procs.items()}


def winter(directory, total_s: float):
    """The simulator's winter scenario (random surface changes every 5-30 s) cut to ``total_s``."""
    path = directory / f'winter_{total_s:g}.yaml'
    path.write_text('segments:\n  random: {surfaces: [dry_tarmac, wet_tarmac, snow, ice], '
                    f'duration: [5.0, 30.0], total: {total_s}}}\n')
    return path


@pytest.fixture(scope='module')
def short_drive(tmp_path_factory):
    """A 60 s winter drive (frequent surface changes), written by the simulator's CLI."""
    base = tmp_path_factory.mktemp('drive')
    path = base / 'winter'
    run_exe('friction_fusion', 'simulate', '--scenario', winter(base, 60.0), '--seed', '5', '-o', path,
            check=True)
    return path


def _decoded(path, topic):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    return sorted((message_to_fields(m.msg) for m in read_bag(path, [topic])),
                  key=lambda f: (f['stamp_ns'], f.get('source', 0)))


def _assert_same(a, b, topic):
    assert len(a) == len(b), f'{topic}: {len(a)} offline vs {len(b)} live'
    skip = {'run_id', 'frame_id'}
    for x, y in zip(a, b):
        for key, value in x.items():
            if key in skip:
                continue
            if isinstance(value, (list, str)):
                assert y[key] == value, (topic, key)
            else:
                np.testing.assert_allclose(np.asarray(y[key], dtype=float), np.asarray(value, dtype=float),
                                           rtol=0, atol=1e-12, err_msg=f'{topic} {key}')


@pytest.fixture(scope='module')
def live_and_offline(short_drive, tmp_path_factory):
    work = tmp_path_factory.mktemp('live')
    offline = work / 'offline'
    run_exe('friction_fusion', 'offline', short_drive, '-o', offline, '--seed', SEED,
            '--particles', PARTICLES, check=True, timeout=600)
    graph = Graph()
    recorder = start_exe('friction_fusion', 'record', '-o', work / 'live', '--idle', '4', '--discover', '20',
                         *OUTPUTS)
    try:
        wait_for_line(recorder.stderr, 'record: ready', timeout=30)
        replay = run_exe('friction_fusion', 'replay', short_drive, '--max-rate', '--topics',
                         '/vehicle/chassis', '/road/surface', timeout=600)
        assert replay.returncode == 0, replay.stderr
        recorder.communicate(timeout=120)
        alive = graph.alive()
    finally:
        stop_process(recorder)
        graph.stop()
    return offline, work / 'live', json.loads(replay.stdout.strip().splitlines()[-1]), alive


@pytest.mark.parametrize('topic', OUTPUTS)
def test_live_graph_equals_offline(live_and_offline, topic):
    offline, live, replay, alive = live_and_offline
    assert all(alive.values()), alive
    assert replay['answered'] == replay['published']['/road/surface']   # no road measurement lost
    expected = _decoded(offline, topic)
    # the drive's valid mu and bounds that tell the particles apart: the classifier applies each
    # at the step its stamp fixes, live (behind a replay at full speed) as offline
    assert topic != '/friction/road_type_evidence' or len(expected) >= 3
    _assert_same(expected, _decoded(live, topic), topic)


def test_the_recorder_gets_a_smoothed_output_for_every_road_measurement(live_and_offline):
    """The last fixed_lag outputs come at the end of the drive, while the recorder (stopping
    after 4 s idle) still listens, not at the classifier's shutdown."""
    _, live, replay, _ = live_and_offline
    smoothed = _decoded(live, '/road/classification_smoothed')
    road = replay['published']['/road/surface']
    assert road == 1200 and len(smoothed) == road
    assert len({m['stamp_ns'] for m in smoothed}) == road


def test_live_graph_is_evaluated_like_offline(live_and_offline, short_drive):
    offline, live, _, _ = live_and_offline
    from friction_fusion.evaluation.metrics import evaluate
    a, b = evaluate(short_drive, offline), evaluate(short_drive, live)
    assert a['classification_filtered'] == b['classification_filtered']
    assert a['friction']['coverage'] == b['friction']['coverage'] == 1.0
    assert a['friction']['rmse'] == pytest.approx(b['friction']['rmse'], abs=1e-12)


class Probe:
    """An in-process node that publishes into the graph and listens to its outputs."""

    def __init__(self, context, executor):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from friction_msgs.msg import (ChassisSignals, FrictionEstimate, RoadClassification,
                                       RoadSurfaceMeasurement)
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node('probe', context=context)
        executor.add_node(self.node)
        self.executor = executor
        self.chassis = self.node.create_publisher(ChassisSignals, '/vehicle/chassis', qos)
        self.road = self.node.create_publisher(RoadSurfaceMeasurement, '/road/surface', qos)
        self.estimates, self.classes, self.diagnostics, self.diag_stamps = [], [], {}, {}
        self.node.create_subscription(FrictionEstimate, '/friction/estimate', self.estimates.append, qos)
        self.node.create_subscription(RoadClassification, '/road/classification', self.classes.append, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diag, 100)
        self.ChassisSignals, self.RoadSurfaceMeasurement = ChassisSignals, RoadSurfaceMeasurement

    def _diag(self, msg):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        for status in msg.status:
            self.diag_stamps[status.name] = stamp
            level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            self.diagnostics[status.name] = (level, {kv.key: kv.value for kv in status.values},
                                             status.message)

    def wait_matched(self, timeout=30):
        """Until the graph is connected end to end: the probe's topics matched, and a fresh
        diagnostics report from each node saying every link matched every peer in the graph."""
        from friction_io.links import unmatched_links
        # reports stamped before now may still be queued from a node that was just killed
        since = time.time()
        self.diagnostics.clear()
        names = ('road_classifier: classifier_node', 'vehicle_dynamics_estimator: estimator',
                 'friction_fusion: fusion_node')
        node = self.node

        def connected():
            return (self.chassis.get_subscription_count() > 0 and self.road.get_subscription_count() > 0
                    and all(name in self.diagnostics and self.diag_stamps[name] >= since and not unmatched_links(
                        self.diagnostics[name][1], node.count_subscribers, node.count_publishers)
                        for name in names))
        return spin_until(self.executor, connected, timeout)

    def publish_drive(self, drive, start, stop, rate=1.0, bad=None):
        """Chassis and road samples [start, stop) of a simulated drive, paced at `rate` x real time."""
        t0 = time.monotonic()
        for i in range(start, stop):
            stamp = int(drive.chassis_stamp_ns[i])
            msg = self.ChassisSignals()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            msg.wheel_speed = [float(v) for v in drive.wheel_speed[i]]
            msg.driveshaft_torque = float(drive.driveshaft_torque[i])
            msg.steering_angle = float(drive.steering_angle[i])
            msg.yaw_rate = float(drive.yaw_rate[i])
            msg.longitudinal_acceleration = float(drive.longitudinal_acceleration[i])
            msg.lateral_acceleration = float(drive.lateral_acceleration[i])
            msg.brake_active = bool(drive.brake_active[i])
            if bad is not None:
                bad(i, msg, 'chassis')
            self.chassis.publish(msg)
            if i % 5 == 0 and i // 5 < len(drive.road_stamp_ns):
                road = self.RoadSurfaceMeasurement()
                road.header.stamp = msg.header.stamp
                road.values = [float(v) for v in drive.road_values[i // 5]]
                if bad is not None:
                    bad(i, road, 'road')
                self.road.publish(road)
            wait = t0 + (i - start + 1) * 0.01 / rate - time.monotonic()
            while wait > 0:
                self.executor.spin_once(timeout_sec=min(wait, 0.005))
                wait = t0 + (i - start + 1) * 0.01 / rate - time.monotonic()


@pytest.fixture(scope='module')
def sim_drive(tmp_path_factory):
    """40 s of winter drive: the 4000 chassis samples the tests below publish."""
    from friction_fusion.sim import load_scenario, simulate_drive
    return simulate_drive(load_scenario(winter(tmp_path_factory.mktemp('scenario'), 40.0)), seed=6)


def _restarted(probe, old_run_id, old_published):
    """The new classifier reports a new run id and the new fusion node a fresh estimate count."""
    classifier = probe.diagnostics.get('road_classifier: classifier_node', (0, {}, ''))[1]
    fusion = probe.diagnostics.get('friction_fusion: fusion_node', (0, {}, ''))[1]
    return (classifier.get('run_id') not in (None, old_run_id)
            and int(fusion.get('estimates_published', old_published)) < old_published)


def test_node_restarts_during_a_drive(ros_context, sim_drive):
    context, executor = ros_context
    graph = Graph()
    try:
        probe = Probe(context, executor)
        assert probe.wait_matched()
        probe.publish_drive(sim_drive, 0, 1000, rate=4)     # 200 road measurements
        assert spin_until(executor, lambda: len(probe.estimates) >= 200, 10)
        assert spin_until(executor, lambda: 'road_classifier: classifier_node' in probe.diagnostics
                          and 'friction_fusion: fusion_node' in probe.diagnostics, 5)
        old_run = probe.diagnostics['road_classifier: classifier_node'][1]['run_id']
        graph.restart('fusion_node')
        graph.restart('classifier_node')
        assert spin_until(executor, lambda: _restarted(probe, old_run, 200), 20)
        assert probe.wait_matched()     # the restarted nodes have matched their neighbours
        n_before = len(probe.estimates)
        probe.publish_drive(sim_drive, 1000, 2000, rate=4)
        assert spin_until(executor, lambda: len(probe.estimates) >= n_before + 190, 15)
        graph.restart('estimator_node', signal.SIGTERM)
        assert probe.wait_matched()
        n_mid = len(probe.estimates)
        probe.publish_drive(sim_drive, 2000, 3000, rate=4)
        assert spin_until(executor, lambda: len(probe.estimates) >= n_mid + 190, 15)
        alive = graph.alive()
    finally:
        graph.stop()
    assert all(alive.values()), alive
    late = probe.estimates[-50:]
    assert all(e.synchronized for e in late)              # re-synchronised after the restarts
    assert all(math.isfinite(e.mu) and e.mu_variance > 0 for e in late)
    stamps = [e.header.stamp.sec * 10**9 + e.header.stamp.nanosec for e in late]
    assert stamps == sorted(stamps)


def test_bad_input_bursts_and_silence(ros_context, sim_drive):
    context, executor = ros_context
    graph = Graph()

    def bad(i, msg, kind):
        if kind == 'road' and i % 50 == 0:
            msg.values = [float('nan'), 1.0, 2.0]
        elif kind == 'road' and i % 50 == 25:
            msg.values = [0.5, 0.5]                           # wrong dimension
        elif kind == 'chassis' and i % 97 == 0:
            msg.driveshaft_torque = float('nan')
        elif kind == 'chassis' and i % 101 == 0:
            msg.header.stamp.sec -= 5                          # stamp going backwards
    try:
        probe = Probe(context, executor)
        assert probe.wait_matched()
        probe.publish_drive(sim_drive, 0, 600, rate=1, bad=bad)
        probe.publish_drive(sim_drive, 600, 1600, rate=10)     # a burst at 10x the normal rate
        assert spin_until(executor, lambda: len(probe.classes) >= 290 and len(probe.estimates) >= 280, 20)
        # then the inputs go silent: every node's diagnostics turn WARN within a few seconds
        silent = spin_until(executor, lambda: all(
            probe.diagnostics.get(name, (0,))[0] == 1 for name in (
                'road_classifier: classifier_node', 'vehicle_dynamics_estimator: estimator',
                'friction_fusion: fusion_node')), 10)
        alive = graph.alive()
        diag = dict(probe.diagnostics)
    finally:
        graph.stop()
    assert all(alive.values()), alive
    assert silent, {k: (v[0], v[2]) for k, v in diag.items()}
    classifier = diag['road_classifier: classifier_node'][1]
    rejected = {k: int(float(v)) for k, v in classifier.items() if 'reject' in k}
    assert sum(rejected.values()) >= 12 + 12, classifier    # 12 NaN + 12 wrong dimension of 320
    assert len(probe.classes) == 320 - sum(rejected.values())
