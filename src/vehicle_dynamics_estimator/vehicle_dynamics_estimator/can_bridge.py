"""``vehicle_dynamics_estimator can_bridge``: the car's CAN bus in, /vehicle/chassis out.

A thin shell: a python-can bus read in a thread (can_reader, reopened when it goes away) feeds
each frame, with its receive time, to the decoder core (can_decoder: DBC decoding, latest-value
table, staleness) through the grid sampler (can_sampling, as ``import_can``): a ChassisSignals
at every whole ``1 / publish_rate`` of the receive clock from the latest values, stamped with that
instant, published from the reader's thread ``sample_delay`` after the instant or later. The
reader wakes then, once per ``samples_per_read`` samples, and takes every frame queued since its
last look: its wake-ups follow the sample rate, not the frame rate. Where the interface filters
in the kernel or the adapter (socketcan), only the IDs the mapping reads are let through
(``receive_filter``); elsewhere an unmapped frame costs one set lookup. /diagnostics once per second carries every count: frames,
unknown IDs, wrong lengths, out-of-range values, frames read after their sample went out, stale
samples (and the field that made them stale), bus losses and reconnections. A corrupt frame is a
counted rejection, never a stop.
"""
from __future__ import annotations

import sys
import threading
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from friction_io.cli import UserError, run_cli
from friction_io.handover import create_publisher
from friction_io.spin import init as init_ros
from friction_io.spin import spin, steady_timer
from friction_msgs.msg import ChassisSignals

from .can_decoder import ChassisDecoder
from .can_mapping import default_paths, load_mapping
from .can_params import PARAMETERS
from .can_reader import BusReader
from .can_sampling import GridSampler

CHASSIS = '/vehicle/chassis'
CLOCK_TOLERANCE_NS = 1_000_000_000     # a frame's own timestamp within 1 s before now: this host's clock


def _descriptor(spec) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=f'{spec.description} [{spec.unit}]', read_only=True)
    if spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.minimum is not None and isinstance(spec.default, int):
        descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
    elif spec.minimum is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                              to_value=float(spec.maximum), step=0.0)]
    return descriptor


