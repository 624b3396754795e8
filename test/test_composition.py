"""The parts of the composed graph: links handed over in process (friction_io.handover) and the
wait-set loop every node spins in (friction_io.waitset)."""
from __future__ import annotations

import time

import pytest

from friction_io.handover import (FieldsPublisher, Handover, HandedOverPublisher, create_publisher,
                                  create_subscription)


class FakePublisher:
    topic_name = '/friction/tyre'

    def __init__(self, subscribers):
        self.subscribers, self.published = subscribers, []

    def get_subscription_count(self):
        return self.subscribers

    def publish(self, msg):
        self.published.append(msg)


class FakeNode:
    def __init__(self):
        self.errors, self.subscriptions = [], []

    def get_logger(self):
        node = self

        class Logger:
            def error(self, text, **_):
                node.errors.append(text)
        return Logger()

    def create_publisher(self, _type, topic, _qos):
        publisher = FakePublisher(0)
        publisher.topic_name = topic
        return publisher

    def create_subscription(self, _type, topic, callback, _qos, raw=False):
        self.subscriptions.append((topic, callback, raw))
        return topic


def _tyre_fields(i):
    from friction_msgs.msg import TyreFrictionMeasurement
    fields = {name: 0.0 for name in TyreFrictionMeasurement.get_fields_and_field_types() if name != 'header'}
    fields.update(mu=0.1 * i, mu_valid=bool(i % 2), source=0, driving_condition=3,
                  excitation_start_ns=i, excitation_end_ns=i + 1)
    return fields


def test_handed_over_fields_reach_each_consumer_once_in_order_as_the_message_carries_them():
    from friction_io.convert import message_to_fields, to_rclpy
    from friction_msgs.msg import TyreFrictionMeasurement
    handover = Handover(['/friction/tyre'])
    node = FakeNode()
    got, other = [], []
    assert create_subscription(node, TyreFrictionMeasurement, '/friction/tyre', got.append, None, handover) is None
    assert node.subscriptions == []                     # no DDS subscription: fed only in process
    create_subscription(node, TyreFrictionMeasurement, '/road/surface', other.append, None, handover)
    assert [(topic, raw) for topic, _, raw in node.subscriptions] == [('/road/surface', True)]
    publisher = create_publisher(node, TyreFrictionMeasurement, '/friction/tyre', None, handover)
    assert isinstance(publisher, HandedOverPublisher)
    plain = create_publisher(node, TyreFrictionMeasurement, '/friction/estimate', None, handover)
    assert isinstance(plain, FieldsPublisher) and not isinstance(plain, HandedOverPublisher)
    for i in range(5):
        publisher.publish_fields(_tyre_fields(i), 1000 + i, 'base')
    assert len(got) == 5
    for i, fields in enumerate(got):     # what a consumer in another process would read
        expected = message_to_fields(to_rclpy(TyreFrictionMeasurement, _tyre_fields(i), 1000 + i, 'base'))
        assert fields.keys() == expected.keys()
        assert all(type(fields[k]) is type(expected[k]) and fields[k] == expected[k] for k in expected)
    assert got[3]['stamp_ns'] == 1003 and got[3]['mu_valid'] is True and got[2]['mu'] == 0.2
    assert publisher.publisher.published == []       # nobody outside listens: nothing serialised
    plain.publish_fields(_tyre_fields(0), 5)
    assert plain.publisher.published == []
    assert handover.counts() == {'/friction/tyre': 1}


def test_observers_outside_get_every_message_and_a_failing_consumer_harms_no_one():
    from friction_msgs.msg import TyreFrictionMeasurement
    dds = FakePublisher(subscribers=1)
    node = FakeNode()
    got = []

    def broken(_fields):
        raise ValueError('bad')
    publisher = HandedOverPublisher(dds, TyreFrictionMeasurement, [(broken, node), (got.append, node)])
    for i in range(3):
        publisher.publish_fields(_tyre_fields(i), i)
    # serialized from the fields (friction_io.cdr), the bytes of the message they make
    from rclpy.serialization import deserialize_message
    sent = [deserialize_message(data, TyreFrictionMeasurement) for data in dds.published]
    assert all(isinstance(data, bytes) for data in dds.published)
    assert [m.header.stamp.nanosec for m in sent] == [0, 1, 2] and [m.mu for m in sent] == [0.0, 0.1, 0.2]
    assert [f['stamp_ns'] for f in got] == [0, 1, 2]
    assert publisher.topic_name == '/friction/tyre' and publisher.get_subscription_count() == 1
    assert publisher.consumer_errors == 3 and len(node.errors) == 3 and 'bad' in node.errors[0]


