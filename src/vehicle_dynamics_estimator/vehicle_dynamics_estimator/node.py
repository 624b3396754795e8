"""``vehicle_dynamics_estimator estimator_node``: ChassisSignals in, TyreFrictionMeasurement out.

A thin shell around :class:`VehicleDynamicsEstimator`: message -> dict -> core -> dict -> message,
one output per processed sample (stamp and frame copied), plus a lateral one while cornering;
diagnostics on /diagnostics once per second.
"""
from __future__ import annotations

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from friction_io.cli import run_cli
from friction_io.handover import create_publisher, create_subscription, malformed_count
from friction_io.links import link_counts
from friction_io.spin import init as init_ros
from friction_io.spin import spin, steady_timer
from friction_msgs.msg import ChassisSignals, TyreFrictionMeasurement

from .estimator import VehicleDynamicsEstimator
from .params import PARAMETERS

SILENT_AFTER_S = 2.0


class EstimatorNode(Node):
    def __init__(self, handover=None, **kwargs):
        """``handover``: a friction_io.handover.Handover when the node shares its process with
        consumers of /friction/tyre (``friction_fusion graph``)."""
        super().__init__('estimator_node', **kwargs)
        self.declare_parameter('input_queue_depth', 1000, ParameterDescriptor(
            description='depth of the reliable chassis subscription and /friction/tyre publisher queues (a --max-rate replay and a slow recorder lose nothing)',
            read_only=True, integer_range=[IntegerRange(from_value=1, to_value=100000, step=1)]))
        self.declare_parameter('chassis_batch_period', 0.05, ParameterDescriptor(
            description='friction_fusion graph only: chassis messages are taken in the loop\'s other wake-ups '
                        '(a road measurement, a timer) and at least this often [s], not one wake-up each, except '
                        'while the fusion waits for them; 0: one wake-up per message. A separate estimator '
                        'process takes each message as it comes',
            read_only=True, floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]))
        values = {}
        for name, spec in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=f'{spec.description} [{spec.unit}]', read_only=True)
            if isinstance(spec.default, int):
                descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum), step=1)]
            else:
                descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                                      to_value=float(spec.maximum), step=0.0)]
            values[name] = self.declare_parameter(name, spec.default, descriptor).value
        # raises ValueError naming the bad parameter (main turns it into a message and exit 1)
        self.estimator = VehicleDynamicsEstimator.from_params(values)
        depth = self.get_parameter('input_queue_depth').value
        qos_in = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        # as deep as the input: a KEEP_LAST writer drops what a slow reliable reader (a recorder)
        # has not acknowledged once the depth is exceeded
        qos_out = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = create_publisher(self, TyreFrictionMeasurement, '/friction/tyre', qos_out, handover)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.subscription = create_subscription(self, ChassisSignals, '/vehicle/chassis', self.on_chassis, qos_in)
        self.inputs = self.outputs = self.errors = 0
        self.window_inputs = self.window_outputs = 0
        self.step_time_sum = 0.0
        self.step_time_max = 0.0
        self.step_count = 0
        self.last_input = None
        self.last_diagnostics = time.monotonic()
        self.timer = steady_timer(self, 1.0, self.publish_diagnostics)

    def on_chassis(self, fields: dict) -> None:
        """One ChassisSignals message, as its field dict (friction_io.handover.create_subscription)."""
        self.inputs += 1
        self.window_inputs += 1
        self.last_input = time.monotonic()
        start = time.perf_counter()
        try:
            results = self.estimator.process(fields)
        except Exception as exc:  # noqa: BLE001 - a malformed message must never kill the node
            self.errors += 1
            self.get_logger().error(f'chassis sample not processed: {exc}', throttle_duration_sec=5.0)
            return
        elapsed = time.perf_counter() - start
        self.step_time_sum += elapsed
        self.step_time_max = max(self.step_time_max, elapsed)
        self.step_count += 1
        for out in results:
            self.publisher.publish_fields(out, out['stamp_ns'], fields['frame_id'])
            self.outputs += 1
            self.window_outputs += 1

    def use_idle_time(self, executor) -> None:
        """Let a wait-set loop (friction_io.waitset) compute the pending brush fit when it has
        nothing else to do, one slice at a time, ahead of its due time (pending_fit.py); on other
        executors the fit is computed at its due time. The outputs are the same either way."""
        if hasattr(executor, 'add_idle_work'):
            executor.add_idle_work(self.fit_pending, self.advance_fit)

    def fit_pending(self) -> bool:
        pending = self.estimator.pending
        return pending is not None and not pending.computed

    def advance_fit(self) -> None:
        self.estimator.advance_pending_fit(1)

    def publish_diagnostics(self) -> None:
        now = time.monotonic()
        span = max(now - self.last_diagnostics, 1e-6)
        self.last_diagnostics = now
        est = self.estimator
        status = DiagnosticStatus(name='vehicle_dynamics_estimator: estimator', hardware_id='chassis')
        silent = self.last_input is not None and now - self.last_input > SILENT_AFTER_S
        if silent:
            status.level, status.message = DiagnosticStatus.WARN, f'no chassis input for {now - self.last_input:.1f} s'
        elif self.last_input is None:
            status.level, status.message = DiagnosticStatus.OK, 'waiting for chassis input'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        fields = {
            'inputs': self.inputs, 'input_rate_hz': self.window_inputs / span,
            'outputs': self.outputs, 'output_rate_hz': self.window_outputs / span,
            'processing_errors': self.errors, 'malformed_messages': malformed_count(self),
            'mean_step_us': 1e6 * self.step_time_sum / self.step_count if self.step_count else float('nan'),
            'max_step_us': 1e6 * self.step_time_max,
            # brush fits whose result came due before the loop's idle time had computed them
            # (friction_io.waitset idle work; pending_fit.py): then they held the loop as before
            'fits_computed_when_due': est.fits_computed_when_due,
            'mu': est.mu, 'mu_variance': est.mu_variance,
            'rolling_radius_ratio': est.ratio.rho, 'slip_stiffness': est.stiffness.stiffness,
            'noise_ratio_wheel_speed': est.noise.wheel_scale, 'noise_ratio_torque': est.noise.torque_scale,
            'noise_ratio_acceleration': est.noise.acceleration_scale,
            **est.effective_mass.summary(),
            **est.counters,
            **link_counts(self),
        }
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v)) for k, v in fields.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics.publish(array)
        self.window_inputs = self.window_outputs = 0


def main(args=None) -> int:
    init_ros(args)
    node = None
    try:
        try:
            node = EstimatorNode()
        except (ValueError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
            rclpy.logging.get_logger('estimator_node').error(f'invalid parameter: {exc}')
            return 1
        spin(node, configure=node.use_idle_time)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def entry_point() -> None:
    sys.exit(run_cli(main, prog='vehicle_dynamics_estimator estimator_node'))