class CanBridgeNode(Node):
    def __init__(self, bus_factory=None, handover=None, **kwargs):
        """``bus_factory``: a callable opening the python-can bus (default: from the parameters)."""
        super().__init__('can_bridge', **kwargs)
        p = {name: self.declare_parameter(name, spec.default, _descriptor(spec)).value
             for name, spec in PARAMETERS.items()}
        self.params = p
        if bool(p['dbc_file']) != bool(p['mapping_file']):
            raise UserError('dbc_file and mapping_file go together (a mapping names the signals of its DBC)')
        dbc, mapping = (p['dbc_file'], p['mapping_file']) if p['dbc_file'] else default_paths()
        try:
            self.mapping = load_mapping(mapping, dbc)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        self.decoder = ChassisDecoder(self.mapping)
        self.grid = GridSampler(self.decoder, p['publish_rate'])
        self.known_ids = frozenset(self.mapping.messages)
        self.delay_ns = int(round(p['sample_delay'] * 1e9))
        self.period_s = 1.0 / p['publish_rate']
        self.wake_after_ns = (p['samples_per_read'] - 1) * self.grid.period_ns + self.delay_ns
        self.read_period_s = p['samples_per_read'] * self.period_s    # the longest sleep (a clock step)
        self.receive_filter = 'off'            # what the open bus does with unmapped IDs (diagnostics)
        self.clock_ns = time.time_ns           # the host's clock, the one socketcan stamps frames on
        self.lock = threading.Lock()
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=p['queue_depth'],
                         reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = create_publisher(self, ChassisSignals, CHASSIS, qos, handover)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.published = self.window_published = self.window_frames = 0
        self.last_frames = 0
        self.last_diagnostics = time.monotonic()
        logger = self.get_logger()

        def log(level, text):
            getattr(logger, level)(text)

        # sampled and published from the reader's thread (can_reader: cheaper than a ROS timer)
        self.reader = BusReader(bus_factory or self._open_bus, self.on_frames, p['reconnect_period'], log,
                                self.publish_samples, self.period_s, self._configure_bus)
        self.diagnostics_timer = steady_timer(self, 1.0, self.publish_diagnostics)
        self.reader.start()

    def _open_bus(self):
        import can
        p = self.params
        kwargs = {'interface': p['interface'], 'channel': p['channel']}
        if p['bitrate']:
            kwargs['bitrate'] = p['bitrate']
        return can.Bus(**kwargs)

    def _configure_bus(self, bus) -> None:
        """The receive filter, where the interface applies it below Python (socketcan: the kernel;
        Kvaser, Vector, ...: the adapter). Elsewhere python-can would test every frame against
        the filter list in Python, dearer than the decoder's own lookup, so none is set."""
        import can
        self.receive_filter = 'off'
        if not self.params['receive_filter']:
            return
        if getattr(type(bus), '_apply_filters', None) is can.BusABC._apply_filters:
            self.receive_filter = 'not on this interface'
            return
        bus.set_filters([{'can_id': plan.frame_id, 'can_mask': 0x1FFFFFFF if plan.is_extended else 0x7FF,
                          'extended': plan.is_extended} for plan in self.mapping.messages.values()])
        self.receive_filter = f'{len(self.mapping.messages)} IDs'

    def on_frames(self, batch) -> None:
        """Frames from the reader thread, each at its receive time: the interface's timestamp
        (socketcan: the kernel's) when it is on this host's clock, else the time the reader took
        the batch (some adapters count from their own start). A frame of an ID the mapping does
        not read is counted and goes no further. Samples due before the last frame are published."""
        now = self.clock_ns()
        now_s, low_s = now * 1e-9, (now - CLOCK_TOLERANCE_NS) * 1e-9     # NaN, inf: not this clock
        known, key = self.known_ids, self.mapping.message_key
        frame = self.grid.frame
        due = []
        unknown = 0
        with self.lock:
            for msg in batch:
                if key(msg.arbitration_id, msg.is_extended_id) not in known and not msg.is_error_frame:
                    unknown += 1
                    continue
                stamp = msg.timestamp
                due += frame(int(stamp * 1e9) if low_s <= stamp <= now_s else now, msg.arbitration_id, msg.data,
                             msg.is_extended_id, msg.is_error_frame, msg.is_remote_frame)
            if unknown:
                self.decoder.count_unknown(unknown)
                stamp = batch[-1].timestamp       # an unmapped frame shows the instants before it complete too
                due += self.grid.until(int(stamp * 1e9) if low_s <= stamp <= now_s else now)
        self._publish(due)

    def publish_samples(self, read_ns: int | None = None) -> float | None:
        """The reader's tick: the samples of the instants at least ``sample_delay`` before
        ``read_ns`` (when the reader took the queue; default now), also when no frame came.
        Returns the seconds until the reader should wake next (``sample_delay`` after the
        ``samples_per_read``-th instant from now), None when every signal will be stale by the
        next instant (a silent bus: nothing is due until a frame comes)."""
        with self.lock:
            due = self.grid.until((self.clock_ns() if read_ns is None else read_ns) - self.delay_ns)
            next_ns = self.grid.next_ns
            quiet = next_ns is None or self.decoder.silent_at(next_ns)
        self._publish(due)
        if quiet:
            return None
        return min(self.read_period_s, max(0.0, (next_ns + self.wake_after_ns - self.clock_ns()) * 1e-9))

    def _publish(self, samples) -> None:
        for fields in samples:
            stamp = fields.pop('stamp_ns')
            self.publisher.publish_fields(fields, stamp, self.params['frame_id'])
            self.published += 1
            self.window_published += 1

    def publish_diagnostics(self) -> None:
        now = time.monotonic()
        span = max(now - self.last_diagnostics, 1e-6)
        self.last_diagnostics = now
        with self.lock:
            counts = self.decoder.summary()
        reader = self.reader
        status = DiagnosticStatus(name='vehicle_dynamics_estimator: can_bridge', hardware_id=self.params['channel'])
        frames = counts['frames']
        if not reader.connected:
            status.level = DiagnosticStatus.ERROR
            status.message = f'CAN bus not open: {reader.last_error or "opening"}'
        elif frames == self.last_frames:
            status.level, status.message = DiagnosticStatus.WARN, 'no CAN frames'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        values = {
            'connected': reader.connected, 'receive_filter': self.receive_filter,
            'frame_rate_hz': (frames - self.last_frames) / span,
            'published': self.published, 'publish_rate_hz': self.window_published / span,
            **counts, **reader.counters,
        }
        self.last_frames = frames
        self.window_published = 0
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)

    def destroy_node(self):
        self.reader.stop()
        return super().destroy_node()


def main(args=None) -> int:
    init_ros(args)
    node = None
    try:
        try:
            node = CanBridgeNode()
        except UserError as exc:
            rclpy.logging.get_logger('can_bridge').error(str(exc))
            return 2
        except (ValueError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
            rclpy.logging.get_logger('can_bridge').error(f'invalid parameter: {exc}')
            return 2
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def entry_point() -> None:
    sys.exit(run_cli(main, prog='vehicle_dynamics_estimator can_bridge'))
