"""``friction_fusion graph [--ros-args --params-file FILE -p k:=v]``: the whole graph in one process.

The three nodes of the system (the same classes as ``estimator_node``, ``classifier_node`` and
``fusion_node``, with the same names, so a parameter file's sections configure them as they
configure the separate processes; ``-p node_name:key:=value`` sets one node's parameter) in one
process and one executor (friction_io.spin). The links between them are handed over in process
(friction_io.handover): the estimator's /friction/tyre and the classifier's /road/particles and
/road/classification reach the fusion, and the fusion's /friction/road_type_evidence the
classifier, as the message objects the producers built, with no DDS round trip. Every topic is still published over DDS for observers outside (a recorder,
``ros2 topic echo``) whenever one is listening; inputs and /friction/estimate are DDS topics as
before.

The chassis stream (100 Hz) does not wake the loop per message: its tyre measurements matter
to the fusion only at the next road step, so it is taken in the loop's other wake-ups (a road
measurement, a timer) and at least every ``estimator_node.chassis_batch_period`` (0.05 s), and
at once while the fusion holds a road step for it (friction_io.waitset, deferred inputs). The
estimates are the same; /friction/tyre reaches outside observers up to that period later.

A brush fit, whose result is due ``estimator_node.fit_result_delay`` after its window closed, is
computed in the loop's idle time meanwhile (vehicle_dynamics_estimator.pending_fit), so it
does not hold up the road measurements that arrive while it runs.
"""
from __future__ import annotations

import sys

HANDED_OVER = ('/friction/tyre', '/road/particles', '/road/classification', '/friction/road_type_evidence')


def make_nodes(handover):
    """The estimator, classifier and fusion nodes sharing ``handover``; an invalid parameter is
    a UserError naming the node (the nodes built so far are destroyed)."""
    from friction_io.cli import UserError
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from road_classifier.node import ClassifierNode
    from vehicle_dynamics_estimator.node import EstimatorNode

    from .node import FusionNode, ParameterError
    nodes = []
    try:
        for name, cls in (('estimator_node', EstimatorNode), ('classifier_node', ClassifierNode),
                          ('fusion_node', FusionNode)):
            try:
                nodes.append(cls(handover=handover))
            except (ValueError, ParameterError, InvalidParameterTypeException,
                    InvalidParameterValueException) as exc:
                raise UserError(f'{name}: invalid parameter: {exc}') from None
            except UserError as exc:
                raise UserError(f'{name}: {exc}') from None
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def configure_loop(executor, nodes) -> None:
    """The wait-set loop takes /vehicle/chassis deferred and computes the estimator's pending fit
    in its idle time (module doc); other executors as they are."""
    from friction_io.waitset import WaitSetExecutor

    from .node import FusionNode
    from vehicle_dynamics_estimator.node import EstimatorNode
    estimator = next(node for node in nodes if isinstance(node, EstimatorNode))
    fusion = next(node for node in nodes if isinstance(node, FusionNode))
    period = estimator.get_parameter('chassis_batch_period').value
    if isinstance(executor, WaitSetExecutor) and period > 0:
        executor.defer('/vehicle/chassis', period, needed=fusion.waiting_for_tyres)
    estimator.use_idle_time(executor)


def main(args=None) -> int:
    import rclpy
    from friction_io.handover import Handover
    from friction_io.spin import init as init_ros
    from friction_io.spin import spin
    from rclpy.executors import ExternalShutdownException
    from road_classifier.node import ClassifierNode
    init_ros(args)
    nodes = []
    try:
        nodes = make_nodes(Handover(HANDED_OVER))
        spin(*nodes, configure=lambda executor: configure_loop(executor, nodes))
        # (returns on SIGINT/SIGTERM with the publishers still up)
        for node in nodes:
            if isinstance(node, ClassifierNode):
                node.publish_final_fixed_lag()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def entry() -> None:
    from friction_io.cli import run_cli
    sys.exit(run_cli(main, prog='friction_fusion graph'))
