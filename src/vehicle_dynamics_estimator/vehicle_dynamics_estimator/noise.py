"""Online measurement of the CAN signals' noise, so a noisier car than configured is not mistaken
for a tyre that does not follow the brush model.

The fit's identifiability checks compare residuals with the noise model (wheel-speed, torque
and acceleration noise parameters). A car whose signals are noisier than those parameters gives
residuals wider than the model everywhere, every fit is refused as a misfit, and no μ is ever
claimed. The noise of a signal sampled at a steady rate is visible without any model of the car:
the second difference x[k+1] - 2 x[k] + x[k-1] of white noise of standard deviation σ has
variance 6 σ², while the real motion contributes ẍ·dt² (a wheel accelerating at 3 m/s² with
5 m/s³ of jerk: ~2e-3 rad/s at 100 Hz, against noise of some 0.05 rad/s). A robust scale
(1.4826 × median |·|) over a sliding window ignores the few transients that do move the signal
(launches, gear shifts) and gives the measured σ.

What it is used for: each configured noise parameter is a floor. The estimator multiplies it by
``max(1, measured / configured)``, so a quiet car keeps the configured, conservative model and a
noisy one gets its own; μ is never claimed with more confidence than the configuration allows.
Only steady driving feeds the measurement (free rolling, traction below the wheel-spin and
transient states; the caller decides), on samples evenly spaced within 20 %.

Cost: per sample (100 Hz) only the raw signals are kept, in a list; once per second the second
differences of that second's steady stretches are taken in numpy, element by element the same
float operations as one at a time, and the window's median is taken (not again while no new
difference came in: the same window has the same median).
"""
from __future__ import annotations

import math

import numpy as np

MAD_TO_STD = 1.482602218505602        # sigma of a Gaussian over its median absolute deviation
SECOND_DIFFERENCE_STD = math.sqrt(6.0)


class _Window:
    """The normalised second differences of one signal (``width`` values a sample) over the last
    ``size`` samples that had one, in a ring buffer, and their robust scale ``scale`` (>= 1)."""

    def __init__(self, size: int, width: int):
        self.size = size
        self.width = width
        self.values = np.zeros(size * width)
        self.count = 0                      # samples with a second difference so far
        self.scale = 1.0
        self.scaled_count = 0               # count when scale was last taken (same count: same window)

    def append(self, differences: np.ndarray) -> None:
        """The differences of whole samples, in time order and C order ((m, width) or (m,) for
        width 1); the oldest values are overwritten."""
        data = differences.ravel()
        if not data.size:
            return
        ring = self.values.size
        self.count += data.size // self.width
        if data.size > ring:                # more than a window at once: its last window
            data = data[-ring:]
        start = (self.count * self.width - data.size) % ring
        head = min(data.size, ring - start)
        self.values[start:start + head] = data[:head]
        self.values[:data.size - head] = data[head:]

    def refresh(self, minimum: int) -> None:
        if self.count >= minimum and self.count != self.scaled_count:
            filled = np.abs(self.values[: min(self.count, self.size) * self.width])
            self.scale = max(1.0, MAD_TO_STD * _median(filled))
            self.scaled_count = self.count


