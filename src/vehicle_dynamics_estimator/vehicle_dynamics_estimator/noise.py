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
"""
from __future__ import annotations

import math

import numpy as np

MAD_TO_STD = 1.482602218505602        # sigma of a Gaussian over its median absolute deviation
SECOND_DIFFERENCE_STD = math.sqrt(6.0)


class _Channel:
    """Normalised second differences of one signal in a ring buffer, and their robust scale.

    Plain floats per sample (the 3-sample second difference of each element): numpy only in
    :meth:`refresh`, once per second, where it takes the median of the whole window.
    """

    def __init__(self, size: int, width: int = 1):
        self.values = np.zeros((size, width))
        self.count = 0
        self.older = None             # the last two (values, noise std) samples, oldest first
        self.newer = None
        self.scale = 1.0

    def add(self, value: tuple, std: float, steady: bool) -> None:
        """One evenly spaced sample ``value`` (a tuple of ``width`` floats) with its configured
        noise ``std``."""
        if not steady:
            self.older = self.newer = None
            return
        first, self.older, self.newer = self.older, self.newer, (value, std)
        if first is None:
            return
        (a, sa), (b, sb) = first, self.older
        # the configured std of the second difference (the same for every element)
        model = math.sqrt(sa * sa + 4.0 * sb * sb + std * std)
        if not model > 0:              # a noise model of zero: nothing to compare with
            return
        ratio = [(x - 2.0 * y + z) / model for x, y, z in zip(a, b, value)]
        for r in ratio:
            if not math.isfinite(r):
                return
        self.values[self.count % len(self.values)] = ratio
        self.count += 1

    def reset(self) -> None:
        self.older = self.newer = None

    def refresh(self, minimum: int) -> None:
        if self.count >= minimum:
            filled = self.values[: min(self.count, len(self.values))]
            self.scale = max(1.0, MAD_TO_STD * float(np.median(np.abs(filled))))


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
        self.wheels = _Channel(size, 4)
        self.torque = _Channel(size)
        self.acceleration = _Channel(size)
        self.samples = 0
        self.last_dt = math.nan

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
            acceleration: float, acceleration_std: float) -> None:
        """One chassis sample. ``steady``: the car's state lets the signals move only slowly."""
        if not self.enabled:
            return
        even = (dt > 0 and self.last_dt == self.last_dt and abs(dt - self.last_dt) <= 0.2 * self.last_dt)
        self.last_dt = dt if dt > 0 else math.nan
        ok = steady and even
        self.wheels.add(wheels, wheel_std, ok)
        self.torque.add((torque,), torque_std, ok)
        self.acceleration.add((acceleration,), acceleration_std, ok and math.isfinite(acceleration))
        self.samples += 1
        if self.samples % self.every == 0:
            for channel in (self.wheels, self.torque, self.acceleration):
                channel.refresh(self.minimum)

    def reset(self) -> None:
        """A gap in the stream: second differences must not span it."""
        self.last_dt = math.nan
        for channel in (self.wheels, self.torque, self.acceleration):
            channel.reset()
