"""Work done in slices: a computation written as a generator that yields after each unit of work
(one evaluation of a cost, say) and returns its result.

The brush fit is such a computation (:func:`.brush_fit.fit_brush_steps`): run at once it holds
the loop of a live graph for 5-70 ms, in which no road measurement is answered; advanced a unit
at a time (:class:`SlicedTask`) in the loop's idle time, it holds the loop for one unit at most.
Its result is used at a data time fixed when it began (:mod:`.pending_fit`), so how many units
were run ahead of then changes nothing.
"""
from __future__ import annotations

import math
from typing import Any, Generator

Steps = Generator[None, None, Any]


def run_to_end(steps: Steps) -> Any:
    """Every unit of ``steps`` now; its result."""
    task = SlicedTask(steps)
    task.advance(0)
    return task.result


class SlicedTask:
    """A computation advanced a given number of units at a time (:meth:`advance`)."""

    def __init__(self, steps: Steps):
        self._steps = steps
        self.done = False
        self.result: Any = None
        self.units = 0               # units run so far (the generator's yields, and its last part)

    def advance(self, units: int) -> bool:
        """Run at most ``units`` units (0: all that remain); True once the computation has ended."""
        budget = units if units > 0 else math.inf
        while not self.done and budget > 0:
            try:
                next(self._steps)
            except StopIteration as ended:
                self.done, self.result = True, ended.value
            self.units += 1
            budget -= 1
        return self.done
