"""``friction_fusion fusion_node``: the live shell around :class:`~.fusion.FusionPipeline`.

Subscribes /friction/tyre (TyreFrictionMeasurement) and /road/particles (ParticleSet), publishes
one FrictionEstimate per road step on /friction/estimate (stamp copied), each fused valid mu and
lower bound as road-type evidence for the classifier on /friction/road_type_evidence
(RoadTypeEvidence, stamped like the tyre measurement) and diagnostics once a second. Messages become field dicts, the core decides everything, estimates go back through the
converter shared with the offline pipeline.
"""
from __future__ import annotations

import sys
import time
from collections import deque

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from friction_io.cli import run_cli
from friction_io.handover import create_publisher, create_subscription, malformed_count
from friction_io.links import link_counts
from friction_io.spin import init as init_ros
from friction_io.spin import spin, steady_timer
from friction_msgs.msg import (FrictionEstimate, ParticleSet, RoadClassification, RoadTypeEvidence,
                               TyreFrictionMeasurement)
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .fusion import FusionPipeline
from .params import FusionParameters

SILENT_AFTER_S = 2.0
_RANGES = {
    'road_sensor_delay': FloatingPointRange(from_value=0.0, to_value=10.0),
    'quantile_level': FloatingPointRange(from_value=1e-6, to_value=0.5),
    'tyre_wait_timeout': FloatingPointRange(from_value=1e-3, to_value=60.0),
    'attribution_horizon': FloatingPointRange(from_value=0.0, to_value=3600.0),
    'innovation_gate': FloatingPointRange(from_value=0.0, to_value=100.0),
    'unknown_road_after': FloatingPointRange(from_value=0.0, to_value=3600.0),
}


class ParameterError(Exception):
    """An invalid parameter value: the node refuses to start."""


class _Input:
    """Arrival bookkeeping of one input topic for diagnostics."""

    def __init__(self):
        self.count = 0
        self.count_at_report = 0
        self.last_wall = None

    def received(self):
        self.count += 1
        self.last_wall = time.monotonic()

    def silent(self, now):
        return self.last_wall is not None and now - self.last_wall > SILENT_AFTER_S


