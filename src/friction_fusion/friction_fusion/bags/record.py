"""``friction_fusion record -o OUT_BAG [TOPICS…]``: write what the graph publishes into a rosbag2.

Subscribes (reliable, deep queue) to the given topics, by default every topic of the system, and
writes the received CDR bytes unchanged, with the receive time as log time, into an mcap (or
sqlite3) rosbag2 that rosbags and ``ros2 bag`` read. Stops on Ctrl-C / SIGTERM, after
``--duration`` seconds, or ``--idle`` seconds after the last message; the bag is then closed
cleanly. Every ``--flush-every`` seconds what was received is made durable (chunk ended, file
fsynced, metadata.yaml rewritten; sqlite3: committed), so a recorder killed outright (SIGKILL,
power cut) leaves a bag readable up to its last flush; ``friction_fusion reindex`` completes it.
Topics not known to the system are recorded with the type the graph reports.
"""
from __future__ import annotations

import argparse
import signal
import sys
import time

from friction_io.bag import TOPICS
from friction_io.bag_stream import FlushingBagWriter
from friction_io.cli import UserError, print_json_line, run_cli
from friction_io.convert import message_class

from .replay import reliable_qos


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion record', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('topics', nargs='*', help='topics to record (default: every topic of the system)')
    parser.add_argument('-o', '--output', required=True, help='output bag directory (must not exist)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap')
    parser.add_argument('--duration', type=float, default=0.0, help='stop after this many seconds (0: no limit)')
    parser.add_argument('--idle', type=float, default=0.0,
                        help='stop this many seconds after the last message once some arrived (0: never)')
    parser.add_argument('--discover', type=float, default=2.0,
                        help='seconds to look for the types of topics the system does not know (default 2)')
    parser.add_argument('--flush-every', type=float, default=1.0, metavar='S',
                        help='make what was received durable every S seconds (default 1)')
    args, ros_args = parser.parse_known_args(argv)
    if not args.flush_every > 0:
        raise UserError('--flush-every must be positive')
    topics = args.topics or list(TOPICS)
    writer = FlushingBagWriter(args.output, storage=args.storage)  # checks the output path before ROS starts
    return record(writer, topics, args, ros_args)


def record(writer: FlushingBagWriter, topics, args, ros_args) -> int:
    import rclpy
    from friction_io.waitset import WaitSetExecutor
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    # Our own SIGINT/SIGTERM handling: rclpy's would invalidate the context mid-spin, and the
    # bag must be drained and closed cleanly whatever stops the recorder.
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('record')
    stop = [False]
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__(0, True))
    types = _resolve_types(node, topics, args.discover)
    last_rx = [None]
    qos = reliable_qos(depth=5000)
    # the wait-set loop takes every message queued on a subscription in one wake-up (rclpy's
    # executors one per wake-up): a recorder must keep up with the fastest publisher, or a
    # keep-last publisher history overwrites what it has not taken yet
    executor = WaitSetExecutor(context=node.context)
    executor.add_node(node)
    status = 0
    with writer:
        def callback_for(topic, msgtype):
            def callback(raw):
                now = time.time_ns()
                writer.write_raw(topic, raw, now, msgtype)
                last_rx[0] = time.monotonic()
            return callback

        for topic in topics:
            node.create_subscription(message_class(types[topic]), topic, callback_for(topic, types[topic]),
                                     qos, raw=True)
        _wait_for_publishers(node, executor, topics, args.discover)
        start = last_flush = time.monotonic()
        try:
            while not stop[0]:
                executor.spin_once(timeout_sec=0.05)
                now = time.monotonic()
                if now - last_flush >= args.flush_every:
                    writer.flush()
                    last_flush = now
                if args.duration and now - start >= args.duration:
                    break
                if args.idle and last_rx[0] is not None and now - last_rx[0] >= args.idle:
                    break
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            # Drain what already arrived so nothing received is lost.
            for _ in range(1000):
                before = sum(writer.counts.values())
                executor.spin_once(timeout_sec=0.0)
                if sum(writer.counts.values()) == before:
                    break
            executor.remove_node(node)
            node.destroy_node()
            rclpy.try_shutdown()
    print_json_line({'output': str(writer.path), 'counts': writer.counts,
                     'messages': sum(writer.counts.values())})
    return status


def _wait_for_publishers(node, executor, topics, timeout) -> None:
    """Spin until every topic has a publisher (or timeout), then say 'ready' on stderr.

    Scripts start the recorder, wait for that line, then start the data: nothing is lost to
    discovery.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(node.count_publishers(t) == 0 for t in topics):
        executor.spin_once(timeout_sec=0.05)
    for _ in range(10):   # let the reliable reader-writer matching complete
        executor.spin_once(timeout_sec=0.02)
    without = [t for t in topics if node.count_publishers(t) == 0]
    note = f' (no publisher yet on {", ".join(without)})' if without else ''
    print(f'record: ready, recording {len(topics)} topics{note}', file=sys.stderr, flush=True)


def _resolve_types(node, topics, discover_s):
    import rclpy
    types = {t: TOPICS[t] for t in topics if t in TOPICS}
    unknown = [t for t in topics if t not in types]
    deadline = time.monotonic() + discover_s
    while unknown and time.monotonic() < deadline:
        graph = dict(node.get_topic_names_and_types())
        for topic in list(unknown):
            if graph.get(topic):
                types[topic] = graph[topic][0]
                unknown.remove(topic)
        rclpy.spin_once(node, timeout_sec=0.1)
    if unknown:
        raise UserError(f'cannot find the type of {", ".join(unknown)}: no publisher seen in {discover_s} s')
    return types


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion record'))
