"""Recorded CAN frames -> ChassisSignals samples on a fixed grid of the log's own clock.

What ``can_bridge``'s timer does live, done over a log: one sample every ``1 / rate`` seconds
from the latest values (can_decoder), stamped with the sampling instant. The grid starts half a
period after the first frame, so each sample holds what arrived in the period before it; a silent
stretch (every signal stale) yields nothing and the grid resumes, in phase, at the next frame.
"""
from __future__ import annotations

from typing import Iterable, Iterator

from .can_decoder import ChassisDecoder


def sample_frames(frames: Iterable[tuple], decoder: ChassisDecoder, rate_hz: float) -> Iterator[dict]:
    """``frames``: (t_ns, arbitration_id, data, is_extended, is_error, is_remote) in time order."""
    period = int(round(1e9 / rate_hz))
    next_ns = None
    feed, sample = decoder.feed, decoder.sample
    for t_ns, arbitration_id, data, is_extended, is_error, is_remote in frames:
        if next_ns is None:
            next_ns = (t_ns // period + 1) * period
        while t_ns > next_ns:
            fields = sample(next_ns)
            if fields is not None:
                yield fields
                next_ns += period
            else:                    # silent: the samples up to this frame would all be empty
                next_ns += max(1, (t_ns - next_ns) // period) * period
        feed(arbitration_id, data, t_ns, is_extended, is_error, is_remote)
    if next_ns is not None:
        fields = sample(next_ns)
        if fields is not None:
            yield fields
