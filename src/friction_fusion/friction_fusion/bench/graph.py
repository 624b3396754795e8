"""``friction_fusion bench_graph IN_BAG [--particles N] [--rate R | --max-rate] [--params FILE] [--composed]``.

A benchmark of the live graph, not a test: starts the three nodes as separate processes (the
installed executables, as ``ros2 run`` would), or with ``--composed`` the one process of
``friction_fusion graph``, publishes the bag's chassis and road messages itself, and prints one
JSON line with
- ``latency_ms``: p50/p99/max from publishing a road measurement to receiving its
  FrictionEstimate (matched by stamp), the whole graph in between;
- ``messages_per_s``: input messages published per wall second (with ``--max-rate`` the graph's
  throughput: the window keeps at most ``--window`` road measurements unanswered);
- ``lost``: road measurements without an estimate at the end;
- ``graph_cpu_s``: user + system CPU seconds the graph's processes (not this publisher) spent
  from the first published message to the last answer; ``graph_cpu_per_drive_s`` is that per
  second of the drive (the fraction of a core the graph needs at the recorded rate, with
  ``--rate 1``), ``graph_cpu_per_message_ms`` per input message; ``publisher_cpu_s`` this
  process's own; ``graph_cpu_by_thread_s`` the same per process and thread name (``MainThread``
  runs the Python callbacks, the others are the middleware's);
- ``rss_mb``: resident memory of each process sampled every ``--rss-every`` seconds (first, last,
  max), to show it stays flat over a long drive;
- ``machine``: what the machine gave meanwhile: ``steal_s``, the CPU time the hypervisor gave
  other guests while this one's CPUs wanted to run (``/proc/stat``, all CPUs), and
  ``steal_fraction`` of the run's CPU capacity (wall time x CPUs); ``load_average`` at the end.
  On a virtual machine a callback's wall time includes the steal that fell into it, so
  latencies of runs with different steal are not comparable.

``--executor`` runs the nodes on another executor (friction_io.spin), to compare them.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from friction_io.cli import UserError, print_json_line, progress, run_cli
from friction_io.convert import NS_PER_S, message_class
from friction_io.spin import EXECUTOR_VARIABLE, EXECUTORS

from ..bags.replay import ROAD_TOPIC, load_messages, reliable_qos, wait_for_graph

NODES = (('vehicle_dynamics_estimator', 'estimator_node'), ('road_classifier', 'classifier_node'),
         ('friction_fusion', 'fusion_node'))


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    try:
        path = Path(get_package_prefix(package)) / 'lib' / package / name
    except PackageNotFoundError:
        raise UserError(f'package {package} is not installed; build the workspace first') from None
    if not path.exists():
        raise UserError(f'{package} has no executable {name}')
    return str(path)


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float('nan')


def _stat_cpu_s(tail: str) -> float:
    """utime + stime [s] of a /proc stat line's part after the command name."""
    fields = tail.split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads) so far."""
    try:
        return _stat_cpu_s(Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1])
    except OSError:
        return float('nan')


def thread_cpu_s(pid: int) -> dict[str, float]:
    """User + system CPU seconds so far of each thread of a process, summed by thread name
    (``MainThread`` for the one that runs the Python callbacks; the middleware's threads by their
    own names, e.g. Fast DDS's receive and event threads)."""
    totals: dict[str, float] = {}
    try:
        tasks = list(Path(f'/proc/{pid}/task').iterdir())
    except OSError:
        return totals
    for task in tasks:
        try:
            head, tail = (task / 'stat').read_text().rsplit(')', 1)
        except OSError:
            continue            # the thread ended between the listing and the read
        name = 'MainThread' if task.name == str(pid) else head.split('(', 1)[1]
        totals[name] = totals.get(name, 0.0) + _stat_cpu_s(tail)
    return totals


def start_graph(params: str | None, particles: int, seed: int, log_dir: Path, env: dict):
    """``friction_fusion graph``: the three nodes in one process."""
    ros_args = ['--ros-args']
    if params:
        ros_args += ['--params-file', params]
    ros_args += ['-p', f'classifier_node:particles:={particles}', '-p', f'classifier_node:seed:={seed}']
    with open(log_dir / 'graph.log', 'w') as log:
        proc = subprocess.Popen([executable('friction_fusion', 'graph'), *ros_args], stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True, env=env)
    return {'graph': proc}


def start_nodes(params: str | None, particles: int, seed: int, log_dir: Path, env: dict):
    procs = {}
    for package, name in NODES:
        ros_args = ['--ros-args']
        if params:
            ros_args += ['--params-file', params]
        if name == 'classifier_node':
            ros_args += ['-p', f'particles:={particles}', '-p', f'seed:={seed}']
        with open(log_dir / f'{name}.log', 'w') as log:   # the child keeps its own descriptor
            procs[name] = subprocess.Popen([executable(package, name), *ros_args], stdout=log,
                                           stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                           start_new_session=True, env=env)
    return procs


def stop_nodes(procs) -> dict:
    codes = {}
    for proc in procs.values():
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            codes[name] = proc.wait()
    return codes


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion bench_graph', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='input drive (chassis and road surface)')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--params', default=None, help='parameter file for the three nodes')
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument('--rate', type=float, default=1.0, help='time scale of the recorded timing')
    speed.add_argument('--max-rate', action='store_true')
    parser.add_argument('--window', type=int, default=20)
    parser.add_argument('--rss-every', type=float, default=5.0)
    parser.add_argument('--log-dir', default=None, help='directory for node logs (default: a temporary one)')
    parser.add_argument('--composed', action='store_true',
                        help='the graph in one process (friction_fusion graph) instead of three')
    parser.add_argument('--latency-out', default=None, metavar='CSV',
                        help='write each road measurement\'s stamp [ns], latency [ms] and the '
                             'CLOCK_MONOTONIC time it was published [s] there')
    parser.add_argument('--executor', choices=EXECUTORS, default=None,
                        help='executor of the nodes (default: friction_io.spin\'s)')
    args = parser.parse_args(argv)
    if args.rate <= 0 or args.particles < 1:
        raise UserError('--rate and --particles must be positive')
    messages = load_messages(args.bag, ('/vehicle/chassis', ROAD_TOPIC))
    if not messages:
        raise UserError(f'bag {args.bag} has no chassis or road messages')
    import tempfile
    log_dir = Path(args.log_dir or tempfile.mkdtemp(prefix='bench_graph_'))
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    if args.executor:
        env[EXECUTOR_VARIABLE] = args.executor
    start = start_graph if args.composed else start_nodes
    procs = start(args.params, args.particles, args.seed, log_dir, env)
    try:
        result = run(messages, args, procs)
    finally:
        codes = stop_nodes(procs)
    result['exit_codes'] = codes
    if args.latency_out:
        latencies = result.pop('_latencies')
        with open(args.latency_out, 'w') as out:
            out.write('stamp_ns,latency_ms,sent_monotonic_s\n')
            out.writelines(f'{stamp},{1e3 * value:.3f},{sent:.6f}\n' for stamp, value, sent in latencies)
    result.pop('_latencies', None)
    result['logs'] = str(log_dir)
    print_json_line(result)
    return 0


