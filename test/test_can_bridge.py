"""can_bridge's reading of the bus: samples published ``sample_delay`` after their instants,
``samples_per_read`` of them per wake-up of the reader, unmapped IDs and late frames counted,
corrupt frames in a batch counted, the receive filter set from the mapping where the interface
filters below Python, and a reader that wakes per period, not per frame."""
from __future__ import annotations

import time

import pytest

from test_can_core import FIELDS, frames_of

MS = 1_000_000


def _no_bus():
    raise OSError('no device')


def bridge_node(context, **params):
    """A bridge whose reader never opens a bus: the test calls its handlers on a clock of its own."""
    from rclpy.parameter import Parameter
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    node = CanBridgeNode(context=context, bus_factory=_no_bus,
                         parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    node.reader.stop()
    published = []
    node._publish = lambda samples: published.extend(s['stamp_ns'] for s in samples)
    return node, published


def messages(plan, t_s: float):
    import can
    return [can.Message(timestamp=t_s, arbitration_id=frame_id, data=data, is_extended_id=False)
            for frame_id, data in frames_of(plan, FIELDS)]


def test_samples_go_out_sample_delay_after_their_instant_in_reads_of_samples_per_read(ros_context):
    import can
    context, _ = ros_context
    node, published = bridge_node(context, sample_delay=0.004, samples_per_read=3)
    try:
        clock = {'now': 0}
        node.clock_ns = lambda: clock['now']
        base = (time.time_ns() // (10 * MS)) * 10 * MS        # a 10 ms grid instant of this host's clock
        for k in range(6):                                      # every message once each 10 ms, 1 ms before
            clock['now'] = base + k * 10 * MS
            node.on_frames(messages(node.mapping, (base + (k * 10 - 1) * MS) / 1e9))
        unmapped = can.Message(timestamp=(base + 51 * MS) / 1e9, arbitration_id=0x555, data=b'\0' * 8,
                               is_extended_id=False)
        clock['now'] = base + 52 * MS
        node.on_frames([unmapped])                              # proves the instant at 50 ms complete
        assert published == [base + k * 10 * MS for k in range(6)]
        counts = node.decoder.counters
        assert counts['unknown_id'] == 1 and counts['mapped_frames'] == 30 and counts['frames'] == 31
        # the tick: nothing more before 60 ms + delay; the reader is told to wake 4 ms after the
        # third instant from now (80 ms)
        clock['now'] = base + 56 * MS
        assert node.publish_samples() == pytest.approx(0.028, abs=1e-9)
        clock['now'] = base + 63 * MS
        assert node.publish_samples() == pytest.approx(0.021, abs=1e-9)
        assert published[-1] == base + 50 * MS
        clock['now'] = base + 65 * MS
        node.publish_samples()
        assert published[-1] == base + 60 * MS                  # 4 ms after its instant, from the held values
        # a frame stamped before the last published instant arrived after it: late, not lost
        clock['now'] = base + 66 * MS
        node.on_frames(messages(node.mapping, (base + 58 * MS) / 1e9)[:1])
        assert node.decoder.counters['late_frames'] == 1
        # silent: every signal stale by the next instant -> the reader blocks for the next frame
        clock['now'] = base + 200 * MS
        assert node.publish_samples() is None
    finally:
        node.destroy_node()


def test_corrupt_frames_in_a_batch_are_counted_never_raised(ros_context):
    import can
    context, _ = ros_context
    node, published = bridge_node(context)
    try:
        t = time.time()
        batch = messages(node.mapping, t) + [
            can.Message(timestamp=t, arbitration_id=176, data=b'\x01', is_extended_id=False),
            can.Message(timestamp=t, arbitration_id=176, data=None, is_extended_id=False),
            can.Message(timestamp=t, arbitration_id=0x1ABCDEF, data=b'\0' * 8, is_extended_id=True),
            can.Message(timestamp=t, arbitration_id=176, is_error_frame=True),
            can.Message(timestamp=t, arbitration_id=0x7, is_error_frame=True),
            can.Message(timestamp=t, arbitration_id=176, is_remote_frame=True, dlc=8, is_extended_id=False),
            can.Message(timestamp=float('nan'), arbitration_id=304, data=b'\0' * 8, is_extended_id=False),
            can.Message(timestamp=1e30, arbitration_id=0x555, data=b'\0' * 8, is_extended_id=False)]
        node.on_frames(batch)
        c = node.decoder.counters
        assert (c['wrong_length'], c['unknown_id'], c['error_frames'], c['remote_frames']) == (2, 2, 2, 1)
        assert c['frames'] == len(batch) and c['mapped_frames'] == len(batch) - 7
    finally:
        node.destroy_node()


def test_receive_filter_from_the_mapping_only_where_the_interface_applies_it(ros_context):
    import can
    from can.interfaces.virtual import VirtualBus
    context, _ = ros_context

    class KernelFiltered(VirtualBus):            # an interface that filters below Python, as socketcan
        def _apply_filters(self, filters):
            self.applied = filters

    node, _ = bridge_node(context)
    off, _ = bridge_node(context, receive_filter=False)
    try:
        bus = KernelFiltered(channel=f'filter_{time.monotonic_ns()}')
        node._configure_bus(bus)
        keys = sorted(f['can_id'] | (f['extended'] << 31) for f in bus.applied)
        assert keys == sorted(node.mapping.messages) and all(f['can_mask'] == 0x7FF for f in bus.applied)
        assert node.receive_filter == f'{len(keys)} IDs'
        virtual = can.Bus(interface='virtual', channel=f'filter_{time.monotonic_ns()}')
        node._configure_bus(virtual)             # python-can would filter per frame in Python: none set
        assert virtual._filters is None and node.receive_filter == 'not on this interface'
        other = KernelFiltered(channel=f'filter_{time.monotonic_ns()}')
        off._configure_bus(other)
        assert other.applied is None and off.receive_filter == 'off'       # only python-can's own reset
        for b in (bus, virtual, other):
            b.shutdown()
    finally:
        node.destroy_node()
        off.destroy_node()


def test_the_reader_wakes_per_period_at_2000_frames_per_s_and_sleeps_on_a_silent_bus():
    import can
    from vehicle_dynamics_estimator.can_reader import BusReader
    channel = f'reader_{time.monotonic_ns()}'
    got = []
    reader = BusReader(lambda: can.Bus(interface='virtual', channel=channel), got.extend,
                       on_tick=lambda read_ns: 0.02)
    reader.start()
    sender = can.Bus(interface='virtual', channel=channel)
    try:
        deadline = time.monotonic() + 5.0
        while not reader.connected and time.monotonic() < deadline:
            time.sleep(0.01)
        wakeups0, start = reader.wakeups, time.monotonic()
        msg = can.Message(arbitration_id=0x10, data=b'\x01', is_extended_id=False)
        for k in range(1000):                    # 2000 frames/s for 0.5 s, in 1 ms slices
            sender.send(msg)
            sender.send(msg)
            time.sleep(max(0.0, start + (k + 1) * 1e-3 - time.monotonic()))
        busy, sending = reader.wakeups - wakeups0, time.monotonic() - start
        time.sleep(0.05)
        assert len(got) == 2000
        reader.on_tick = lambda read_ns: None           # nothing due: blocks in recv, up to 0.1 s at a time
        time.sleep(0.05)
        wakeups0 = reader.wakeups
        time.sleep(0.5)
        silent = reader.wakeups - wakeups0
    finally:
        reader.stop()
        sender.shutdown()
    assert busy <= sending / 0.02 * 1.5 + 3, (busy, sending)    # one per 20 ms, not one per frame
    assert silent <= 7


def test_the_reader_takes_socketcan_frames_from_the_socket_not_one_recv_each():
    import socket
    import can
    from can.interfaces.socketcan import SocketcanBus
    from can.interfaces.socketcan.socketcan import build_can_frame
    from vehicle_dynamics_estimator.can_reader import BusReader

    class Udp(SocketcanBus):       # socketcan's reading on a UDP socket: this machine may lack vcan
        def __init__(self):
            self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.socket.setsockopt(socket.SOL_SOCKET, 35, 1)          # SO_TIMESTAMPNS, as socketcan
            self.socket.bind(('127.0.0.1', 0))
            self.channel, self._is_filtered, self.recvs = 'udp', False, 0
            can.BusABC.__init__(self, channel='udp')

        def recv(self, timeout=None):
            self.recvs += 1
            return super().recv(timeout)

        def shutdown(self):
            can.BusABC.shutdown(self)
            self.socket.close()

    bus = Udp()
    got = []
    reader = BusReader(lambda: bus, got.extend, on_tick=lambda read_ns: 0.02)
    reader.start()
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(50):
            frame = can.Message(arbitration_id=k, data=bytes([k, 1]), is_extended_id=False)
            sender.sendto(build_can_frame(frame), bus.socket.getsockname())
        deadline = time.monotonic() + 3.0
        while len(got) < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        reader.stop()
        sender.close()
    assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(k, bytes([k, 1])) for k in range(50)]
    assert abs(got[-1].timestamp - time.time()) < 5.0          # the kernel's receive time
    assert bus.recvs <= 5 and reader.counters['bus_losses'] == 0
