"""A CAN log played onto a python-can bus at its recorded timing (tests, benchmarks, bench rigs).

Each frame is sent when its recorded time, moved to now, comes, and carries that scheduled time
as its timestamp: what an ECU sending on time and a receiving kernel would give, whatever the
player's own sleep jitter. On the ``virtual`` interface the bus must be opened with
``preserve_timestamps=True`` for the timestamp to arrive; socketcan stamps frames itself.
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Iterable


def play(messages: Iterable, bus, stop: threading.Event | None = None,
         after_send: Callable[[int], None] | None = None) -> int:
    """Send ``messages`` (python-can Messages in time order) on ``bus``; returns the count sent.
    ``after_send(k)`` is called after the k-th frame (a test injecting frames of its own)."""
    start_wall = time.time()
    start_mono = time.monotonic()
    first = None
    count = 0
    for msg in messages:
        if stop is not None and stop.is_set():
            break
        if first is None:
            first = msg.timestamp
        offset = msg.timestamp - first
        delay = start_mono + offset - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        msg.timestamp = start_wall + offset
        bus.send(msg)
        if after_send is not None:
            after_send(count)
        count += 1
    return count