def test_whether_an_observer_listens_is_asked_once_per_check_period_and_on_request():
    from friction_msgs.msg import TyreFrictionMeasurement
    dds = FakePublisher(subscribers=0)
    asked = []
    count = dds.get_subscription_count
    dds.get_subscription_count = lambda: asked.append(1) or count()
    publisher = FieldsPublisher(dds, TyreFrictionMeasurement)
    publisher.observer_check_period = 3600.0
    for i in range(5):
        publisher.publish_fields(_tyre_fields(i), i)
    assert len(asked) == 1 and dds.published == []         # asked at the first message only
    dds.subscribers = 1                                     # an observer matches meanwhile
    publisher.publish_fields(_tyre_fields(5), 5)
    assert dds.published == []                              # not yet looked again
    assert publisher.get_subscription_count() == 1          # asking looks again
    publisher.publish_fields(_tyre_fields(6), 6)
    assert len(dds.published) == 1 and len(asked) == 2
    eager = FieldsPublisher(dds, TyreFrictionMeasurement)
    eager.observer_check_period = 0.0                       # every message looks
    eager.publish_fields(_tyre_fields(7), 7)
    dds.subscribers = 0
    eager.publish_fields(_tyre_fields(8), 8)
    assert len(dds.published) == 2 and len(asked) == 4


def test_a_dds_subscription_decodes_to_fields_and_counts_what_does_not_decode():
    from rclpy.serialization import serialize_message

    from friction_io.convert import message_to_fields
    from friction_io.handover import malformed_count
    from friction_msgs.msg import ChassisSignals
    node = FakeNode()
    got = []
    create_subscription(node, ChassisSignals, '/vehicle/chassis', got.append, None)
    (_, callback, raw), = node.subscriptions
    assert raw
    msg = ChassisSignals(wheel_speed=[1.0, 2.0, 3.0, 4.0], driveshaft_torque=55.5, brake_active=True)
    msg.header.stamp.sec, msg.header.frame_id = 3, 'base_link'
    data = serialize_message(msg)
    callback(data)
    callback(data[:20])                       # cut short
    callback(b'\x07\x07\x00\x00' + data[4:])   # no CDR encapsulation
    assert len(got) == 1 and callback.malformed == 2 and len(node.errors) == 2

    class Sub:                                # what malformed_count reads of an rclpy node
        pass
    sub = Sub()
    sub.callback = callback
    node.subscriptions = [sub]
    assert malformed_count(node) == 2
    expected = message_to_fields(msg)
    assert got[0]['stamp_ns'] == 3_000_000_000 and got[0]['frame_id'] == 'base_link'
    assert list(got[0]['wheel_speed']) == [1.0, 2.0, 3.0, 4.0] and got[0]['brake_active'] is True
    assert got[0].keys() == expected.keys()


def _spin_until_matched(executor, publishers, deadline: float) -> None:
    """Spin ``executor`` until every publisher has a matched subscription (or ``deadline``)."""
    while not all(p.get_subscription_count() for p in publishers) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


@pytest.fixture
def context():
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def test_wait_set_loop_delivers_every_message_once_in_order_and_fires_timers(context):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32
    from std_srvs.srv import Trigger

    from friction_io.waitset import WaitSetExecutor
    node = rclpy.create_node('waitset_probe', context=context)
    try:
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        got, ticks = [], []
        node.create_subscription(UInt32, '/waitset_probe', lambda msg: got.append(msg.data), qos)
        publisher = node.create_publisher(UInt32, '/waitset_probe', qos)
        node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
        executor = WaitSetExecutor(context=context, max_batch=7)
        executor.add_node(node)
        deadline = time.monotonic() + 10
        _spin_until_matched(executor, [publisher], deadline)
        for i in range(500):
            publisher.publish(UInt32(data=i))
        while (len(got) < 500 or len(ticks) < 3) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got == list(range(500))           # none lost, none twice, in order, in batches of 7
        assert len(ticks) >= 3
        client_node = rclpy.create_node('waitset_client', context=context)
        client_node.create_client(Trigger, '/nothing')
        with pytest.raises(ValueError, match='clients'):
            executor.add_node(client_node)
        client_node.destroy_node()
    finally:
        node.destroy_node()


