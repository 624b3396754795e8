"""Stamp alignment of the tyre stream (100 Hz) with the road stream (20 Hz).

The rule (zero-order hold): the road sensor samples the road at the front axle, so a road
measurement stamped s_k describes the road under the tyres from s_k + road_sensor_delay until the
next road measurement takes over. A tyre measurement stamped t therefore belongs to the most recent
road step k with s_k + delay <= t and is fused with the road-type associations of step k.

Consequences for the order of work, identical live and offline:
- step k is applied (resampling, associations, estimate) only after every tyre measurement stamped
  before s_k + delay has been fused with step k-1's associations. That is known once a tyre
  message stamped >= s_k + delay has been seen (the tyre stream is continuous: the estimator emits
  one message per chassis sample, valid or not), or when the caller forces it (the node after a
  wall-time wait on a silent chassis stream, the offline pipeline at the end of the bag);
- a tyre measurement stamped in [s_k + delay, s_k+1 + delay) waits in a buffer until step k+1 is
  known, because only then is it certain that it does not belong to step k+1.

Time jumping back (a bag replayed again into running nodes) by more than ``JUMP_BACK_NS`` on
either stream ends the old timeline: its pending steps and buffered measurements are applied as at
the end of a bag, and the tyre clock starts again (counted: ``time_jumps``).
"""
from __future__ import annotations

import heapq
from collections import deque
from itertools import count
from typing import Any

JUMP_BACK_NS = 1_000_000_000


class StampAligner:
    """Orders buffered tyre measurements and road steps into the sequence the fusion applies."""

    def __init__(self, road_sensor_delay_ns: int = 0, max_buffered: int = 2000):
        self.delay_ns = int(road_sensor_delay_ns)
        self.max_buffered = int(max_buffered)
        self._steps: deque = deque()      # (effective stamp, payload), in arrival order
        self._tyres: list = []            # heap of (stamp, arrival number, payload)
        self._arrival = count()
        self.latest_tyre_ns: int | None = None
        self.last_step_effective_ns: int | None = None
        self.late_tyres = 0               # arrived after the step they belong to was applied
        self.overflow_tyres = 0           # fused before their step was known (buffer full)
        self.forced_steps = 0             # applied without the tyre stream having caught up
        self.time_jumps = 0               # a stream's stamps went back: a new timeline began
        self._last_step_ns: int | None = None
        self._carried: list = []          # events of an ended timeline, returned by pop_ready

    def add_tyre(self, stamp_ns: int, payload: Any = None) -> None:
        """Note a tyre message; ``payload`` None = carries no valid mu, only advances the tyre clock."""
        stamp_ns = int(stamp_ns)
        if self.latest_tyre_ns is not None and stamp_ns < self.latest_tyre_ns - JUMP_BACK_NS:
            self._new_timeline()
        if self.latest_tyre_ns is None or stamp_ns > self.latest_tyre_ns:
            self.latest_tyre_ns = stamp_ns
        if payload is None:
            return
        if self.last_step_effective_ns is not None and stamp_ns < self.last_step_effective_ns:
            self.late_tyres += 1
        heapq.heappush(self._tyres, (stamp_ns, next(self._arrival), payload))

    def add_step(self, stamp_ns: int, payload: Any) -> None:
        stamp_ns = int(stamp_ns)
        if self._last_step_ns is not None and stamp_ns < self._last_step_ns - JUMP_BACK_NS:
            self._new_timeline()
        self._last_step_ns = stamp_ns
        self._steps.append((stamp_ns + self.delay_ns, payload))

    def _new_timeline(self) -> None:
        """Stamps went back: finish the old timeline now, restart the clocks."""
        self.time_jumps += 1
        events = self.flush()
        while self._tyres:
            events.append(('tyre', heapq.heappop(self._tyres)[2]))
        self._carried = events
        self.latest_tyre_ns = None
        self.last_step_effective_ns = None
        self._last_step_ns = None

    @property
    def pending_steps(self) -> int:
        return len(self._steps)

    @property
    def buffered_tyres(self) -> int:
        return len(self._tyres)

    def pop_ready(self, force: bool = False) -> list[tuple[str, Any]]:
        """The ('tyre', payload) and ('step', payload) events that can be applied now, in order.

        ``force`` applies the oldest pending step even if the tyre stream has not reached it.
        """
        if not (self._steps or self._carried or len(self._tyres) > self.max_buffered):
            return []          # most tyre messages: nothing waits
        events, self._carried = self._carried, []
        while self._steps:
            effective_ns, payload = self._steps[0]
            caught_up = self.latest_tyre_ns is not None and self.latest_tyre_ns >= effective_ns
            if not caught_up:
                if not force:
                    break
                self.forced_steps += 1
                force = False
            while self._tyres and self._tyres[0][0] < effective_ns:
                events.append(('tyre', heapq.heappop(self._tyres)[2]))
            self._steps.popleft()
            self.last_step_effective_ns = effective_ns
            events.append(('step', payload))
        while len(self._tyres) > self.max_buffered:
            self.overflow_tyres += 1
            events.append(('tyre', heapq.heappop(self._tyres)[2]))
        return events

    def flush(self) -> list[tuple[str, Any]]:
        """Apply every pending step (end of input), keeping tyres that follow the last step buffered."""
        events, self._carried = self._carried, []
        while self._steps:
            events.extend(self.pop_ready(force=True))
        return events
