"""Input validation of one ChassisSignals sample: NaN, stamps going backwards, wheel-speed spikes.

A rejected sample gets a reason (a diagnostics counter name); nothing is estimated from it.
"""
from __future__ import annotations

import math

import numpy as np

REJECTION_REASONS = ('malformed', 'stamp_not_increasing', 'nan_wheel_speed', 'nan_torque',
                     'nan_steering_or_yaw', 'wheel_speed_spike')


class SignalValidator:
    """Checks a sample against the last accepted one.

    A wheel whose speed changes faster than ``max_wheel_acceleration`` since the last accepted
    sample is a spike. A real jump (e.g. a restarted sensor) would be rejected for ever, so after
    ``spike_reset_samples`` consecutive spike rejections the new level is accepted.
    """

    def __init__(self, max_wheel_acceleration: float, spike_reset_samples: int):
        self.max_wheel_acceleration = max_wheel_acceleration
        self.spike_reset_samples = spike_reset_samples
        self.last_stamp_ns: int | None = None
        self.last_wheels: tuple | None = None
        self.last_accepted_ns: int | None = None
        self.consecutive_spikes = 0

    def check(self, sample: dict) -> tuple[str | None, tuple]:
        """Return (rejection reason or None, signals): ``signals`` is the sample converted once for
        the estimator, ``(stamp_ns, wheels, driveshaft_torque, steering_angle, yaw_rate,
        longitudinal_acceleration, lateral_acceleration)`` with the wheel speeds a 4-tuple of
        floats; ``()`` for a malformed sample."""
        try:
            stamp = int(sample['stamp_ns'])
            values = sample['wheel_speed']
            # a float64 numpy array (what friction_io.cdr decodes) through tolist: the same floats
            # as float() of each element, without a numpy scalar per element
            if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.ndim == 1:
                wheels = tuple(values.tolist())
            else:
                wheels = tuple(map(float, values))
            torque = float(sample['driveshaft_torque'])
            steer = float(sample['steering_angle'])
            yaw = float(sample['yaw_rate'])
            acceleration = float(sample['longitudinal_acceleration'])
            lateral = float(sample['lateral_acceleration'])
        except (KeyError, TypeError, ValueError):
            return 'malformed', ()
        if len(wheels) != 4:
            return 'malformed', ()
        signals = (stamp, wheels, torque, steer, yaw, acceleration, lateral)
        if self.last_stamp_ns is not None and stamp <= self.last_stamp_ns:
            return 'stamp_not_increasing', signals
        self.last_stamp_ns = stamp
        isfinite = math.isfinite
        w0, w1, w2, w3 = wheels        # per sample at 100 Hz: unrolled, no generator per wheel
        if not (isfinite(w0) and isfinite(w1) and isfinite(w2) and isfinite(w3)):
            return 'nan_wheel_speed', signals
        if not isfinite(torque):
            return 'nan_torque', signals
        if not (isfinite(steer) and isfinite(yaw)):
            return 'nan_steering_or_yaw', signals
        if self.last_wheels is not None:
            dt = (stamp - self.last_accepted_ns) * 1e-9
            limit = self.max_wheel_acceleration * dt
            v0, v1, v2, v3 = self.last_wheels
            if abs(w0 - v0) > limit or abs(w1 - v1) > limit or abs(w2 - v2) > limit or abs(w3 - v3) > limit:
                self.consecutive_spikes += 1
                if self.consecutive_spikes < self.spike_reset_samples:
                    return 'wheel_speed_spike', signals
        self.consecutive_spikes = 0
        self.last_wheels = wheels
        self.last_accepted_ns = stamp
        return None, signals


_FLOAT64 = np.dtype(np.float64)
