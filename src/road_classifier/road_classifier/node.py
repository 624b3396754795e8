"""`road_classifier classifier_node`: the RBMCDA classifier on line (a thin shell over rbmcda).

Subscribes /road/surface (RoadSurfaceMeasurement) and the fusion's /friction/road_type_evidence
(RoadTypeEvidence: each valid mu and lower bound multiplies the particle weights at the step its
stamp fixes, type_evidence.py); for every accepted measurement publishes
/road/classification (the association marginal) and /road/particles, and, `fixed_lag` steps
later, the fixed-lag marginal on /road/classification_smoothed stamped like the measurement it
classifies. When /road/surface has been silent for `end_of_drive_s` (the drive ended, or the
sensor stopped), the last `fixed_lag` measurements get theirs from the latest posterior, while
every subscriber (a recorder too) is still listening; so they do, for what is left, when the
node shuts down (SIGINT) (:meth:`ClassifierNode.publish_final_fixed_lag`). Each measurement gets
exactly one smoothed output: a drive that goes on after a pause continues from the next step.
Diagnostics on /diagnostics once per second. Parameters: every key of params.ALL_KEYS (defaults
from the bundled config/default.yaml) plus `qos_depth`, `save_model` and `end_of_drive_s`;
`--params FILE` is short for `--ros-args --params-file FILE`.
"""
from __future__ import annotations

import secrets
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from friction_io.cli import UserError, run_cli
from friction_io.handover import create_publisher, create_subscription, malformed_count, take_queued
from friction_io.links import link_counts
from friction_io.spin import init as init_ros
from friction_io.spin import spin, steady_timer
from friction_msgs.msg import ParticleSet, RoadClassification, RoadSurfaceMeasurement, RoadTypeEvidence
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.duration import Duration
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                               ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from .messages import classification_fields, particle_set_fields, smoothed_fields
from .intake import Intake
from .params import ALL_KEYS, default_params_path, read_parameter_file, validate_params
from .model_file import write_model
from .rbmcda import RBMCDAFilter
from . import type_evidence

SILENCE_WARN_S = 2.0
END_OF_DRIVE_CHECK_S = 0.1   # how often the silence of /road/surface is looked at


def _descriptor(name: str, spec, default) -> tuple[ParameterDescriptor, object]:
    """(descriptor, value to declare) of one table entry; list types from the default."""
    desc = ParameterDescriptor(description=spec.description, read_only=True)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if isinstance(default, bool):
        return desc, default
    if isinstance(default, int):
        if spec.low is not None:
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                               step=1)]
        return desc, default
    if isinstance(default, float):
        if spec.low is not None:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high), step=0.0)]
        return desc, default
    if isinstance(default, list):
        kinds = {'type_names': ParameterType.PARAMETER_STRING_ARRAY,
                 'component_type': ParameterType.PARAMETER_INTEGER_ARRAY}
        desc.type = kinds.get(name, ParameterType.PARAMETER_DOUBLE_ARRAY)
        if not default:
            return desc, None
        if desc.type == ParameterType.PARAMETER_DOUBLE_ARRAY:
            default = [float(v) for v in default]
        return desc, default
    return desc, default


