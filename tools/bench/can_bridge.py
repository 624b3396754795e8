"""CAN bridge figures (docs/can.md): CPU at a real car's bus load, the round trip, the live route.

``--part cpu``: can_bridge in this process on a python-can virtual bus, fed in real time by a
player thread with the simulated car's frames (450 mapped frames/s from the paper drive's CAN
log) plus other traffic of unmapped IDs up to ``--frames-per-s`` (default 2000), and an
estimator_node process reading /vehicle/chassis (so the bridge serialises and sends every
sample). The bridge's CPU is this process's CPU time less the player thread's own.

``--part round-trip``: the bundled paper drive (seed 0) -> CAN log (.blf) through our DBC ->
import_can --with the drive's bag -> offline, against offline on the drive's bag
(friction_fusion.evaluation.compare): valid mu episodes, lower quantile, misclassification.

``--part idle``: can_bridge on a silent virtual bus, its wake-ups alone.

``--part live``: the CAN tests' 12 s drive played at its recorded timing (can_player) into
can_bridge on a virtual bus with the estimator node after it, against the estimator over the
imported bag.

Each part prints one JSON line. DDS: localhost only, ROS_DOMAIN_ID from the environment.
"""
import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def simulate(work: Path, scenario: str, seed: int):
    from friction_fusion.sim.can_log import write_can_log
    from friction_fusion.sim.drive import simulate_drive, write_bag
    from friction_fusion.sim.scenario import load_scenario
    drive = simulate_drive(load_scenario(scenario), seed=seed)
    write_bag(drive, work / 'drive')
    frames = write_can_log(drive, work / 'drive.blf')
    return drive, frames


def part_round_trip(work: Path) -> dict:
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.evaluation.compare import compare_runs
    from vehicle_dynamics_estimator.can_import import import_can
    start = time.perf_counter()
    _, frames = simulate(work, 'paper', 0)
    simulated = time.perf_counter()
    imported = import_can([work / 'drive.blf'], work / 'can', with_bag=work / 'drive')
    run_offline(work / 'drive', work / 'out_bag', show_progress=False)
    run_offline(work / 'can', work / 'out_can', show_progress=False)
    c = compare_runs(work / 'drive', work / 'out_bag', work / 'out_can')
    return {'part': 'round-trip', 'drive': 'paper seed 0', 'can_frames': frames,
            'blf_bytes': (work / 'drive.blf').stat().st_size, 'simulate_and_log_s': round(simulated - start, 2),
            'import_s': imported['seconds'], 'stale_samples': imported['decoder']['stale_samples'], **c}


def filler_messages(frames_per_s: float, mapped_per_s: float):
    """(period [s], arbitration id, data) of the unmapped traffic: IDs at 100 and 50 Hz."""
    import numpy as np
    rng = np.random.default_rng(0)
    need = max(0.0, frames_per_s - mapped_per_s)
    out = []
    ids = iter(range(0x300, 0x7FF))
    while need > 0:
        period = 0.01 if need >= 100 else 0.02
        out.append((period, next(ids), bytes(rng.integers(0, 256, 8, dtype=np.uint8).tolist())))
        need -= 1 / period
    return out


