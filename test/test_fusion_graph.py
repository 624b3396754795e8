"""The live graph (estimator_node, classifier_node, fusion_node as separate processes) gives
exactly the offline pipeline's estimates, and the fusion node carries on through a restart of
both neighbours, re-synchronising with the classifier."""
from __future__ import annotations

import json
import threading
import time

import numpy as np

from conftest import ROOT, run_exe, start_exe, stop_process

CALIBRATION = ROOT / 'bags' / 'calibration'
CLASSIFIER_PARAMS = ROOT / 'src' / 'road_classifier' / 'config' / 'default.yaml'
INPUTS = ('/vehicle/chassis', '/road/surface', '/ground_truth/road')
# a domain of its own: other suites' graphs on the default test domain must not mix in
ENV = {'ROS_DOMAIN_ID': '87'}


def cut_bag(source, target, start_s, end_s):
    """The messages of ``source`` stamped in [start, end) seconds after its first stamp."""
    from friction_io.bag import BagWriter, read_bag
    messages = list(read_bag(source, INPUTS))
    t0 = min(m.stamp_ns for m in messages)
    with BagWriter(target) as writer:
        for m in messages:
            if t0 + start_s * 1e9 <= m.stamp_ns < t0 + end_s * 1e9:
                writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)


def read_sorted(path, topic):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    return sorted((message_to_fields(m.msg) for m in read_bag(path, [topic])), key=lambda f: f['stamp_ns'])