def run(messages, args, procs) -> dict:
    import rclpy
    from friction_msgs.msg import FrictionEstimate
    rclpy.init()
    node = rclpy.create_node('bench_graph')
    qos = reliable_qos()
    pubs = {topic: node.create_publisher(message_class(t), topic, qos)
            for topic, t, *_ in {(m[0], m[1]): m for m in messages}.values()}
    sent_at: dict[int, float] = {}
    latency: list[float] = []
    answered: list[tuple[int, float, float]] = []     # (stamp ns, latency s, published at s)
    node.create_subscription(FrictionEstimate, '/friction/estimate',
                             lambda msg: _answer(msg, sent_at, latency, answered), qos)
    rss = {name: [] for name in procs}
    try:
        wait_for_graph(node, pubs, 30.0, '/friction/estimate')
        # our own loop for this publisher too: rclpy.spin_once would cost it the most CPU on a
        # 2-core machine, taken from the graph it measures
        from friction_io.waitset import WaitSetExecutor
        executor = WaitSetExecutor(context=node.context)
        executor.add_node(node)
        spin_once = executor.spin_once
        cpu_start = {name: cpu_s(proc.pid) for name, proc in procs.items()}
        threads_start = {name: thread_cpu_s(proc.pid) for name, proc in procs.items()}
        own_start = _own_cpu_s()
        steal_start = machine_steal_s()
        t0_bag, t0 = messages[0][2], time.monotonic()
        next_rss = t0
        road_sent = 0
        for topic, _type, log_time, stamp, raw in progress(messages, total=len(messages), desc='bench'):
            now = time.monotonic()
            if now >= next_rss:
                for name, proc in procs.items():
                    rss[name].append(rss_mb(proc.pid))
                next_rss = now + args.rss_every
            if args.max_rate:
                if topic == ROAD_TOPIC:
                    limit = time.monotonic() + 10
                    while road_sent - len(latency) >= args.window and time.monotonic() < limit:
                        spin_once(timeout_sec=0.005)
                    road_sent += 1
            else:
                delay = t0 + (log_time - t0_bag) / NS_PER_S / args.rate - time.monotonic()
                while delay > 0:
                    spin_once(timeout_sec=delay)
                    delay = t0 + (log_time - t0_bag) / NS_PER_S / args.rate - time.monotonic()
            if topic == ROAD_TOPIC:
                sent_at[stamp] = time.monotonic()
            pubs[topic].publish(raw)
            spin_once(timeout_sec=0)
        wall = time.monotonic() - t0
        limit = time.monotonic() + 10
        while len(latency) < len(sent_at) and time.monotonic() < limit:
            spin_once(timeout_sec=0.01)
        cpu = {name: cpu_s(proc.pid) - cpu_start[name] for name, proc in procs.items()}
        threads = {name: _thread_delta(thread_cpu_s(proc.pid), threads_start[name])
                   for name, proc in procs.items()}
        own = _own_cpu_s() - own_start
        machine = _machine(steal_start, time.monotonic() - t0)
        for name, proc in procs.items():
            rss[name].append(rss_mb(proc.pid))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    lat = np.array(latency) * 1e3
    drive_s = (messages[-1][2] - messages[0][2]) / NS_PER_S
    graph_cpu = sum(cpu.values())
    return {
        'bag': str(args.bag), 'particles': args.particles, 'mode': 'max-rate' if args.max_rate else f'rate {args.rate}',
        'graph': 'composed' if args.composed else 'three processes', 'executor': args.executor or 'default',
        'graph_cpu_s': round(graph_cpu, 2), 'graph_cpu_by_process_s': {k: round(v, 2) for k, v in cpu.items()},
        'graph_cpu_by_thread_s': threads,
        'graph_cpu_per_drive_s': round(graph_cpu / drive_s, 4) if drive_s > 0 else None,
        'graph_cpu_per_message_ms': round(1e3 * graph_cpu / len(messages), 3),
        'publisher_cpu_s': round(own, 2), 'drive_s': round(drive_s, 3),
        'messages': len(messages), 'road_measurements': len(sent_at), 'estimates': len(latency),
        'lost': len(sent_at) - len(latency), 'wall_s': round(wall, 3),
        'messages_per_s': round(len(messages) / wall, 1),
        'latency_ms': {'p50': _pct(lat, 50), 'p99': _pct(lat, 99), 'max': _pct(lat, 100)},
        'machine': machine,
        '_latencies': answered,
        'rss_mb': {name: {'first': round(v[0], 1), 'last': round(v[-1], 1), 'max': round(max(v), 1),
                          'samples': len(v)} for name, v in rss.items() if v},
    }


