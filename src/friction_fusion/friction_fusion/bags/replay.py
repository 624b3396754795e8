"""``friction_fusion replay IN_BAG [--rate R | --max-rate] [--clock]``: publish a bag into the graph.

Publishes the bag's topics (by default the inputs of the system: chassis, road surface, truth)
with their recorded timing scaled by ``--rate``; or, with ``--max-rate``, as fast as the graph
takes them without loss: the replay keeps at most ``--window`` road measurements in flight,
publishing road measurement k only once the graph's last output (``--sync-topic``, by default
/friction/estimate) has answered road measurement k - window. ``--clock`` also publishes
/clock (rosgraph_msgs/Clock) with the bag time, for nodes run with ``use_sim_time``.

Messages are published as the bag's CDR bytes, so nothing is re-encoded on the way.
"""
from __future__ import annotations

import argparse
import sys
import time

from friction_io.bag import TOPICS, read_bag
from friction_io.cli import UserError, print_json_line, progress, run_cli
from friction_io.convert import NS_PER_S, message_class, split_ns
from friction_io.links import diagnostic_values, reporter_id, unmatched_links

INPUT_TOPICS = ('/vehicle/chassis', '/road/surface', '/ground_truth/road')
ROAD_TOPIC = '/road/surface'
OPTIONAL_TOPICS = ('/ground_truth/road',)    # no node of the system reads it


def load_messages(path, topics):
    """All messages of ``topics`` in bag order as (topic, msgtype, log_time_ns, stamp_ns, raw)."""
    return [(m.topic, m.msgtype, m.log_time_ns, m.stamp_ns, m.rawdata)
            for m in read_bag(path, topics)]


def reliable_qos(depth: int = 1000):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion replay', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='input rosbag2 (mcap or sqlite3)')
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument('--rate', type=float, default=1.0, help='time scale of the recorded timing (default 1)')
    speed.add_argument('--max-rate', action='store_true', help='as fast as the graph takes them, no loss')
    parser.add_argument('--clock', action='store_true', help='also publish /clock with the bag time')
    parser.add_argument('--topics', nargs='+', default=None,
                        help=f'topics to publish (default: {" ".join(INPUT_TOPICS)} where present)')
    parser.add_argument('--window', type=int, default=20,
                        help='--max-rate: road measurements in flight before waiting (default 20)')
    parser.add_argument('--sync-topic', default='/friction/estimate',
                        help='--max-rate: output topic answering each road measurement (default /friction/estimate)')
    parser.add_argument('--sync-timeout', type=float, default=5.0,
                        help='--max-rate: seconds to wait for the graph before giving up (default 5)')
    parser.add_argument('--wait-subscribers', type=float, default=10.0,
                        help='seconds to wait for the graph to be connected: every topic subscribed and '
                             'every node matched with its peers, as its /diagnostics report '
                             '(default 10; 0: do not wait)')
    args, ros_args = parser.parse_known_args(argv)
    if args.rate <= 0:
        raise UserError('--rate must be positive')
    if args.window < 1:
        raise UserError('--window must be at least 1')
    topics = tuple(args.topics) if args.topics else INPUT_TOPICS
    messages = load_messages(args.bag, topics)
    if not messages:
        raise UserError(f'bag {args.bag} has no messages on {", ".join(topics)}')
    return replay(messages, args, ros_args)


