"""CAN frames -> ChassisSignals samples on a fixed grid of the frames' own clock.

One sample at every whole multiple of ``1 / rate`` of the receive clock (each 10 ms tick at
100 Hz), from the latest values (can_decoder), stamped with that instant and holding every frame
received before it. ``import_can`` runs it over a log (the log's clock), ``can_bridge`` over the
live bus (the frames' receive timestamps): which frames a sample holds depends on their
timestamps only, not on when a thread woke up to look, so a loaded host neither repeats nor skips
a sample. A silent stretch (every signal stale) yields nothing and the grid resumes, in phase,
at the next frame.
"""
from __future__ import annotations

from typing import Iterable, Iterator

from .can_decoder import ChassisDecoder


class GridSampler:
    def __init__(self, decoder: ChassisDecoder, rate_hz: float):
        self.decoder = decoder
        self.period_ns = int(round(1e9 / rate_hz))
        self.next_ns: int | None = None

    def until(self, t_ns: int) -> list:
        """The samples due at grid instants before ``t_ns`` (nothing received after them yet)."""
        out = []
        next_ns, period = self.next_ns, self.period_ns
        if next_ns is None:
            return out
        sample = self.decoder.sample
        while t_ns > next_ns:
            fields = sample(next_ns)
            if fields is not None:
                out.append(fields)
                next_ns += period
            else:                    # silent: the samples up to t_ns would all be empty
                next_ns += max(1, (t_ns - next_ns) // period) * period
        self.next_ns = next_ns
        return out

    def frame(self, t_ns: int, arbitration_id: int, data, is_extended: bool = False,
              is_error: bool = False, is_remote: bool = False) -> list:
        """Feed one frame; returns the samples that fell due before it. A frame received before
        the instant of a sample already taken (it reached the bridge after the sample went out;
        a log out of order) is counted ``late_frames``; it counts from the next sample on."""
        if self.next_ns is None:
            self.next_ns = (t_ns // self.period_ns + 1) * self.period_ns
            out = []
        elif t_ns < self.next_ns - self.period_ns:
            self.decoder.counters['late_frames'] += 1
            out = []
        else:
            out = self.until(t_ns)
        self.decoder.feed(arbitration_id, data, t_ns, is_extended, is_error, is_remote)
        return out


def sample_frames(frames: Iterable[tuple], decoder: ChassisDecoder, rate_hz: float) -> Iterator[dict]:
    """``frames``: (t_ns, arbitration_id, data, is_extended, is_error, is_remote) in time order;
    after the last, one more sample (the grid instant following it)."""
    grid = GridSampler(decoder, rate_hz)
    for frame in frames:
        yield from grid.frame(*frame)
    if grid.next_ns is not None:
        yield from grid.until(grid.next_ns + 1)