def _loop_with_two_queued_topics(context, name: str, shutdown_at_a2):
    """A wait-set loop over a node with topics a and b, ten messages queued on each; a's
    callback calls ``shutdown_at_a2()`` at its message 2. (executor, {topic: data taken})."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32

    from friction_io.waitset import WaitSetExecutor
    node = rclpy.create_node(name, context=context)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    got = {'a': [], 'b': []}

    def on_a(msg):
        got['a'].append(msg.data)
        if msg.data == 2:
            shutdown_at_a2()
    node.create_subscription(UInt32, f'/{name}_a', on_a, qos)
    node.create_subscription(UInt32, f'/{name}_b', lambda msg: got['b'].append(msg.data), qos)
    publishers = [node.create_publisher(UInt32, f'/{name}_{topic}', qos) for topic in 'ab']
    executor = WaitSetExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + 10
    _spin_until_matched(executor, publishers, deadline)
    for publisher in publishers:
        for i in range(10):
            publisher.publish(UInt32(data=i))
    time.sleep(0.5)                             # every message queued before the loop looks
    return executor, got


def test_the_wait_set_loop_stops_taking_messages_once_its_context_is_shut_down(context):
    """A shutdown inside a callback through the context (its callbacks run): the rest of that
    subscription's queue and the other subscription's are left."""
    executor, got = _loop_with_two_queued_topics(context, 'waitset_shutdown', lambda: context.shutdown())
    executor.spin_once(timeout_sec=1.0)
    assert got == {'a': [0, 1, 2], 'b': []}


def test_a_shutdown_that_bypasses_the_contexts_callbacks_stops_the_loop_at_the_next_subscription():
    """rcl_shutdown directly, as rclpy's own signal handler does it: seen at the next
    subscription's turn."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    executor, got = _loop_with_two_queued_topics(context, 'waitset_bypass', lambda: context.handle.shutdown())
    executor.spin_once(timeout_sec=1.0)
    assert got['a'] == list(range(10)) and got['b'] == []     # a's queue taken, b's left
    assert not context.ok()


def test_wait_set_loop_answers_parameter_requests_within_its_check_period(context):
    """The parameter services are served with the waitables, once per check_period, not in
    every wake-up (they were half of a wake-up's cost): a request still gets its answer."""
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor

    from friction_io.waitset import WaitSetExecutor
    node = rclpy.create_node('waitset_params', context=context)
    client_node = rclpy.create_node('waitset_param_client', context=context)
    try:
        node.declare_parameter('queue_depth', 17)
        executor = WaitSetExecutor(context=context, check_period=0.2)
        executor.add_node(node)
        client = client_node.create_client(GetParameters, '/waitset_params/get_parameters')
        client_executor = SingleThreadedExecutor(context=context)
        client_executor.add_node(client_node)
        deadline = time.monotonic() + 10
        while not client.service_is_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            client_executor.spin_once(timeout_sec=0.05)
        futures = [client.call_async(GetParameters.Request(names=['queue_depth'])) for _ in range(3)]
        while not all(f.done() for f in futures) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            client_executor.spin_once(timeout_sec=0.05)
        assert [f.result().values[0].integer_value for f in futures] == [17, 17, 17]   # all queued ones
    finally:
        client_node.destroy_node()
        node.destroy_node()


