"""What stands in front of the filter wherever measurements arrive (node, classify, offline).

A measurement is classified only if its stamp is after the previous accepted one and its values
pass the filter's checks; otherwise it is rejected by reason, counted, and the filter state is
left alone. One place, so the live node and the bag tools accept exactly the same measurements.
"""
from __future__ import annotations

import numpy as np

REASONS = ('stamp_backwards', 'invalid_values', 'filter_error')


class Intake:
    """Stamp order and value checks around :meth:`RBMCDAFilter.step`."""

    def __init__(self, filt):
        self.filter = filt
        self.last_stamp: int | None = None
        self.rejected = {reason: 0 for reason in REASONS}

    def step(self, stamp_ns: int, values):
        """(StepResult, None, '') when classified, else (None, reason, detail) with the count raised."""
        if self.last_stamp is not None and stamp_ns <= self.last_stamp:
            return self._reject('stamp_backwards', f'stamp {stamp_ns} ns not after {self.last_stamp} ns')
        try:
            result = self.filter.step(np.asarray(values, dtype=float))
        except ValueError as exc:
            return self._reject('invalid_values', str(exc))
        except Exception as exc:  # noqa: BLE001 - numerical trouble must not stop a node or a tool
            return self._reject('filter_error', repr(exc))
        self.last_stamp = int(stamp_ns)
        return result, None, ''

    def _reject(self, reason: str, detail: str):
        self.rejected[reason] += 1
        return None, reason, detail