def _median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a 1-D array, partitioning ``values`` in place (faster than
    np.median's two-element partition: one partition and the maximum of the lower half)."""
    half = values.size // 2
    values.partition(half)
    upper = float(values[half])
    if values.size % 2:
        return upper
    return (float(values[:half].max()) + upper) / 2


# a sample as NoiseMonitor keeps it: whether it may enter (steady, evenly spaced: 1.0 or 0.0), the
# four wheel speeds and their std, torque and its std, acceleration and its std
_ROW = 10
_VALUES = [1, 2, 3, 4, 6, 8]          # the signals: 4 wheels, torque, acceleration ...
_STDS = [5, 5, 5, 5, 7, 9]            # ... and the configured std of each
_ACCELERATION = 8


class NoiseMonitor:
    """Measured/configured noise ratios (each >= 1) of the wheel speeds, the driveshaft torque
    and the acceleration signal.

    Sizes are sample counts at the nominal ``rate_hz`` (100 Hz CAN): ``window`` seconds of
    samples are kept (at least the minimum), the ratios are recomputed every ``rate_hz``
    samples, after ``minimum_seconds`` worth of steady samples (until then they are 1). On a
    50 Hz car the window spans twice the seconds. ``window = 0`` switches the monitor off.
    """

    def __init__(self, window: float, rate_hz: float = 100.0, minimum_seconds: float = 5.0):
        self.enabled = window > 0
        self.every = max(1, int(round(rate_hz)))
        self.minimum = max(1, int(round(minimum_seconds * rate_hz)))
        size = max(self.minimum, int(round(window * rate_hz)))
        self.wheels = _Window(size, 4)
        self.torque = _Window(size, 1)
        self.acceleration = _Window(size, 1)
        self.samples = 0
        self.last_dt = math.nan
        # the samples since the last recomputation, _ROW floats each, and before them the last two
        # of the previous second (a second difference spans three samples)
        self._rows: list[float] = []
        self._carried: list[float] = []

    @property
    def wheel_scale(self) -> float:
        return self.wheels.scale

    @property
    def torque_scale(self) -> float:
        return self.torque.scale

    @property
    def acceleration_scale(self) -> float:
        return self.acceleration.scale

    def add(self, dt: float, steady: bool, wheels, wheel_std: float, torque: float, torque_std: float,
            acceleration: float, acceleration_std: float) -> bool:
        """One chassis sample. ``steady``: the car's state lets the signals move only slowly.
        True when the ratios were recomputed (they may have changed)."""
        if not self.enabled:
            return False
        last_dt = self.last_dt
        even = (dt > 0 and last_dt == last_dt and abs(dt - last_dt) <= 0.2 * last_dt)
        self.last_dt = dt if dt > 0 else math.nan
        w0, w1, w2, w3 = wheels
        self._rows += (1.0 if steady and even else 0.0, w0, w1, w2, w3, wheel_std, torque, torque_std,
                       acceleration, acceleration_std)
        self.samples += 1
        if self.samples % self.every:
            return False
        self._refresh()
        return True

    def reset(self) -> None:
        """A gap in the stream: second differences must not span it (the next sample is not
        evenly spaced, which ends every steady stretch)."""
        self.last_dt = math.nan

    def _refresh(self) -> None:
        rows = self._carried + self._rows
        self._carried, self._rows = rows[-2 * _ROW:], []
        if len(rows) >= 3 * _ROW:
            self._add_differences(np.array(rows, dtype=float).reshape(-1, _ROW).T)
        for window in (self.wheels, self.torque, self.acceleration):
            window.refresh(self.minimum)

    def _add_differences(self, data: np.ndarray) -> None:
        """The second difference at each sample k >= 2 of ``data`` (a row per column of _ROW,
        a column per sample) that may enter with the two before it (and for the acceleration
        has a finite one), normalised by its configured std; a sample with a std of zero (nothing
        to compare with) or a non-finite difference gives none (for the wheels: all four or none)."""
        values, stds = data[_VALUES], data[_STDS]
        sa, sb, sc = stds[:, :-2], stds[:, 1:-1], stds[:, 2:]
        with np.errstate(divide='ignore', invalid='ignore'):
            model = np.sqrt(sa * sa + 4.0 * sb * sb + sc * sc)
            ratio = (values[:, :-2] - 2.0 * values[:, 1:-1] + values[:, 2:]) / model
        usable = (model > 0) & np.isfinite(ratio)
        steady = data[0] > 0.0
        with_acceleration = steady & np.isfinite(data[_ACCELERATION])
        stretch = steady[2:] & steady[1:-1] & steady[:-2]
        wheels = stretch & usable[:4].all(axis=0)
        self.wheels.append(ratio[:4, wheels].T)
        self.torque.append(ratio[4, stretch & usable[4]])
        self.acceleration.append(ratio[5, with_acceleration[2:] & with_acceleration[1:-1] & with_acceleration[:-2]
                                       & usable[5]])
