"""Input validation of one ChassisSignals sample: NaN, stamps going backwards, wheel-speed spikes.

A rejected sample gets a reason (a diagnostics counter name); nothing is estimated from it.
"""
from __future__ import annotations

import math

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
        """Return (rejection reason or None, wheel speeds as a 4-tuple of floats)."""
        try:
            stamp = int(sample['stamp_ns'])
            wheels = tuple(float(w) for w in sample['wheel_speed'])
            torque = float(sample['driveshaft_torque'])
            steer = float(sample['steering_angle'])
            yaw = float(sample['yaw_rate'])
            float(sample['longitudinal_acceleration'])
            float(sample['lateral_acceleration'])
        except (KeyError, TypeError, ValueError):
            return 'malformed', ()
        if len(wheels) != 4:
            return 'malformed', ()
        if self.last_stamp_ns is not None and stamp <= self.last_stamp_ns:
            return 'stamp_not_increasing', wheels
        self.last_stamp_ns = stamp
        if not all(math.isfinite(w) for w in wheels):
            return 'nan_wheel_speed', wheels
        if not math.isfinite(torque):
            return 'nan_torque', wheels
        if not (math.isfinite(steer) and math.isfinite(yaw)):
            return 'nan_steering_or_yaw', wheels
        if self.last_wheels is not None:
            dt = (stamp - self.last_accepted_ns) * 1e-9
            limit = self.max_wheel_acceleration * dt
            if any(abs(w - w0) > limit for w, w0 in zip(wheels, self.last_wheels)):
                self.consecutive_spikes += 1
                if self.consecutive_spikes < self.spike_reset_samples:
                    return 'wheel_speed_spike', wheels
        self.consecutive_spikes = 0
        self.last_wheels = wheels
        self.last_accepted_ns = stamp
        return None, wheels
