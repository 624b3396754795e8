"""What stands in front of the filter wherever measurements arrive (node, classify, offline).

A measurement is classified only if its stamp is after the previous accepted one and its values
pass the filter's checks; otherwise it is rejected by reason, counted, and the filter state is
left alone. One place, so the live node and the bag tools accept exactly the same measurements.

It also watches what the filter makes of them (:class:`ClutterWatch`): a road or a sensor unlike
the trained model shows as measurements the filter can only explain as clutter, far more often
than the clutter probability says.
"""
from __future__ import annotations

import math
from collections import deque

from .rbmcda import FilterError

REASONS = ('stamp_backwards', 'invalid_values', 'filter_error')


CLUTTER_WINDOW = 200        # measurements (10 s at 20 Hz)
CLUTTER_SIGMAS = 6.0
CLUTTER_FLOOR = 0.15


class ClutterWatch:
    """Share of the last ``window`` measurements that the best particle explains as clutter.

    With the trained model right, that share is Binomial(window, p_c) / window plus a few
    misassociations; the alarm is raised above p_c + ``sigmas`` binomial standard deviations,
    and never below ``floor`` (15 %: a sensor that merely produces more clutter than trained, say
    5 % against 2 %, classifies well and is no alarm). Measured: at most 0.055 on the paper
    drive (p_c 0.02), 0.07 on a five-surface drive with a matching model (p_c 0.04), under 0.15
    with 5 % clutter against a 2 % model; 0.84 on the five-surface drive classified with the
    four-type bundled model (a fifth surface and other regions).
    """

    def __init__(self, clutter_probability: float, window: int = CLUTTER_WINDOW,
                 sigmas: float = CLUTTER_SIGMAS, floor: float = CLUTTER_FLOOR):
        p = min(max(float(clutter_probability), 0.0), 1.0)
        self.recent: deque = deque(maxlen=window)
        self.clutter = 0
        self.threshold = max(floor, p + sigmas * math.sqrt(p * (1.0 - p) / window))
        self.alarm_steps = 0

    def add(self, road_type: int) -> None:
        if len(self.recent) == self.recent.maxlen:
            self.clutter -= self.recent[0]
        is_clutter = int(road_type == 0)
        self.recent.append(is_clutter)
        self.clutter += is_clutter
        self.alarm_steps += int(self.alarm)

    @property
    def fraction(self) -> float:
        return self.clutter / len(self.recent) if self.recent else 0.0

    @property
    def alarm(self) -> bool:
        """True once the window is full and its clutter share is above the threshold."""
        return len(self.recent) == self.recent.maxlen and self.fraction > self.threshold


class Intake:
    """Stamp order and value checks around :meth:`RBMCDAFilter.step`, and the clutter watch."""

    def __init__(self, filt):
        self.filter = filt
        self.last_stamp: int | None = None
        self.rejected = {reason: 0 for reason in REASONS}
        self.clutter = ClutterWatch(filt.model.clutter_probability)

    def step(self, stamp_ns: int, values):
        """(StepResult, None, '') when classified, else (None, reason, detail) with the count raised."""
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            return self._reject('stamp_backwards', f'stamp {stamp_ns} ns not after {self.last_stamp} ns')
        try:
            values = self.filter.check_measurement(values)
        except (TypeError, ValueError) as exc:
            return self._reject('invalid_values', str(exc))
        try:
            result = self.filter.step(values)
        except FilterError as exc:       # a numerical failure: the filter is as it was before
            return self._reject('filter_error', str(exc))
        except Exception as exc:  # noqa: BLE001 - numerical trouble must not stop a node or a tool
            return self._reject('filter_error', repr(exc))
        self.last_stamp = int(stamp_ns)
        self.clutter.add(result.best_particle_type)
        return result, None, ''

    def _reject(self, reason: str, detail: str):
        self.rejected[reason] += 1
        return None, reason, detail