def test_a_deferred_input_waits_for_the_loops_next_wake_up_unless_needed(context):
    """friction_io.waitset deferred inputs: a deferred subscription's messages do not wake the
    loop; they are taken, in order and all of them, first in the next wake-up the loop makes for
    anything else (a message on another topic, a timeout), and at once while needed() is true."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32

    from friction_io.waitset import WaitSetExecutor
    node = rclpy.create_node('waitset_defer', context=context)
    try:
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        order = []
        node.create_subscription(UInt32, '/defer_slow', lambda m: order.append(('slow', m.data)), qos)
        node.create_subscription(UInt32, '/defer_fast', lambda m: order.append(('fast', m.data)), qos)
        slow = node.create_publisher(UInt32, '/defer_slow', qos)
        fast = node.create_publisher(UInt32, '/defer_fast', qos)
        needed = [False]
        executor = WaitSetExecutor(context=context, check_period=60.0)
        executor.add_node(node)
        executor.defer('/defer_slow', 30.0, needed=lambda: needed[0])
        with pytest.raises(ValueError, match='positive'):
            executor.defer('/defer_fast', 0.0)
        deadline = time.monotonic() + 10
        _spin_until_matched(executor, [slow, fast], deadline)
        executor.spin_once(timeout_sec=0.05)

        def spin_once(timeout):
            start = time.monotonic()
            executor.spin_once(timeout_sec=timeout)
            return time.monotonic() - start
        for i in range(5):
            slow.publish(UInt32(data=i))
        assert spin_once(0.6) >= 0.5           # they did not wake the loop: it slept to its timeout
        assert order == [('slow', i) for i in range(5)]      # ... and took them all when it woke
        slow.publish(UInt32(data=5))
        slow.publish(UInt32(data=6))
        fast.publish(UInt32(data=100))
        for _ in range(20):
            if len(order) >= 8:
                break
            assert spin_once(5.0) < 4.0        # woken by the fast message
        assert order[5:] == [('slow', 5), ('slow', 6), ('fast', 100)]
        needed[0] = True                     # a consumer waits for the slow stream: it wakes the loop
        slow.publish(UInt32(data=7))
        for _ in range(20):
            if len(order) >= 9:
                break
            assert spin_once(5.0) < 4.0
        assert order[-1] == ('slow', 7)
    finally:
        node.destroy_node()


def test_the_wait_set_loop_runs_idle_work_when_nothing_is_ready_and_sleeps_without_it(context):
    """friction_io.waitset idle work: while pending() says there is work, a look at the wait set
    does not block and, finding nothing ready, runs one slice; without work the loop sleeps."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32

    from friction_io.waitset import WaitSetExecutor
    node = rclpy.create_node('waitset_idle', context=context)
    try:
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        got, slices = [], []
        node.create_subscription(UInt32, '/idle_probe', lambda m: got.append(m.data), qos)
        publisher = node.create_publisher(UInt32, '/idle_probe', qos)
        executor = WaitSetExecutor(context=context, check_period=60.0)
        executor.add_node(node)
        executor.add_idle_work(lambda: len(slices) < 5, lambda: slices.append(len(got)))
        deadline = time.monotonic() + 10
        _spin_until_matched(executor, [publisher], deadline)
        slices.clear()
        start = time.monotonic()
        for _ in range(5):
            executor.spin_once(timeout_sec=5.0)
        assert len(slices) == 5 and time.monotonic() - start < 4.0    # one slice a look, no sleep
        start = time.monotonic()
        executor.spin_once(timeout_sec=0.3)
        assert len(slices) == 5 and time.monotonic() - start >= 0.25  # no work left: it slept
        # a message is served before a slice: the look that finds it ready runs no slice
        slices.clear()
        publisher.publish(UInt32(data=1))
        while not got and time.monotonic() < deadline:
            before = len(slices)
            executor.spin_once(timeout_sec=0.05)
            if got:
                assert len(slices) == before
        assert got == [1]
    finally:
        node.destroy_node()


def test_bench_graph_reads_the_machines_steal_time():
    """bench_graph's ``machine`` figures: the hypervisor's steal from /proc/stat, never negative."""
    from friction_fusion.bench.graph import _machine, machine_steal_s
    first = machine_steal_s()
    assert first >= 0.0
    assert machine_steal_s() >= first
    figures = _machine(first, 1.0)
    assert 0.0 <= figures['steal_fraction'] <= 1.0 and figures['cpus'] >= 1 and len(figures['load_average']) == 3


def test_bench_graph_answers_carry_each_road_measurements_publication_time():
    """An estimate's latency is measured from its road measurement's publication, which the
    latency CSV keeps (to put a trace of the graph beside it); a stamp answered twice counts once."""
    from types import SimpleNamespace

    from friction_fusion.bench.graph import _answer
    sent_at, latency, answered = {5_000_000_001: time.monotonic() - 0.004}, [], []
    msg = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=5, nanosec=1)))
    sent = sent_at[5_000_000_001]
    _answer(msg, sent_at, latency, answered)
    _answer(msg, sent_at, latency, answered)
    assert len(answered) == 1 and answered[0][0] == 5_000_000_001 and answered[0][2] == sent
    assert 0.004 <= answered[0][1] < 5.0 and sent_at == {5_000_000_001: None}