class FusionNode(Node):
    def __init__(self, handover=None, **kwargs):
        """``handover``: a friction_io.handover.Handover when the node shares its process with
        the producers of its inputs (``friction_fusion graph``): those are fed in process."""
        super().__init__('fusion_node', **kwargs)
        defaults = FusionParameters().as_dict()
        for name, default in defaults.items():
            descriptor = ParameterDescriptor(description=FusionParameters.DESCRIPTIONS[name], read_only=True)
            if name in _RANGES:
                descriptor.floating_point_range = [_RANGES[name]]
            if name == 'max_buffered_tyre':
                descriptor.integer_range = [IntegerRange(from_value=1, to_value=1_000_000, step=1)]
            self._declare(name, default, descriptor)
        self._declare('queue_depth', 1000, ParameterDescriptor(
            description='depth of the reliable input queues', read_only=True,
            integer_range=[IntegerRange(from_value=1, to_value=100_000, step=1)]))
        values = {name: self.get_parameter(name).value for name in defaults}
        try:
            params = FusionParameters.from_dict(values)
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        depth = int(self.get_parameter('queue_depth').value)
        self.params = params
        self.pipeline = FusionPipeline(params)
        inputs = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        outputs = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                             reliability=ReliabilityPolicy.RELIABLE)
        self.estimate_pub = create_publisher(self, FrictionEstimate, '/friction/estimate', outputs)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.evidence_pub = create_publisher(self, RoadTypeEvidence, '/friction/road_type_evidence', outputs,
                                             handover)
        create_subscription(self, TyreFrictionMeasurement, '/friction/tyre', self.on_tyre, inputs, handover)
        create_subscription(self, ParticleSet, '/road/particles', self.on_particles, inputs, handover)
        # only to check that the classifier's road types are the ones fused here
        create_subscription(self, RoadClassification, '/road/classification', self.on_classification,
                            inputs, handover)
        self.classifier_types: list | None = None
        self.inputs = {'tyre': _Input(), 'particles': _Input()}
        self.published = 0
        self.published_at_report = 0
        self.step_waits = deque()      # wall arrival time of each pending road step
        self.step_times = []           # seconds spent in the core per callback, since the last report
        self.last_report = time.monotonic()
        # armed only while a road step waits for the tyre stream (no idle wake-ups otherwise)
        self.wait_timer = steady_timer(self, min(0.05, params.tyre_wait_timeout / 2), self.on_wait_timer)
        self.wait_timer.cancel()
        steady_timer(self, 1.0, self.publish_diagnostics)
        self.get_logger().info(f'fusing {params.n_types} road types {list(params.type_names)}, '
                               f'quantile {params.quantile_level}, delay {params.road_sensor_delay} s')

    def _declare(self, name, default, descriptor):
        try:
            self.declare_parameter(name, default, descriptor)
        except ParameterException as exc:   # wrong type or out of range in a parameter file
            raise ParameterError(f'{name}: {exc}') from None

    def _run(self, call, *args):
        start = time.perf_counter()
        try:
            estimates = call(*args)
        except (ValueError, KeyError, TypeError) as exc:
            self.get_logger().warning(f'rejected input: {exc}', throttle_duration_sec=5.0)
            return
        except Exception as exc:  # noqa: BLE001 - a node never dies on a message
            self.pipeline.reject('core_error')
            self.get_logger().error(f'fusion core error, input dropped: {exc!r}', throttle_duration_sec=5.0)
            return
        self.step_times.append(time.perf_counter() - start)
        for evidence in self.pipeline.take_type_evidence():
            self.evidence_pub.publish_fields(evidence, evidence['stamp_ns'])
        for estimate in estimates:
            self.step_waits.popleft()
            self.estimate_pub.publish_fields(estimate, estimate['stamp_ns'])
            self.published += 1

    # the input callbacks get field dicts (friction_io.handover.create_subscription)
    def on_tyre(self, fields):
        self.inputs['tyre'].received()
        self._run(self.pipeline.add_tyre, fields)

    def on_particles(self, fields):
        self.inputs['particles'].received()
        before = self.pipeline.step_count
        # queue the wait before the call: the step may be applied (and popped) right away
        self.step_waits.append(time.monotonic())
        resyncs = self.pipeline.fusion.resyncs
        self._run(self.pipeline.add_particles, fields)
        if self.pipeline.step_count == before:   # refused
            self.step_waits.pop()
        if self.step_waits and self.wait_timer.is_canceled():
            self.wait_timer.reset()
        if self.pipeline.fusion.resyncs != resyncs:
            self.get_logger().warning(f'particle sets of run {self.pipeline.fusion.run_id!r} step '
                                      f'{self.pipeline.fusion.step} do not continue the mirrored run: '
                                      're-synchronised')

    def waiting_for_tyres(self) -> bool:
        """A road step is held until the tyre stream reaches its stamp (the composed graph then
        takes the chassis stream at once, not deferred: friction_io.waitset)."""
        return bool(self.step_waits)

    def _classifier_types_match(self) -> bool:
        """The classifier's road types begin with the fused ones (types born on line follow)."""
        configured = list(self.params.type_names)
        return self.classifier_types[:len(configured)] == configured

    def on_classification(self, fields):
        names = list(fields['type_names'])[1:]
        if names != self.classifier_types:
            self.classifier_types = names
            if not self._classifier_types_match():
                self.get_logger().error(f'classifier road types {names} differ from the fused ones '
                                        f'{list(self.params.type_names)}: set type_names')

    def on_wait_timer(self):
        """Fuse the oldest waiting road step without the tyre stream having reached its stamp when
        that stream is silent (no message for tyre_wait_timeout), or when the step has waited ten
        times that long anyway (a tyre stream stuck behind: bounded latency)."""
        if not self.step_waits:
            self.wait_timer.cancel()
            return
        now, timeout = time.monotonic(), self.params.tyre_wait_timeout
        waited = now - self.step_waits[0]
        last_tyre = self.inputs['tyre'].last_wall
        tyre_silent = last_tyre is None or now - last_tyre > timeout
        if (waited > timeout and tyre_silent) or waited > 10.0 * timeout:
            self._run(self.pipeline.poll, True)

    def publish_diagnostics(self):
        now = time.monotonic()
        period = max(now - self.last_report, 1e-9)
        counters = self.pipeline.counters()
        values = {}
        for name, state in self.inputs.items():
            values[f'{name}_received'] = state.count
            values[f'{name}_rate_hz'] = f'{(state.count - state.count_at_report) / period:.1f}'
            state.count_at_report = state.count
        values['estimates_published'] = self.published
        values['estimate_rate_hz'] = f'{(self.published - self.published_at_report) / period:.1f}'
        self.published_at_report = self.published
        for key, value in counters.items():
            if key == 'rejected':
                for reason, n in value.items():
                    values[f'rejected_{reason}'] = n
            else:
                values[key] = value
        if self.step_times:
            values['step_time_mean_ms'] = f'{1e3 * sum(self.step_times) / len(self.step_times):.3f}'
            values['step_time_max_ms'] = f'{1e3 * max(self.step_times):.3f}'
        self.step_times = []
        self.last_report = now
        values['malformed_messages'] = malformed_count(self)
        values.update(link_counts(self))
        silent = [name for name, state in self.inputs.items() if state.silent(now)]
        status = DiagnosticStatus(name='friction_fusion: fusion_node', hardware_id='friction_fusion')
        status.level, status.message = DiagnosticStatus.OK, 'fusing'
        if not counters['synchronized'] and counters['particle_sets']:
            status.level, status.message = DiagnosticStatus.WARN, 're-synchronising with the classifier'
        if self.classifier_types is not None and not self._classifier_types_match():
            status.level = DiagnosticStatus.ERROR
            status.message = (f'classifier road types {self.classifier_types} differ from type_names '
                              f'{list(self.params.type_names)}')
        elif silent:
            status.level = DiagnosticStatus.WARN
            status.message = f'input silent > {SILENT_AFTER_S:.0f} s: {", ".join(silent)}'
        elif counters['types_in_conflict']:
            status.level = DiagnosticStatus.WARN
            status.message = f'valid mu in conflict with road type(s) {counters["types_in_conflict"]}'
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(array)


def main(args=None) -> int:
    init_ros(args)
    try:
        node = FusionNode()
    except ParameterError as exc:
        rclpy.logging.get_logger('fusion_node').error(f'invalid parameter: {exc}')
        rclpy.try_shutdown()
        return 2
    try:
        spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion fusion_node'))
