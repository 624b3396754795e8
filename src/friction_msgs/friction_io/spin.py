"""How every node of the system spins.

One place for what keeps a node's per-message latency low and steady on a small vehicle PC:

- the start-up heap (rclpy, numpy, scipy, the node's own tables: some 10^5 objects) is frozen
  out of the cyclic garbage collector (``gc.freeze``), so a full collection, which otherwise
  walks all of them and stalls a callback for milliseconds, only sees what the node allocated
  since. Nothing is leaked by this: frozen objects are the ones that live as long as the node;
- the callbacks run in :class:`~friction_io.waitset.WaitSetExecutor`, a wait-set loop of ours,
  the cheapest executor per message measured here (``tools/bench.sh executors``). The
  environment variable ``FRICTION_EXECUTOR`` (``waitset``, ``single``, ``multi``, ``events``)
  selects another, so a benchmark can compare them on the real graph;
- SIGINT and SIGTERM (with :func:`init`) are a request to stop, not a shutdown: :func:`spin`
  returns with the context and every publisher still up, so a node can publish what it owes
  at the end (the classifier's last fixed-lag marginals) before it is destroyed. rclpy's own
  handlers shut the context down from another thread at a moment of their choosing, so a
  publication after Ctrl-C raced against it and sometimes failed.
"""
from __future__ import annotations

import gc
import os
import signal
import threading
import time

from .cli import UserError

EXECUTORS = ('waitset', 'single', 'multi', 'events')
EXECUTOR_VARIABLE = 'FRICTION_EXECUTOR'
# a path: the spin loop runs under cProfile and writes its statistics there when it returns
# (a developer's tool: where a live node's CPU goes; pstats reads the file)
PROFILE_VARIABLE = 'FRICTION_PROFILE'
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# How long a wait may block before the stop request is looked at: a signal's Python handler
# runs only when the main thread is back from the rcl wait.
STOP_POLL_S = 0.1

_stop = threading.Event()


def _request_stop(signum, _frame) -> None:
    if _stop.is_set():          # the second Ctrl-C: do not wait for the orderly end
        raise KeyboardInterrupt
    _stop.set()


def init(args=None) -> None:
    """``rclpy.init`` with SIGINT and SIGTERM as a stop request (see the module's docstring)
    instead of rclpy's handlers; a second signal raises KeyboardInterrupt."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    _stop.clear()
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, _request_stop)


def stop_requested() -> bool:
    return _stop.is_set()


def spin(*nodes, configure=None) -> None:
    """Spin ``nodes`` (one process, one executor) until a stop signal (returns) or a shutdown
    of the context (ExternalShutdownException); KeyboardInterrupt propagates too. The caller
    owns the nodes' and rclpy's clean-up. ``configure(executor)``, when given, is called with the
    executor before it spins (e.g. the composed graph's deferred inputs, friction_io.waitset)."""
    from rclpy.executors import ExternalShutdownException
    name = os.environ.get(EXECUTOR_VARIABLE) or 'waitset'
    if name == 'multi' and len(nodes) > 1:
        # it runs different nodes' callbacks in parallel threads: nodes that hand messages over
        # to each other (friction_io.handover) would then be entered from two threads at once
        raise UserError(f'{EXECUTOR_VARIABLE}=multi: not for several nodes in one process')
    executor = make_executor(name, nodes[0].context)
    for node in nodes:
        executor.add_node(node)
    if configure is not None:
        configure(executor)
    gc.collect()
    gc.freeze()
    context = nodes[0].context
    profile_path = os.environ.get(PROFILE_VARIABLE)
    profiler = None
    if profile_path:
        import cProfile
        profiler = cProfile.Profile(time.thread_time)   # CPU of this thread, not wall time
        profiler.enable()
    try:
        # spin_once, not spin: the events executor's spin() delivers nothing with these wheels
        # (no message, no timer, deaf to SIGTERM), and every loop must look at the stop request
        while context.ok() and not _stop.is_set():
            executor.spin_once(timeout_sec=STOP_POLL_S)
        if not context.ok():
            raise ExternalShutdownException()
    finally:
        if profiler is not None:
            profiler.disable()
            profiler.dump_stats(profile_path)
        for node in nodes:
            executor.remove_node(node)


def make_executor(name: str, context):
    """The executor called ``name`` (one of :data:`EXECUTORS`) on ``context``."""
    if name == 'waitset':
        from .waitset import WaitSetExecutor
        return WaitSetExecutor(context=context)
    if name == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    if name == 'multi':
        from rclpy.executors import MultiThreadedExecutor
        return MultiThreadedExecutor(context=context)
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    raise UserError(f'{EXECUTOR_VARIABLE}={name!r}: not one of {", ".join(EXECUTORS)}')


def steady_timer(node, period_s: float, callback):
    """A timer of ``node`` on the steady (monotonic wall) clock, whatever ``use_sim_time`` says.

    Diagnostics and wall-clock timeouts are about the process, not the data: with
    ``use_sim_time`` a ROS-time timer would not fire until /clock advances (a replay waiting for
    the graph's diagnostics before it publishes /clock would wait forever), and would fire at
    the replay's rate instead of once per second.
    """
    from rclpy.clock import Clock, ClockType
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
