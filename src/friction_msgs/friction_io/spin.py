"""How every node of the system spins.

One place for what keeps a node's per-message latency low and steady on a small vehicle PC:

- the start-up heap (rclpy, numpy, scipy, the node's own tables: some 10^5 objects) is frozen
  out of the cyclic garbage collector (``gc.freeze``), so a full collection, which otherwise
  walks all of them and stalls a callback for milliseconds, only sees what the node allocated
  since. Nothing is leaked by this: frozen objects are the ones that live as long as the node.
"""
from __future__ import annotations

import gc


def spin(node) -> None:
    """Spin ``node`` until shutdown; KeyboardInterrupt and ExternalShutdownException propagate
    to the caller, which owns the node's and rclpy's clean-up."""
    import rclpy
    gc.collect()
    gc.freeze()
    rclpy.spin(node)


def steady_timer(node, period_s: float, callback):
    """A timer of ``node`` on the steady (monotonic wall) clock, whatever ``use_sim_time`` says.

    Diagnostics and wall-clock timeouts are about the process, not the data: with
    ``use_sim_time`` a ROS-time timer would not fire until /clock advances (a replay waiting for
    the graph's diagnostics before it publishes /clock would wait forever), and would fire at
    the replay's rate instead of once per second.
    """
    from rclpy.clock import Clock, ClockType
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