def machine_steal_s() -> float:
    """CPU seconds stolen by the hypervisor so far, all CPUs (``/proc/stat``); NaN if unknown."""
    try:
        with open('/proc/stat') as stat:
            fields = stat.readline().split()
        return int(fields[8]) / os.sysconf('SC_CLK_TCK') if fields[0] == 'cpu' and len(fields) > 8 else float('nan')
    except (OSError, ValueError):
        return float('nan')


def _machine(steal_start: float, wall: float) -> dict:
    steal = machine_steal_s() - steal_start
    capacity = wall * (os.cpu_count() or 1)
    return {'steal_s': round(steal, 2), 'steal_fraction': round(steal / capacity, 3) if capacity > 0 else None,
            'cpus': os.cpu_count(), 'load_average': [round(v, 2) for v in os.getloadavg()]}


def _thread_delta(now: dict, start: dict) -> dict:
    """Per thread name, CPU seconds between two :func:`thread_cpu_s` readings (largest first; a
    thread that ended in between counts only what it spent before the first reading)."""
    delta = {name: now[name] - start.get(name, 0.0) for name in now}
    return {name: round(value, 2) for name, value in sorted(delta.items(), key=lambda kv: -kv[1])
            if value > 0}


def _own_cpu_s() -> float:
    times = os.times()
    return times.user + times.system


def _pct(values, q):
    return round(float(np.percentile(values, q)), 3) if values.size else None


def _answer(msg, sent_at, latency, answered) -> None:
    stamp = msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec
    sent = sent_at.get(stamp)
    if sent is not None:      # a second estimate of the stamp (a resync) is not a second answer
        latency.append(time.monotonic() - sent)
        answered.append((stamp, latency[-1], sent))
        sent_at[stamp] = None  # keep the key so 'lost' counts only unanswered ones


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion bench_graph'))