class ClassifierNode(Node):
    def __init__(self, handover=None, **kwargs):
        """``handover``: a friction_io.handover.Handover when the node shares its process with
        consumers of its outputs (``friction_fusion graph``)."""
        super().__init__('classifier_node', **kwargs)
        try:
            file_values = read_parameter_file(default_params_path())
        except ValueError as exc:
            raise UserError(f'bundled defaults: {exc}') from None
        values = {}
        for name, spec in ALL_KEYS.items():
            default = file_values.get(name, spec.default)
            desc, value = _descriptor(name, spec, default)
            try:
                if value is None:
                    self.declare_parameter(name, rclpy.Parameter.Type.DOUBLE_ARRAY, desc)
                else:
                    self.declare_parameter(name, value, desc)
            except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
                raise UserError(f'invalid parameter {name}: {exc}') from None
            try:
                got = self.get_parameter(name).value
            except ParameterUninitializedException:   # an empty list left unset
                got = None
            values[name] = [] if got is None else got
        try:
            depth = self.declare_parameter('qos_depth', 1000, ParameterDescriptor(
                description='queue depth of the input and output topics (reliable)',
                read_only=True,
                integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)])).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise UserError(f'invalid parameter qos_depth: {exc}') from None
        try:
            self.save_model_path = self.declare_parameter('save_model', '', ParameterDescriptor(
                description='parameter file the current road model (trained and born types) is '
                'written to at shutdown and on the ~/save_model service ("": never)')).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise UserError(f'invalid parameter save_model: {exc}') from None
        self.create_service(Trigger, '~/save_model', self.on_save_model)
        try:
            self.end_of_drive_s = self.declare_parameter('end_of_drive_s', 1.0, ParameterDescriptor(
                description='seconds without /road/surface after which the last fixed_lag measurements '
                'get their /road/classification_smoothed from the latest posterior (0: only at shutdown); '
                'keep it below the idle time of any recorder',
                read_only=True,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0, step=0.0)])).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise UserError(f'invalid parameter end_of_drive_s: {exc}') from None
        try:
            params = validate_params(values)
            self.filter = RBMCDAFilter.from_params(params, keep_history=False)
        except ValueError as exc:
            raise UserError(f'invalid parameter: {exc}') from None
        self.lag = params['fixed_lag']
        self.lag_stamps = np.zeros(self.lag + 1, dtype=np.int64)
        self.lag_frames = [''] * (self.lag + 1)
        self.run_id = secrets.token_hex(8)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        self.pub_class = create_publisher(self, RoadClassification, '/road/classification', qos, handover)
        self.pub_smooth = create_publisher(self, RoadClassification, '/road/classification_smoothed',
                                           qos, handover)
        self.pub_particles = create_publisher(self, ParticleSet, '/road/particles', qos, handover)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        create_subscription(self, RoadSurfaceMeasurement, '/road/surface', self.on_surface, qos)
        self.type_evidence = type_evidence.for_filter(self.filter, self.run_id)
        self._evidence_sub = None
        if self.type_evidence is not None:
            self._evidence_sub = create_subscription(self, RoadTypeEvidence, '/friction/road_type_evidence',
                                                     self.on_type_evidence, qos, handover)
        steady_timer(self, 1.0, self.publish_diagnostics)
        if self.end_of_drive_s > 0:
            steady_timer(self, min(END_OF_DRIVE_CHECK_S, self.end_of_drive_s), self._check_end_of_drive)
        self.inputs = self.outputs = 0
        self.intake = Intake(self.filter, self.type_evidence)
        self.last_input_time = None
        self.step_times: list[float] = []
        self.last_result = None
        self._smoothed_from = 0      # steps before this have had their smoothed output
        self._period_start = time.monotonic()
        self._period_counts = (0, 0)
        self._last_warning = 0.0
        self._rejected_births = 0
        self.get_logger().info(
            f'classifier_node: {self.filter.n} particles, {len(self.filter.type_names)} types '
            f'({", ".join(self.filter.type_names)}), prior {params["prior"]}, noise '
            f'{params["noise_model"]}, fixed lag {self.lag}, run {self.run_id}')

    @property
    def rejected(self) -> dict:
        """Rejected measurements by reason."""
        return self.intake.rejected

    def _warn_rejected(self, reason: str, detail: str) -> None:
        now = time.monotonic()
        if now - self._last_warning > 1.0:          # throttled: one warning per second at most
            self._last_warning = now
            self.get_logger().warning(f'rejected measurement ({reason}): {detail}; '
                                      f'rejected so far: {self.intake.rejected}')

    def on_surface(self, fields: dict) -> None:
        """One RoadSurfaceMeasurement, as its field dict (friction_io.handover.create_subscription)."""
        self.inputs += 1
        self.last_input_time = time.monotonic()
        stamp = fields['stamp_ns']
        # evidence already here goes first, whatever the executor's order (it may be due now)
        take_queued(self._evidence_sub)
        started = time.perf_counter()
        result, reason, detail = self.intake.step(stamp, fields['values'])
        if result is None:
            self._warn_rejected(reason, detail)
            return
        self.step_times.append(time.perf_counter() - started)
        births = self.filter.births
        if births is not None and births.rejected_births > self._rejected_births:
            self._rejected_births = births.rejected_births
            self.get_logger().warning(f'a born road type went singular (a non-finite region or '
                                      f'a variance that is not positive): birth refused; '
                                      f'refused so far: {births.rejected_births}')
        frame = fields['frame_id']
        slot = result.step % (self.lag + 1)
        self.lag_stamps[slot] = stamp
        self.lag_frames[slot] = frame
        names = self.filter.type_names
        # the particle set first: it is on the fusion's critical path to the friction estimate
        self.pub_particles.publish_fields(particle_set_fields(result, self.run_id, names), stamp, frame)
        self.pub_class.publish_fields(classification_fields(result, names), stamp, frame)
        self.outputs += 1
        if result.smoothed is not None and result.smoothed[0] >= self._smoothed_from:
            self._publish_smoothed(result, result.smoothed)
        self.last_result = result

    def on_type_evidence(self, fields: dict) -> None:
        """One RoadTypeEvidence from the fusion: kept for its step (type_evidence.py); a refused
        one is counted and logged (throttled), the weights stay as they were."""
        reason = self.type_evidence.add(fields)
        if reason is not None:
            self.get_logger().warning(f'road-type evidence refused ({reason}): run {fields.get("run_id")!r} '
                                      f'step {fields.get("step")}; refused so far: {self.type_evidence.rejected}',
                                      throttle_duration_sec=5.0)

    def _publish_smoothed(self, result, lagged) -> None:
        old = lagged[0] % (self.lag + 1)
        self.pub_smooth.publish_fields(smoothed_fields(result, self.filter.type_names, lagged),
                                       int(self.lag_stamps[old]), self.lag_frames[old])

    def publish_final_fixed_lag(self) -> int:
        """The fixed-lag marginals not yet published (up to the last `fixed_lag` measurements),
        from the latest posterior: at the end of a drive and at shutdown. Returns how many were
        published."""
        if self.last_result is None:
            return 0
        remaining = [lagged for lagged in self.filter.fixed_lag() if lagged[0] >= self._smoothed_from]
        self._smoothed_from = self.filter.k
        for lagged in remaining:
            self._publish_smoothed(self.last_result, lagged)
        if remaining:   # reliable: let the subscribers acknowledge before going on (or away)
            self.pub_smooth.wait_for_all_acked(Duration(seconds=2.0))
        return len(remaining)

    def _check_end_of_drive(self) -> None:
        if self.last_input_time is None or time.monotonic() - self.last_input_time < self.end_of_drive_s:
            return
        published = self.publish_final_fixed_lag()
        if published:
            self.get_logger().info(f'no /road/surface for {self.end_of_drive_s:g} s: published the '
                                   f'fixed-lag classification of the last {published} measurements')

    def save_model(self) -> str:
        """Write the current road model to ``save_model`` (model_file); the path written."""
        if not self.save_model_path:
            raise ValueError('the save_model parameter names no file')
        if self.last_result is None:
            raise ValueError('no measurement classified yet')
        write_model(self.save_model_path, self.filter.params, self.last_result,
                    self.filter.type_names, comment=f'classifier_node run {self.run_id}')
        return self.save_model_path

    def on_save_model(self, request, response):
        try:
            response.message, response.success = f'wrote {self.save_model()}', True
        except (OSError, ValueError) as exc:
            response.message, response.success = str(exc), False
        return response

    def publish_diagnostics(self) -> None:
        now = time.monotonic()
        period = max(now - self._period_start, 1e-9)
        inputs, outputs = self._period_counts
        status = DiagnosticStatus(name='road_classifier: classifier_node', hardware_id='')
        silent = (self.last_input_time is not None and now - self.last_input_time > SILENCE_WARN_S)
        status.level = DiagnosticStatus.WARN if silent else DiagnosticStatus.OK
        status.message = ('no /road/surface for %.1f s' % (now - self.last_input_time)) if silent \
            else ('waiting for /road/surface' if self.last_input_time is None else 'classifying')
        watch = self.intake.clutter
        if watch.alarm and not silent:
            status.level = DiagnosticStatus.WARN
            status.message = (f'{100 * watch.fraction:.0f} % of the last {len(watch.recent)} measurements '
                              f'explained as clutter (model: {100 * self.filter.trained_model.clutter_probability:.1f} %): '
                              'the road or the sensor differs from the trained model; retrain (road_classifier train)')
        noise = self.intake.noise
        if noise.alarm and not silent and not watch.alarm:
            status.level = DiagnosticStatus.WARN
            status.message = (f'road-sensor noise {noise.ratio:.2f} x the trained (standard deviation, '
                              f'last {len(noise.recent)} road measurements; alarm outside '
                              f'{noise.low:g}-{noise.high:g}): the sensor differs from its calibration; '
                              'recalibrate (road_classifier train)')
        steps = np.array(self.step_times) if self.step_times else np.zeros(1)
        values = {'inputs': self.inputs, 'outputs': self.outputs,
                  'input_rate_hz': (self.inputs - inputs) / period,
                  'output_rate_hz': (self.outputs - outputs) / period,
                  'step_time_mean_ms': 1e3 * float(steps.mean()),
                  'step_time_max_ms': 1e3 * float(steps.max()),
                  'particles': self.filter.n, 'run_id': self.run_id, 'fixed_lag': self.lag}
        values.update({f'rejected_{k}': v for k, v in self.intake.rejected.items()})
        values['malformed_messages'] = malformed_count(self)
        if self.filter.births is not None:
            values.update({'confirmed_births': self.filter.births.confirmed_births,
                           'rejected_births': self.filter.births.rejected_births})
        values.update({'clutter_fraction_recent': watch.fraction, 'clutter_alarm_threshold': watch.threshold,
                       'clutter_alarm_steps': watch.alarm_steps})
        values.update({'sensor_noise_ratio': noise.ratio, 'sensor_noise_ratio_high': noise.high,
                       'sensor_noise_ratio_low': noise.low, 'noise_alarm_steps': noise.alarm_steps})
        if self.type_evidence is not None:
            values.update(self.type_evidence.counters())
        values.update(link_counts(self))
        if self.last_result is not None:
            values['effective_sample_size'] = self.last_result.ess
            values['road_type'] = self.filter.type_names[self.last_result.road_type - 1] \
                if self.last_result.road_type else 'clutter'
            values['log_evidence'] = self.filter.log_evidence
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(array)
        self.step_times.clear()
        self._period_start, self._period_counts = now, (self.inputs, self.outputs)


def ros_arguments(args: list) -> list:
    """Let `--params FILE` (as the offline tools take it) stand for `--ros-args --params-file
    FILE`; everything else is passed to rclpy as it is."""
    out = []
    items = iter(args)
    for item in items:
        if item == '--params' or item.startswith('--params='):
            path = item.split('=', 1)[1] if '=' in item else next(items, None)
            if not path:
                raise UserError('--params needs a parameter file')
            if not Path(path).is_file():
                raise UserError(f'parameter file not found: {path}')
            out += ['--ros-args', '--params-file', path]
        else:
            out.append(item)
    return out


def main(args=None):
    args = ros_arguments(list(sys.argv if args is None else args))
    init_ros(args)
    node = None
    try:
        node = ClassifierNode()
        spin(node)                     # returns on SIGINT/SIGTERM with the publishers still up
        node.publish_final_fixed_lag()
        if node.save_model_path and node.last_result is not None:
            try:
                node.get_logger().info(f'road model written to {node.save_model()}')
            except OSError as exc:
                node.get_logger().error(f'save_model: {exc}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except UserError:
        raise   # run_cli prints it: one line, exit 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier classifier_node'))
