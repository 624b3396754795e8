"""A brush fit whose result is due a fixed data time after its window closed.

Run at once, a fit (5-70 ms here) held the loop of the live graph: the road measurements that
came meanwhile waited for it. With ``fit_result_delay`` > 0 the estimator starts the fit when
the window closes (stamp ``start_ns``) and applies its result on the first chassis sample
stamped ``due_ns = start_ns + delay`` or later. In between, the node's loop computes it in slices
when it has nothing else to do (friction_io.waitset, idle work); whatever is left at ``due_ns`` is
computed then. So the result, and the sample that carries it, depend on the data only: the same
live, offline, on any executor, at any replay rate.

Nothing is lost in attribution: the valid mu names the span of the data behind it
(``excitation_start_ns``..``excitation_end_ns``), which the fusion attributes to the road
under the car then, whenever the mu arrives.

An exception raised in a slice is kept and raised again at ``due_ns``, where a fit run at once
would have raised it.

The due time is compared in integer nanoseconds: in float seconds a stamp of today's epoch
(1.7e9 s) carries only about 0.2 us, and ``t + delay`` would round past the sample stamped
exactly ``delay`` later about one time in four at 100 Hz.
"""
from __future__ import annotations

from .brush_fit import BrushFit
from .stepwise import SlicedTask, Steps


class PendingFit:
    def __init__(self, steps: Steps, start_ns: int, due_ns: int, excitation_ns: tuple[int, int],
                 mass_relative_variance: float):
        self._task = SlicedTask(steps)
        self._error: BaseException | None = None
        self.start_ns = int(start_ns)         # stamp of the sample that closed the window
        self.start_t = self.start_ns * 1e-9   # the same as the estimator's data time [s]
        self.due_ns = int(due_ns)             # its result is applied on a sample stamped this or later
        self.excitation_ns = excitation_ns    # span of the data behind the mu
        # the effective mass's relative variance when the window closed: the fit's forces used
        # that mass, so its uncertainty enters mu's variance as it was then
        self.mass_relative_variance = mass_relative_variance
        self.held_bounds: list = []           # episode bounds a valid mu of this fit would supersede
        self.left_when_due = False

    def due(self, stamp_ns: int) -> bool:
        """The result belongs on a sample stamped ``stamp_ns`` (or time went back past the start)."""
        return stamp_ns >= self.due_ns or stamp_ns < self.start_ns

    @property
    def computed(self) -> bool:
        return self._task.done or self._error is not None

    def advance(self, units: int) -> bool:
        """Compute at most ``units`` slices ahead of time; True while more remains."""
        if not self.computed:
            try:
                self._task.advance(units)
            except Exception as exc:  # noqa: BLE001 - raised again at due time (module doc)
                self._error = exc
        return not self.computed

    def finish(self) -> BrushFit:
        """Whatever is left of the fit, now; its result (or the exception a slice raised).
        ``left_when_due`` says whether anything was left (no idle time came for it)."""
        self.left_when_due = not self.computed
        self.advance(0)
        if self._error is not None:
            raise self._error
        return self._task.result
