"""CPU of the composed graph's callbacks over a bag, without DDS transport or the loop: one JSON
line (docs/benchmarks.md).

The three nodes of ``friction_fusion graph`` (the same classes, parameters and in-process
hand-over) are made in this process, and the raw CDR bytes of every /vehicle/chassis and
/road/surface message of the bag are given, in the bag's order, to the callback of the node's
own subscription on that topic: decoding, the cores, the hand-over to the fusion and the
estimate's publication, as in the graph, but no DDS delivery and no wake-ups. Each callback is
timed with the thread's CPU clock (``time.thread_time``). ``--repeat K`` runs the drive K times
with fresh nodes and the same seed, and keeps per message the least of the passes, so a figure is
what the callbacks cost when the hypervisor took nothing from them: this VM's steal, which
varies from nothing to a fifth of both CPUs within an hour, moves graph-level runs by more than
the few per cent a change to the per-message code makes; the least of several passes moves far
less.

``--paced`` gives each message at its recorded time instead (the bag's log times, from the
first message; one chassis message at a time, as ``estimator_node.chassis_batch_period`` 0),
sleeping in between as the graph's loop does at the recorded rate: on this VM code that runs
after a pause runs slower than the same code back to back (docs/benchmarks.md), and the two
passes set side by side measure that without DDS or the loop.

Prints the total over the drive [s] (the sum of the per-message least), per topic the total,
median, p90, p99 and mean [us], the estimates published, and the passes. To compare two
revisions, run each checkout's copy from its own environment, alternately:

    unshare -n bash -c 'ip link set lo up; source tools/local_graph.sh 63;
        python tools/bench/graph_callbacks.py --params PARAMS.yaml [--bag BAG] [--repeat 5]'

A missing bag or parameter file is one ``error:`` line, exit 2.
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

from revisions import step_summary   # tools/bench/revisions.py

ROOT = Path(__file__).resolve().parents[2]
TOPICS = ('/vehicle/chassis', '/road/surface')


def one_pass(messages: list, due: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """(CPU seconds of each message's callback, estimates published) over one drive, fresh nodes;
    with ``due`` (seconds from the first message, per message) each callback waits for its time."""
    from friction_fusion.fusion.graph import HANDED_OVER, make_nodes
    from friction_fusion.fusion.node import FusionNode
    from friction_io.handover import Handover
    nodes = make_nodes(Handover(HANDED_OVER))
    try:
        callbacks = {sub.topic_name: sub.callback for node in nodes for sub in node.subscriptions}
        missing = [topic for topic in TOPICS if topic not in callbacks]
        if missing:
            raise SystemExit(f'error: the graph has no subscription on {missing}')
        feed = [(callbacks[topic], raw) for topic, raw in messages]
        times = np.empty(len(feed))
        clock = time.thread_time
        gc.collect()
        gc.freeze()                  # what is loaded so far is never collected during the pass
        origin = time.monotonic()
        for i, (callback, raw) in enumerate(feed):
            if due is not None:
                wait = origin + due[i] - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            start = clock()
            callback(raw)
            times[i] = clock() - start
        gc.unfreeze()
        fusion = next(node for node in nodes if isinstance(node, FusionNode))
        return times, fusion.published
    finally:
        for node in nodes:
            node.destroy_node()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--params', required=True, help='parameter file (road_classifier train output)')
    parser.add_argument('--bag', default=str(ROOT / 'bags' / 'calibration'))
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--paced', action='store_true',
                        help='each message at its recorded time (sleeping in between), not back to back')
    args = parser.parse_args(argv)
    if not Path(args.params).is_file():
        print(f'error: no parameter file {args.params}', file=sys.stderr)
        return 2
    if not Path(args.bag).exists():
        print(f'error: no bag {args.bag}', file=sys.stderr)
        return 2
    if args.repeat < 1 or args.particles < 1:
        print('error: --repeat and --particles must be positive', file=sys.stderr)
        return 2
    import rclpy
    from friction_fusion.bags.replay import load_messages
    loaded = list(load_messages(args.bag, TOPICS))
    messages = [(topic, bytes(raw)) for topic, _type, _log, _stamp, raw in loaded]
    if not messages:
        print(f'error: bag {args.bag} has no {" or ".join(TOPICS)} messages', file=sys.stderr)
        return 2
    due = None
    if args.paced:
        log_ns = np.array([log for _topic, _type, log, _stamp, _raw in loaded], dtype=np.int64)
        due = (log_ns - log_ns[0]) * 1e-9
    rclpy.init(args=['--ros-args', '--params-file', args.params,
                     '-p', f'classifier_node:particles:={args.particles}',
                     '-p', f'classifier_node:seed:={args.seed}'])
    try:
        passes, estimates = [], set()
        for _ in range(args.repeat):
            times, published = one_pass(messages, due)
            passes.append(times)
            estimates.add(published)
    finally:
        rclpy.try_shutdown()
    least = np.min(passes, axis=0)
    topics = np.array([topic for topic, _ in messages])
    by_topic = {}
    for topic in TOPICS:
        t = least[topics == topic]
        by_topic[topic] = {'messages': int(t.size), 'total_s': round(float(t.sum()), 4), **step_summary(t)}
    print(json.dumps({'bag': args.bag, 'params': args.params, 'particles': args.particles,
                      'repeat': args.repeat, 'paced': args.paced, 'total_s': round(float(least.sum()), 4),
                      'pass_totals_s': [round(float(p.sum()), 4) for p in passes],
                      'by_topic': by_topic, 'estimates': sorted(estimates)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