def replay(messages, args, ros_args) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init(args=ros_args)
    node = rclpy.create_node('replay')
    qos = reliable_qos()
    publishers = {}
    for topic, msgtype, *_ in messages:
        if topic not in publishers:
            publishers[topic] = node.create_publisher(message_class(msgtype), topic, qos)
    clock_pub = None
    if args.clock:
        from rosgraph_msgs.msg import Clock
        clock_pub = node.create_publisher(Clock, '/clock', 10)
    answered = [0]
    if args.max_rate:
        sync_type = TOPICS.get(args.sync_topic)
        if sync_type is None:
            raise UserError(f'unknown --sync-topic {args.sync_topic}')
        node.create_subscription(message_class(sync_type), args.sync_topic,
                                 lambda _msg: answered.__setitem__(0, answered[0] + 1), qos)
    published = {topic: 0 for topic in publishers}
    status = 0
    try:
        wait_for_graph(node, publishers, args.wait_subscribers, args.sync_topic if args.max_rate else None)
        t0_bag = messages[0][2]
        t0_wall = time.monotonic()
        road_sent = 0
        for topic, _msgtype, log_time, _stamp, raw in progress(messages, total=len(messages), desc='replay'):
            if args.max_rate:
                if topic == ROAD_TOPIC:
                    if not _wait_answers(node, answered, road_sent - args.window + 1, args.sync_timeout):
                        print(f'replay: the graph did not answer on {args.sync_topic} within '
                              f'{args.sync_timeout} s; stopping', file=sys.stderr)
                        status = 1
                        break
                    road_sent += 1
            else:
                delay = t0_wall + (log_time - t0_bag) / NS_PER_S / args.rate - time.monotonic()
                if delay > 0:
                    rclpy.spin_once(node, timeout_sec=0) if delay < 0.001 else time.sleep(delay)
            if clock_pub is not None:
                from rosgraph_msgs.msg import Clock
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = split_ns(log_time)
                clock_pub.publish(clock)
            publishers[topic].publish(raw)
            published[topic] += 1
        if args.max_rate and status == 0:
            _wait_answers(node, answered, road_sent, args.sync_timeout)
        from rclpy.duration import Duration
        for pub in publishers.values():
            pub.wait_for_all_acked(Duration(seconds=5))
    except (KeyboardInterrupt, ExternalShutdownException):
        status = 130
    finally:
        elapsed = time.monotonic() - t0_wall if 't0_wall' in locals() else 0.0
        node.destroy_node()
        rclpy.try_shutdown()
    total = sum(published.values())
    print_json_line({'published': published, 'messages': total, 'wall_s': round(elapsed, 3),
                     'messages_per_s': round(total / elapsed, 1) if elapsed > 0 else None,
                     'answered': answered[0] if args.max_rate else None})
    return status


def wait_for_graph(node, publishers, timeout, sync_topic, grace: float = 2.0) -> None:
    """Wait (at most ``timeout`` s) until the graph is connected end to end, so nothing published
    is lost to discovery (friction_io.links):

    - every node publishing /diagnostics has been heard, and each of its publishers and
      subscriptions has matched every peer the ROS graph shows;
    - every replayed topic has a subscriber matched here;
    - with --max-rate, the sync topic has a publisher.

    Ground truth (/ground_truth/road) is read by no node of the system, only by recorders and
    evaluators: without a subscriber it is waited for ``grace`` s once all else is ready, then
    published anyway. (A node still starting cannot be told from one that never comes, so every
    other topic is waited for.) Warns and publishes anyway on timeout.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    if timeout <= 0:
        return
    statuses = {}

    def on_diagnostics(array):
        for status in array.status:
            values = diagnostic_values(status)
            statuses[reporter_id(status.name, values)] = (status.name, values)
    diag_sub = node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    deadline = time.monotonic() + timeout
    hard, soft, settled = [], [], None
    try:
        while True:
            rclpy.spin_once(node, timeout_sec=0.05)
            hard, soft = _graph_problems(node, publishers, sync_topic, statuses)
            now = time.monotonic()
            if not hard:
                settled = settled or now
                if not soft or now - settled >= grace:
                    break
            else:
                settled = None
            if now >= deadline:
                break
    finally:
        node.destroy_subscription(diag_sub)
    if hard:
        print(f'replay: graph not connected after {timeout} s ({"; ".join(hard + soft)}); '
              'publishing anyway', file=sys.stderr)
    elif soft:
        print(f'replay: {"; ".join(soft)}; publishing anyway', file=sys.stderr)


def _graph_problems(node, publishers, sync_topic, statuses):
    """(problems that must clear, optional topics without a subscriber)."""
    hard, soft = [], []
    for topic, pub in publishers.items():
        if pub.get_subscription_count() == 0:
            (soft if topic in OPTIONAL_TOPICS else hard).append(f'no subscriber on {topic}')
    if sync_topic is not None and node.count_publishers(sync_topic) == 0:
        hard.append(f'no publisher on {sync_topic}')
    reporters = node.count_publishers('/diagnostics')
    if len(statuses) < reporters:
        hard.append(f'{reporters - len(statuses)} node(s) not yet heard on /diagnostics')
    for name, values in sorted(statuses.values()):
        hard += [f'{name}: {link}' for link in unmatched_links(
            values, node.count_subscribers, node.count_publishers)]
    return hard, soft


def _wait_answers(node, answered, needed, timeout) -> bool:
    import rclpy
    deadline = time.monotonic() + timeout
    while answered[0] < needed:
        if time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.01)
    return True


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion replay'))