def part_cpu(work: Path, seconds: float, frames_per_s: float, receive_filter: bool = False,
             batch_period: float = 0.01) -> dict:
    import can
    import rclpy
    from friction_io.spin import make_executor
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    simulate(work, 'paper', 0)
    mapped = [m for m in can.LogReader(str(work / 'drive.blf'))]
    t0 = mapped[0].timestamp
    mapped = [(m.timestamp - t0, m) for m in mapped if m.timestamp - t0 < seconds]
    filler = filler_messages(frames_per_s, len(mapped) / seconds)
    schedule = list(mapped)
    for j, (period, frame_id, data) in enumerate(filler):
        phase = (j * 0.37e-3) % period
        schedule += [(phase + i * period, can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
                     for i in range(int(seconds / period))]
    schedule.sort(key=lambda e: e[0])
    bus_frames = len(schedule)
    if receive_filter:
        # socketcan applies the bridge's receive filter in the kernel: unmapped frames never reach
        # the process. The virtual bus filters in Python, so the player leaves them out instead.
        schedule = [(t, m) for t, m in schedule if m.arbitration_id in {f.arbitration_id for _, f in mapped}]

    consumer = subprocess.Popen([str(ROOT / 'run'), 'vehicle_dynamics_estimator', 'estimator_node'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = make_executor('waitset', context)      # what the node's main spins it with
    channel = f'bench_{os.getpid()}'
    from rclpy.parameter import Parameter
    bridge = CanBridgeNode(bus_factory=lambda: can.Bus(interface='virtual', channel=channel), context=context,
                           parameter_overrides=[Parameter('batch_period', value=batch_period)])
    executor.add_node(bridge)
    deadline = time.monotonic() + 30
    while (bridge.publisher.get_subscription_count() == 0 or not bridge.reader.connected) \
            and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)       # the reader's first log line (rclpy finds its caller's source: 0.1-0.7 s CPU)
    player_cpu = {}
    done = threading.Event()

    def play():
        # frames carry their scheduled times (an ECU on time, a kernel stamping them); sent in
        # the 1 ms slices they fall in, so the player thread wakes 1000 times a second at most
        bus = can.Bus(interface='virtual', channel=channel, preserve_timestamps=True)
        cpu0 = time.thread_time()
        start, start_wall = time.monotonic(), time.time()
        for t, msg in schedule:
            delay = start + t - time.monotonic()
            if delay > 0.0005:
                time.sleep(delay)
            msg.timestamp = start_wall + t
            bus.send(msg)
        player_cpu['s'] = time.thread_time() - cpu0
        player_cpu['wall'] = time.monotonic() - start
        bus.shutdown()
        done.set()

    frames0 = bridge.decoder.counters['frames']
    reader0 = bridge.reader.cpu_s
    published0 = bridge.published
    cpu0, wall0, main0 = time.process_time(), time.monotonic(), time.thread_time()
    threading.Thread(target=play, daemon=True).start()
    profiler = None
    if os.environ.get('CAN_BENCH_PROFILE'):
        import cProfile
        profiler = cProfile.Profile(time.thread_time)
        profiler.enable()
    while not done.is_set():
        executor.spin_once(timeout_sec=0.05)
    if profiler is not None:
        profiler.disable()
        profiler.dump_stats(os.environ['CAN_BENCH_PROFILE'])
    cpu, wall, main_cpu = time.process_time() - cpu0, time.monotonic() - wall0, time.thread_time() - main0
    counters = dict(bridge.decoder.counters)
    reader_cpu = bridge.reader.cpu_s - reader0
    published = bridge.published - published0
    bridge.reader.stop()
    processing = processing_cpu(bridge, schedule, seconds)
    executor.remove_node(bridge)
    bridge.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    os.killpg(consumer.pid, signal.SIGTERM)       # ./run and the node it started
    consumer.wait(timeout=10)
    bridge_cpu = cpu - player_cpu['s']
    frames = counters['frames'] - frames0
    return {'part': 'cpu', 'receive_filter': receive_filter, 'batch_period': batch_period,
            'bus_frames_per_s': round(bus_frames / seconds, 1),
            'seconds': round(wall, 2), 'frames': frames, 'frames_per_s': round(frames / wall, 1),
            'mapped_frames_per_s': round(counters['mapped_frames'] / wall, 1),
            'unknown_id_per_s': round(counters['unknown_id'] / wall, 1), 'published_per_s': round(published / wall, 1),
            'process_cpu_s': round(cpu, 3), 'player_cpu_s': round(player_cpu['s'], 3),
            'bridge_cpu_core': round(bridge_cpu / wall, 4),
            'executor_thread_core': round(main_cpu / wall, 4),
            'reader_thread_core': round(reader_cpu / wall, 4),
            'dds_threads_core': round((bridge_cpu - main_cpu - reader_cpu) / wall, 4), 'bridge_us_per_frame': round(1e6 * bridge_cpu / frames, 1),
            'processing_cpu_core': round(processing / seconds, 4), 'goal_core': 0.05}


def processing_cpu(bridge, schedule, seconds: float) -> float:
    """CPU seconds of the bridge's work on the same traffic without the waiting: every frame
    through python-can's virtual bus (queued beforehand), the bridge's frame handler in batches
    of 10 ms of traffic, a sample published after each; no thread wake-ups."""
    import can
    channel = f'bench_processing_{os.getpid()}'
    receiver = can.Bus(interface='virtual', channel=channel)
    sender = can.Bus(interface='virtual', channel=channel)
    for _, msg in schedule:
        sender.send(msg)
    bridge.decoder.deadline_ns = [time.time_ns() + 10**12] * len(bridge.decoder.deadline_ns)
    start = time.thread_time()
    batch, batch_end, tick = [], 0.01, 0.01
    for t, _ in schedule:
        batch.append(receiver.recv(0.0))
        if t >= batch_end:
            bridge.on_frames(batch)
            batch, batch_end = [], batch_end + 0.01
        if t >= tick:
            bridge.publish_sample()
            tick += 0.01
    cpu = time.thread_time() - start
    sender.shutdown()
    receiver.shutdown()
    return cpu


def part_idle(seconds: float) -> dict:
    """can_bridge on a silent virtual bus: its wake-ups alone (nothing to publish)."""
    import can
    import rclpy
    from friction_io.spin import make_executor
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = make_executor('waitset', context)
    bridge = CanBridgeNode(bus_factory=lambda: can.Bus(interface='virtual', channel=f'idle_{os.getpid()}'),
                           context=context)
    executor.add_node(bridge)
    time.sleep(1.0)       # past the reader's first log line
    reader0, cpu0, wall0 = bridge.reader.cpu_s, time.process_time(), time.monotonic()
    while time.monotonic() < wall0 + seconds:
        executor.spin_once(timeout_sec=0.05)
    bridge.reader.stop()
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    out = {'part': 'idle', 'seconds': round(wall, 2), 'process_cpu_core': round(cpu / wall, 4),
           'reader_thread_core': round((bridge.reader.cpu_s - reader0) / wall, 4)}
    executor.remove_node(bridge)
    bridge.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    return out


def part_live(work: Path) -> dict:
    sys.path.insert(0, str(ROOT / 'test'))
    import can
    import rclpy
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    from friction_msgs.msg import TyreFrictionMeasurement
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    from vehicle_dynamics_estimator.can_import import import_can
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    from vehicle_dynamics_estimator.node import EstimatorNode
    simulate(work, str(ROOT / 'test' / 'scenarios' / 'can_tiny.yaml'), 1)
    import_can([work / 'drive.blf'], work / 'can')
    core = VehicleDynamicsEstimator.from_params({})
    bag_mu = [o['mu'] for m in read_bag(work / 'can')
              for o in core.process({**message_to_fields(m.msg), 'stamp_ns': m.stamp_ns, 'frame_id': ''})
              if o.get('mu_valid')]
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    channel = f'bench_live_{os.getpid()}'
    bridge = CanBridgeNode(bus_factory=lambda: can.Bus(interface='virtual', channel=channel), context=context)
    estimator = EstimatorNode(context=context)
    probe = Node('bench_probe', context=context)
    tyre = []
    probe.create_subscription(TyreFrictionMeasurement, '/friction/tyre', tyre.append,
                              QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    for node in (bridge, estimator, probe):
        executor.add_node(node)
    while bridge.publisher.get_subscription_count() == 0:
        executor.spin_once(timeout_sec=0.05)
    done = threading.Event()

    def play():
        from vehicle_dynamics_estimator.can_player import play as play_log
        bus = can.Bus(interface='virtual', channel=channel, preserve_timestamps=True)
        play_log(can.LogReader(str(work / 'drive.blf')), bus)
        bus.shutdown()
        done.set()

    threading.Thread(target=play, daemon=True).start()
    while not done.is_set():
        executor.spin_once(timeout_sec=0.05)
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    live_mu = [m.mu for m in tyre if m.mu_valid and m.source == TyreFrictionMeasurement.SOURCE_LONGITUDINAL]
    import numpy as np
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in tyre
                       if m.source == TyreFrictionMeasurement.SOURCE_LONGITUDINAL], dtype=np.int64)
    gaps = np.diff(stamps) * 1e-6 if len(stamps) > 1 else np.array([0.0])
    conditions = np.bincount([m.driving_condition for m in tyre], minlength=8).tolist()
    out = {'part': 'live', 'drive': 'test/scenarios/can_tiny.yaml seed 1', 'published': bridge.published,
           'ticks_dropped': bridge.reader.counters['ticks_dropped'], 'stale_samples': bridge.decoder.counters['stale_samples'],
           'sample_gap_ms': {'p1': round(float(np.percentile(gaps, 1)), 2), 'median': round(float(np.median(gaps)), 2),
                             'p99': round(float(np.percentile(gaps, 99)), 2), 'max': round(float(gaps.max()), 2)},
           'driving_conditions': conditions,
           'bag_route_mu': [round(v, 4) for v in bag_mu], 'live_mu': [round(v, 4) for v in live_mu],
           'max_difference': max((abs(a - b) for a, b in zip(bag_mu, live_mu)), default=None)}
    for node in (bridge, estimator, probe):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--part', choices=('cpu', 'idle', 'round-trip', 'live', 'all'), default='all')
    parser.add_argument('--seconds', type=float, default=30.0, help='cpu: seconds of CAN traffic (default 30)')
    parser.add_argument('--frames-per-s', type=float, default=2000.0, help='cpu: total bus load (default 2000)')
    parser.add_argument('--batch-period', type=float, default=0.01, help='cpu: the bridge\'s batch_period')
    parser.add_argument('--receive-filter', action='store_true',
                        help='cpu: only the mapped IDs reach the bridge, as with socketcan\'s kernel filter')
    args = parser.parse_args()
    parts = ('cpu', 'idle', 'live', 'round-trip') if args.part == 'all' else (args.part,)
    for part in parts:
        work = Path(tempfile.mkdtemp(prefix='bench_can_'))
        try:
            if part == 'cpu':
                result = part_cpu(work, args.seconds, args.frames_per_s, args.receive_filter, args.batch_period)
            elif part == 'idle':
                result = part_idle(args.seconds)
            elif part == 'live':
                result = part_live(work)
            else:
                result = part_round_trip(work)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        print(json.dumps(result), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
