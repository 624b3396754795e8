"""Per-particle history of the road type under the car, for attributing a mu to the road its data
came from.

A valid mu is identified from an excitation that can end seconds before the estimator publishes it
(a fit completes ``episode_gap`` after the episode, over a window of up to 15 s). The road type a
particle has at the message stamp may already be the next surface's. So each particle keeps the
road type (last non-clutter association) it held at each of the last road steps, and a mu is
attributed over the steps covering its excitation span.

State: ``stamps`` (capacity,) the effective stamps s_k + road_sensor_delay of the steps held, and
``types`` (N particles, capacity) their road types, both rings over the same slots. ``types`` is
resampled with the classifier's ancestors in one indexing pass, like m and P. The ring holds at
least ``horizon`` of steps: when it is full and its oldest step still covers a time within the
horizon, it doubles, so its size follows the measured road step times.
"""
from __future__ import annotations

import numpy as np

INITIAL_CAPACITY = 64


class RoadTypeHistory:
    def __init__(self, n_particles: int, horizon_ns: int):
        self.horizon_ns = int(horizon_ns)
        self.stamps = np.zeros(INITIAL_CAPACITY, dtype=np.int64)
        self.types = np.zeros((n_particles, INITIAL_CAPACITY), dtype=np.int16)
        self.start = 0       # slot of the oldest step held
        self.size = 0

    @property
    def capacity(self) -> int:
        return int(self.stamps.size)

    def _slots(self, first: int, stop: int) -> np.ndarray:
        """Ring slots of the chronological positions first..stop-1 (0 = oldest)."""
        return (self.start + np.arange(first, stop)) % self.capacity

    def resample(self, ancestors: np.ndarray) -> None:
        self.types = self.types[ancestors]

    def append(self, effective_ns: int, road_type: np.ndarray) -> None:
        """Record the road type (N,) each particle holds from ``effective_ns`` on.

        A stamp before the newest one held (a new timeline) empties the history first: spans are
        only looked up within one timeline.
        """
        effective_ns = int(effective_ns)
        if self.size and effective_ns < self.stamps[(self.start + self.size - 1) % self.capacity]:
            self.size = 0
        if self.size == self.capacity:
            second_oldest = self.stamps[(self.start + 1) % self.capacity]
            if second_oldest > effective_ns - self.horizon_ns:   # the oldest still covers the horizon
                order = self._slots(0, self.size)
                self.stamps = np.concatenate([self.stamps[order], np.zeros_like(self.stamps)])
                self.types = np.concatenate([self.types[:, order], np.zeros_like(self.types)], axis=1)
                self.start = 0
            else:                                                # overwrite the oldest
                self.start = (self.start + 1) % self.capacity
                self.size -= 1
        slot = (self.start + self.size) % self.capacity
        self.stamps[slot] = effective_ns
        self.types[:, slot] = road_type
        self.size += 1

    def mark_unknown(self, particles: np.ndarray, from_ns: np.ndarray) -> None:
        """Record road type 0 for the ``particles`` (indices) over the steps held from their
        ``from_ns`` (effective stamps, one per particle) on: the road they were on turned out to
        be unknown from there, so no mu excited there may go to the type they held before."""
        if self.size == 0 or particles.size == 0:
            return
        order = self._slots(0, self.size)
        later = self.stamps[order][None, :] >= np.asarray(from_ns, dtype=np.int64)[:, None]
        block = self.types[np.ix_(particles, order)]
        self.types[np.ix_(particles, order)] = np.where(later, 0, block)

    def _span_steps(self, start_ns: int, end_ns: int):
        """(effective stamps in time order, first, last): the steps covering [start_ns, end_ns]
        are first..last of them; None as :meth:`span_types`."""
        if self.size == 0:
            return None
        chronological = self.stamps[self._slots(0, self.size)]
        if start_ns < chronological[-1] - self.horizon_ns:
            return None
        first = int(np.searchsorted(chronological, start_ns, side='right')) - 1
        if first < 0:
            return None
        last = max(first, int(np.searchsorted(chronological, end_ns, side='right')) - 1)
        return chronological, first, last

    def span_types(self, start_ns: int, end_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Smallest and largest road type (N,) each particle held over the steps covering
        [start_ns, end_ns] (a step covers the time from its effective stamp to the next one's).

        None when the span begins before the oldest step held or more than the horizon before the
        newest one (before the first step, after a re-initialisation, or too old).
        """
        steps = self._span_steps(start_ns, end_ns)
        if steps is None:
            return None
        _, first, last = steps
        covered = self.types[:, self._slots(first, last + 1)]
        return covered.min(axis=1), covered.max(axis=1)

    def span_shares(self, start_ns: int, end_ns: int, n_types: int) -> np.ndarray | None:
        """(N, n_types + 1): each particle's share of the time [start_ns, end_ns] spent on each
        road type (column 0: no type), from the steps covering it, each over the part of
        [its effective stamp, the next one's) inside the span; rows sum to 1. A span of zero
        length is its one step. None as :meth:`span_types`."""
        steps = self._span_steps(start_ns, end_ns)
        if steps is None:
            return None
        chronological, first, last = steps
        begins = np.maximum(chronological[first:last + 1], start_ns)
        ends = np.minimum(np.append(chronological[first + 1:last + 1], end_ns), end_ns)
        durations = np.maximum(ends - begins, 0)            # integer ns: equal times are exact ties
        if durations.sum() <= 0:
            durations = np.ones_like(durations)
        covered = self.types[:, self._slots(first, last + 1)]
        time_on = np.stack([(covered == j).astype(np.int64) @ durations for j in range(n_types + 1)], axis=1)
        return time_on / float(durations.sum())
