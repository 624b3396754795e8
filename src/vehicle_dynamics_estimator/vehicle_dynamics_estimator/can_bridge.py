"""``vehicle_dynamics_estimator can_bridge``: the car's CAN bus in, /vehicle/chassis out.

A thin shell: a python-can bus read in a thread (can_reader, reopened when it goes away) feeds
each frame, with its receive time, to the decoder core (can_decoder: DBC decoding, latest-value
table, staleness) through the grid sampler (can_sampling, as ``import_can``): a ChassisSignals
at every whole ``1 / publish_rate`` of the receive clock from the latest values, stamped with that
instant, published from the reader's thread as soon as a later frame or the reader's tick shows
the instant has passed. /diagnostics once per second carries every count: frames, unknown
IDs, wrong lengths, out-of-range values, stale samples (and the field that made them stale), bus
losses and reconnections. A corrupt frame is a counted rejection, never a stop.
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
SAMPLE_MARGIN_NS = 5_000_000           # a quiet bus: a grid instant is sampled 5 ms after it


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
                                p['batch_period'], self.publish_sample, 1.0 / p['publish_rate'])
        self.diagnostics_timer = steady_timer(self, 1.0, self.publish_diagnostics)
        self.reader.start()

    def _open_bus(self):
        import can
        p = self.params
        kwargs = {'interface': p['interface'], 'channel': p['channel']}
        if p['bitrate']:
            kwargs['bitrate'] = p['bitrate']
        return can.Bus(**kwargs)

    def on_frames(self, batch) -> None:
        """Frames from the reader thread, each at its receive time: the interface's timestamp
        (socketcan: the kernel's) when it is on this host's clock, else the time the reader got it
        (some adapters count from their own start). Samples that fall due are published."""
        now = time.time_ns()
        frame = self.grid.frame
        due = []
        with self.lock:
            for msg in batch:
                t_ns = int(msg.timestamp * 1e9)
                if not now - CLOCK_TOLERANCE_NS <= t_ns <= now:
                    t_ns = now
                due += frame(t_ns, msg.arbitration_id, msg.data, msg.is_extended_id, msg.is_error_frame,
                             msg.is_remote_frame)
        self._publish(due)

    def publish_sample(self) -> None:
        """The reader's tick: the samples of the grid instants already past (a margin for frames
        still on their way into the queue), also when no frame came."""
        with self.lock:
            due = self.grid.until(time.time_ns() - SAMPLE_MARGIN_NS)
        self._publish(due)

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
            'connected': reader.connected, 'frame_rate_hz': (frames - self.last_frames) / span,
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