class Listener:
    """Collects /friction/estimate, /road/classification_smoothed and /diagnostics on the test's
    domain, spinning in a thread."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from friction_msgs.msg import FrictionEstimate, RoadClassification
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(ENV['ROS_DOMAIN_ID']))
        self.node = rclpy.create_node('graph_listener', context=self.context)
        self.estimates, self.diagnostics, self.smoothed = [], [], []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(FrictionEstimate, '/friction/estimate', self.estimates.append, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, qos)
        self.node.create_subscription(RoadClassification, '/road/classification_smoothed', self.smoothed.append, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def wait_for(self, count, timeout):
        deadline = time.monotonic() + timeout
        while len(self.estimates) < count and time.monotonic() < deadline:
            time.sleep(0.05)

    def close(self):
        import rclpy
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def replay(bag):
    proc = run_exe('friction_fusion', 'replay', bag, '--max-rate', '--topics', '/vehicle/chassis',
                   '/road/surface', '--wait-subscribers', '10', timeout=120, env=ENV)
    assert proc.returncode == 0, proc.stderr


def test_live_graph_equals_offline_and_survives_restarts_of_its_neighbours(tmp_path):
    from friction_io.convert import message_to_fields
    first, second = tmp_path / 'first', tmp_path / 'second'
    cut_bag(CALIBRATION, first, 0.0, 15.0)     # 300 road steps, dry tarmac
    cut_bag(CALIBRATION, second, 15.0, 25.0)   # 200 more, into wet tarmac
    offline = run_exe('friction_fusion', 'offline', first, '-o', tmp_path / 'offline', timeout=120)
    assert offline.returncode == 0, offline.stderr

    classifier_args = ('road_classifier', 'classifier_node', '--ros-args', '--params-file', CLASSIFIER_PARAMS)
    processes = {'estimator': start_exe('vehicle_dynamics_estimator', 'estimator_node', env=ENV),
                 'classifier': start_exe(*classifier_args, env=ENV),
                 # a long wait for the tyre stream: the result must not depend on the machine's load
                 'fusion': start_exe('friction_fusion', 'fusion_node', '--ros-args', '-p',
                                     'tyre_wait_timeout:=2.0', env=ENV)}
    listener = Listener()
    try:
        time.sleep(2.0)
        replay(first)
        # both neighbours restart; the classifier, stopped by SIGINT, first publishes the
        # fixed-lag marginals it still owed: one smoothed classification per measurement
        classifier_out = stop_process(processes['classifier'])
        time.sleep(0.2)
        smoothed_first_run = sorted(stamp_ns(m) for m in listener.smoothed)
        stop_process(processes['estimator'])
        processes['classifier'] = start_exe(*classifier_args, env=ENV)
        processes['estimator'] = start_exe('vehicle_dynamics_estimator', 'estimator_node', env=ENV)
        time.sleep(1.0)
        replay(second)
        listener.wait_for(500, timeout=10)
        time.sleep(1.5)   # a diagnostics period after the last estimate
    finally:
        listener.close()
        outputs = {name: stop_process(proc) for name, proc in reversed(list(processes.items()))}
    for name in ('estimator', 'classifier', 'fusion'):
        assert 'Traceback' not in outputs[name][1], (name, outputs[name][1])
    assert 'Traceback' not in classifier_out[1], classifier_out[1]

    live = sorted((message_to_fields(m) for m in listener.estimates), key=lambda f: f['stamp_ns'])
    expected = read_sorted(tmp_path / 'offline', '/friction/estimate')
    assert len(expected) == 300 and len(live) == 500
    assert smoothed_first_run == [e['stamp_ns'] for e in expected]
    for got, want in zip(live[:300], expected):
        assert got['stamp_ns'] == want['stamp_ns']
        for key in ('type_mu', 'type_mu_variance', 'type_mu_lower_quantile'):
            np.testing.assert_array_equal(got[key], want[key])
        for key in ('road_type', 'mu', 'mu_best_particle', 'mu_measurements_fused', 'synchronized'):
            assert got[key] == want[key], key
    # the restarted classifier is a new run: one unsynchronised estimate, then in sync again,
    # with what was learnt kept as the new prior
    assert [e['synchronized'] for e in live[299:303]] == [True, False, True, True]
    np.testing.assert_allclose(live[300]['type_mu'], live[299]['type_mu'], atol=0.02)
    statuses = [s for array in listener.diagnostics for s in array.status
                if s.name == 'friction_fusion: fusion_node']
    values = {kv.key: kv.value for kv in statuses[-1].values}
    assert values['resyncs'] == '1' and values['estimates_published'] == '500'
    # every node reports how many peers each of its links has matched (what replay waits for)
    last = {s.name: {kv.key: kv.value for kv in s.values} for array in listener.diagnostics for s in array.status}
    assert int(values['matched_publishers /road/particles']) == 1
    assert int(values['matched_publishers /friction/tyre']) == 1
    assert int(values['matched_subscribers /friction/estimate']) >= 1      # the listener
    classifier = last['road_classifier: classifier_node']
    assert int(classifier['matched_subscribers /road/particles']) == 1       # the fusion node
    assert int(classifier['matched_subscribers /road/classification_smoothed']) == 1    # the listener
    estimator = last['vehicle_dynamics_estimator: estimator']
    assert int(estimator['matched_subscribers /friction/tyre']) == 1
    assert not any(key.endswith(('/rosout', '/parameter_events', '/diagnostics')) for key in estimator)


def test_replay_with_clock_into_nodes_on_sim_time_and_a_topic_nobody_reads(tmp_path):
    """--clock with every node on use_sim_time: the nodes' diagnostics run on the steady clock,
    so replay hears them before it publishes /clock and starts on a connected graph; the default
    topics include /ground_truth/road, which no node reads: published anyway after a short grace,
    with one line saying so, and nothing of the inputs lost."""
    bag = tmp_path / 'short'
    cut_bag(CALIBRATION, bag, 0.0, 5.0)                       # 100 road measurements
    sim = ('--ros-args', '-p', 'use_sim_time:=true')
    processes = [start_exe('vehicle_dynamics_estimator', 'estimator_node', *sim, env=ENV),
                 start_exe('road_classifier', 'classifier_node', *sim, '--params-file', CLASSIFIER_PARAMS, env=ENV),
                 start_exe('friction_fusion', 'fusion_node', *sim, env=ENV)]
    try:
        proc = run_exe('friction_fusion', 'replay', bag, '--max-rate', '--clock', '--wait-subscribers', '30',
                       timeout=120, env=ENV)
    finally:
        outputs = [stop_process(p) for p in processes]
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary['published']['/road/surface'] == summary['answered'] == 100
    assert summary['published']['/ground_truth/road'] == 100
    warnings = [line for line in proc.stderr.splitlines() if line.startswith('replay:')]
    assert warnings == ['replay: no subscriber on /ground_truth/road; publishing anyway'], proc.stderr
    assert all('Traceback' not in err for _, err in outputs)
