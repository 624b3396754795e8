"""CAN bridge figures (docs/can.md): CPU at a real car's bus load, the round trip, the live route.

``--part cpu``: can_bridge in this process, fed in real time with the simulated car's frames
(450-500 mapped frames/s from the paper drive's CAN log) plus other traffic of unmapped IDs up to
``--frames-per-s`` (default 2000), an estimator_node process reading /vehicle/chassis (so the
bridge serialises and sends every sample). The bridge spins as its ``main`` does.
``--bus datagram`` (default): a stand-in for socketcan, which this VM lacks (no vcan module):
python-can's SocketcanBus on a local UDP socket instead of a CAN_RAW one, frames in the
kernel's ``can_frame`` layout stamped by the kernel (SO_TIMESTAMPNS) and read by socketcan's own
code, sent by a player in a process of its own, so this process's CPU is the bridge's alone. The bridge sets its receive filter on this bus as on socketcan; the player then
leaves out what a kernel filter would drop (``--no-receive-filter``: every frame reaches the
bridge). ``--bus virtual``: python-can's virtual bus, whose player must run in the bridge's
process (a thread competing with it for the GIL; its own CPU is subtracted); the virtual bus has
no kernel filter, so every frame reaches the bridge.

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


def datagram_bus():
    """A socketcan stand-in: python-can's SocketcanBus on a UDP socket of 127.0.0.1 instead of a
    CAN_RAW socket, carrying ``can_frame`` datagrams stamped by the kernel (SO_TIMESTAMPNS), so
    frames are read by socketcan's own code (``recv``, and the bridge's drain of the socket).
    Its ``_apply_filters`` records the filter, which the player then applies as the kernel would."""
    import socket
    import can
    from can.interfaces.socketcan import SocketcanBus

    class Bus(SocketcanBus):
        def __init__(self):                   # not SocketcanBus's: it opens a CAN_RAW socket
            self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self.socket.setsockopt(socket.SOL_SOCKET, 35, 1)          # SO_TIMESTAMPNS, as socketcan
            self.socket.bind(('127.0.0.1', 0))
            self.port = self.socket.getsockname()[1]
            self.channel = f'udp:{self.port}'
            self._is_filtered = False
            self.kernel_filters = None
            can.BusABC.__init__(self, channel=self.channel)

        def _apply_filters(self, filters):
            self.kernel_filters = filters
            self._is_filtered = filters is not None

        def send(self, msg, timeout=None):
            raise can.CanOperationError('receive only')

        def shutdown(self):
            can.BusABC.shutdown(self)
            self.socket.close()

    return Bus()


def passes(filters, msg) -> bool:
    """Whether a kernel receive filter (python-can's filter dicts) lets ``msg`` through."""
    if not filters:
        return True
    return any((f['can_id'] ^ msg.arbitration_id) & f['can_mask'] == 0
               and f.get('extended', msg.is_extended_id) == msg.is_extended_id for f in filters)


def play_datagrams(port: int, schedule_path: str) -> None:
    """The player process: each frame sent at its scheduled time (1 ms slices); prints its CPU."""
    import pickle
    import socket
    with open(schedule_path, 'rb') as f:
        schedule = pickle.load(f)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    address = ('127.0.0.1', port)
    cpu0, start = time.process_time(), time.monotonic()
    for t, frame in schedule:
        delay = start + t - time.monotonic()
        if delay > 0.0005:
            time.sleep(delay)
        sock.sendto(frame, address)
    print(json.dumps({'cpu_s': time.process_time() - cpu0, 'wall_s': time.monotonic() - start}), flush=True)


def traffic(work: Path, seconds: float, frames_per_s: float) -> tuple[list, int]:
    """(seconds from the start, python-can Message) in time order: the paper drive's mapped frames
    and the filler; and how many of them are mapped."""
    import can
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
    return schedule, len(mapped)


def part_cpu(work: Path, seconds: float, frames_per_s: float, bus_kind: str = 'datagram',
             receive_filter: bool = True, sample_delay: float = 0.002, samples_per_read: int = 1) -> dict:
    import gc
    import pickle
    import can
    import rclpy
    from rclpy.parameter import Parameter
    from friction_io.spin import STOP_POLL_S, make_executor
    from vehicle_dynamics_estimator.can_bridge import CanBridgeNode
    schedule, mapped = traffic(work, seconds, frames_per_s)
    bus_frames = len(schedule)

    consumer = subprocess.Popen([str(ROOT / 'run'), 'vehicle_dynamics_estimator', 'estimator_node'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = make_executor('waitset', context)      # what the node's main spins it with
    channel = f'bench_{os.getpid()}'
    factory = datagram_bus if bus_kind == 'datagram' else (lambda: can.Bus(interface='virtual', channel=channel))
    bridge = CanBridgeNode(bus_factory=factory, context=context,
                           parameter_overrides=[Parameter('sample_delay', value=sample_delay),
                                                Parameter('samples_per_read', value=samples_per_read),
                                                Parameter('receive_filter', value=receive_filter)])
    executor.add_node(bridge)
    deadline = time.monotonic() + 30
    while (bridge.publisher.get_subscription_count() == 0 or not bridge.reader.connected) \
            and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)       # the reader's first log line (rclpy finds its caller's source: 0.1-0.7 s CPU)
    player_cpu = {}
    done = threading.Event()
    if bus_kind == 'datagram':
        filters = bridge.reader.bus.kernel_filters
        schedule = [(t, m) for t, m in schedule if passes(filters, m)]
        from can.interfaces.socketcan.socketcan import build_can_frame
        with open(work / 'schedule.pickle', 'wb') as f:
            pickle.dump([(t, build_can_frame(m)) for t, m in schedule], f)
        player = subprocess.Popen([sys.executable, __file__, '--player', str(bridge.reader.bus.port),
                                   str(work / 'schedule.pickle')], stdout=subprocess.PIPE, text=True)

        def play():
            player_cpu.update(json.loads(player.communicate()[0]))
            player_cpu['s'] = 0.0       # another process: nothing of it in this one's CPU
            done.set()
    else:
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
            player_cpu['s'] = player_cpu['cpu_s'] = time.thread_time() - cpu0
            bus.shutdown()
            done.set()

    counters0 = dict(bridge.decoder.counters)
    reader0, wakeups0 = bridge.reader.cpu_s, bridge.reader.wakeups
    published0 = bridge.published
    gc.collect()
    gc.freeze()                                       # as friction_io.spin does before spinning
    cpu0, wall0, main0 = time.process_time(), time.monotonic(), time.thread_time()
    threading.Thread(target=play, daemon=True).start()
    profiler = None
    if os.environ.get('CAN_BENCH_PROFILE'):
        import cProfile
        profiler = cProfile.Profile(time.thread_time)
        profiler.enable()
    while not done.is_set():
        executor.spin_once(timeout_sec=STOP_POLL_S)
    if profiler is not None:
        profiler.disable()
        profiler.dump_stats(os.environ['CAN_BENCH_PROFILE'])
    cpu, wall, main_cpu = time.process_time() - cpu0, time.monotonic() - wall0, time.thread_time() - main0
    counters = {k: v - counters0.get(k, 0) for k, v in bridge.decoder.counters.items()}
    reader_cpu = bridge.reader.cpu_s - reader0
    wakeups = bridge.reader.wakeups - wakeups0
    published = bridge.published - published0
    receive_filter_state = bridge.receive_filter
    bridge.reader.stop()
    work_cpu = processing_cpu(bridge, schedule)
    executor.remove_node(bridge)
    bridge.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)
    os.killpg(consumer.pid, signal.SIGTERM)       # ./run and the node it started
    consumer.wait(timeout=10)
    bridge_cpu = cpu - player_cpu['s']
    frames = counters['frames']
    return {'part': 'cpu', 'bus': bus_kind, 'receive_filter': receive_filter_state, 'sample_delay': sample_delay,
            'samples_per_read': samples_per_read, 'bus_frames_per_s': round(bus_frames / seconds, 1), 'mapped_frames_per_s_on_bus': round(mapped / seconds, 1),
            'seconds': round(wall, 2), 'frames': frames, 'frames_per_s': round(frames / wall, 1),
            'mapped_frames_per_s': round(counters['mapped_frames'] / wall, 1),
            'unknown_id_per_s': round(counters['unknown_id'] / wall, 1), 'published_per_s': round(published / wall, 1),
            'late_frames': counters['late_frames'], 'stale_samples': counters['stale_samples'],
            'reader_wakeups_per_s': round(wakeups / wall, 1),
            'process_cpu_s': round(cpu, 3), 'player_cpu_s': round(player_cpu['cpu_s'], 3),
            'player_in_process': bus_kind == 'virtual',
            'bridge_cpu_core': round(bridge_cpu / wall, 4),
            'executor_thread_core': round(main_cpu / wall, 4),
            'reader_thread_core': round(reader_cpu / wall, 4),
            'dds_threads_core': round((bridge_cpu - main_cpu - reader_cpu) / wall, 4),
            'bridge_us_per_frame': round(1e6 * bridge_cpu / max(frames, 1), 1),
            'work_without_waiting_or_sending_core': round(work_cpu / seconds, 4), 'goal_core': 0.05}


def processing_cpu(bridge, schedule) -> float:
    """CPU seconds of the bridge's per-frame and per-sample work on the frames that reached it,
    without the waiting, the bus and DDS: a fresh decoder and grid, the frames' scheduled times as
    their receive times, the reader's two calls (the batch handler, then the tick) on each 10 ms
    of traffic, every sample serialised (not sent: DDS takes a burst of thousands at a cost of its
    own, unlike one sample every 10 ms)."""
    import types
    from vehicle_dynamics_estimator.can_decoder import ChassisDecoder
    from vehicle_dynamics_estimator.can_sampling import GridSampler
    base = time.time()
    period = bridge.period_s
    bridge.decoder = ChassisDecoder(bridge.mapping)
    bridge.grid = GridSampler(bridge.decoder, bridge.params['publish_rate'])
    clock = {'now': 0}
    bridge.clock_ns = lambda: clock['now']
    encode = bridge.publisher.encode
    bridge.publisher = types.SimpleNamespace(publish_fields=lambda fields, stamp, frame_id: encode(fields, stamp, frame_id))
    slices, batch, end = [], [], period
    for t, m in schedule:
        if t >= end:
            slices.append((end, batch))
            batch, end = [], end + period
        m.timestamp = base + t
        batch.append(m)
    start = time.thread_time()
    for end, batch in slices:
        clock['now'] = int((base + end) * 1e9) + bridge.delay_ns
        bridge.on_frames(batch)
        bridge.publish_samples()
    cpu = time.thread_time() - start
    bridge.clock_ns = time.time_ns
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


def part_live(work: Path, sample_delay: float, samples_per_read: int) -> dict:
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
    from rclpy.parameter import Parameter
    bridge = CanBridgeNode(bus_factory=lambda: can.Bus(interface='virtual', channel=channel), context=context,
                           parameter_overrides=[Parameter('sample_delay', value=sample_delay),
                                                Parameter('samples_per_read', value=samples_per_read)])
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
    out = {'part': 'live', 'sample_delay': sample_delay, 'samples_per_read': samples_per_read, 'drive': 'test/scenarios/can_tiny.yaml seed 1', 'published': bridge.published,
           'late_frames': bridge.decoder.counters['late_frames'], 'stale_samples': bridge.decoder.counters['stale_samples'],
           'reader_wakeups': bridge.reader.wakeups,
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
    parser.add_argument('--bus', choices=('datagram', 'virtual'), default='datagram',
                        help='cpu: the socketcan stand-in with a player process (default), or python-can\'s '
                             'virtual bus with the player in this process')
    parser.add_argument('--sample-delay', type=float, default=None,
                        help='cpu, live: the bridge\'s sample_delay (default: the parameter\'s default)')
    parser.add_argument('--samples-per-read', type=int, default=None,
                        help='cpu, live: the bridge\'s samples_per_read (default: the parameter\'s default)')
    parser.add_argument('--no-receive-filter', action='store_true',
                        help='cpu: the bridge sets no receive filter, every frame reaches it')
    parser.add_argument('--player', nargs=2, metavar=('PORT', 'SCHEDULE'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.player:
        play_datagrams(int(args.player[0]), args.player[1])
        return 0
    from vehicle_dynamics_estimator.can_params import PARAMETERS
    delay = PARAMETERS['sample_delay'].default if args.sample_delay is None else args.sample_delay
    per_read = PARAMETERS['samples_per_read'].default if args.samples_per_read is None else args.samples_per_read
    parts = ('cpu', 'idle', 'live', 'round-trip') if args.part == 'all' else (args.part,)
    for part in parts:
        work = Path(tempfile.mkdtemp(prefix='bench_can_'))
        try:
            if part == 'cpu':
                result = part_cpu(work, args.seconds, args.frames_per_s, args.bus, not args.no_receive_filter, delay,
                                  per_read)
            elif part == 'idle':
                result = part_idle(args.seconds)
            elif part == 'live':
                result = part_live(work, delay, per_read)
            else:
                result = part_round_trip(work)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        print(json.dumps(result), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
