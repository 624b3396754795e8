"""Do a sample's CAN signals agree with each other? The checks a bound or a fit sample must pass.

A corrupted frame or a failed sensor on the CAN bus is a value that is plausible alone (a torque
within the engine's range, a wheel speed of 0) but contradicts the other signals of the same
instant. Two physical relations are checked, each against its own noise:

- **Wheels agree** (:meth:`SampleConsistency.wheels`): on each axle, the left and right wheels turn
  at speeds whose difference is explained by the yaw rate (the inner wheel runs a shorter arc,
  ``track_width |r_yaw| / r_w``), the wheels' noise and a relative tolerance for slip differences
  and tyre wear, ``consistency_wheel_relative`` of the axle's mean speed. A sensor stuck at 0
  or at a frozen value fails it at once (a front-wheel sensor stuck at 0 halves the front speed
  and turns every slip into -0.5).
- **Torque agrees with the motion** (:meth:`SampleConsistency.torque`): in traction on a straight
  road or in a curve under engine torque, the driveshaft force T / r is what accelerates the
  car, T / r = M a_x + F_0 + D v^2 (effective_mass.py's model, with its current estimates), so
  the residual in utilisation units, (T / r - M a_x - F_0 - D v^2) / F_z, stays within
  ``consistency_force_tolerance`` plus ``consistency_sigmas`` standard deviations of the torque
  and acceleration noises. A torque spike, a torque offset or an acceleration that does not
  follow the torque fails it. Wheel spin, where the torque also accelerates the wheels, is a
  driving condition of its own and is not checked.

A fit window whose residuals are small sample by sample but consistently of one sign (a torque
offset of tens of N m, an accelerometer offset) fails :meth:`SampleConsistency.window_agrees`: that
fit is refused (``fits_rejected_signals_disagree``), and an episode's bound is lowered by the mean
positive residual of its sustained stretch (lower_bound.py), the reading that the motion supports.

A sample that fails either check is published as invalid input with its reason counted
(``rejected_wheel_disagreement``, ``rejected_torque_acceleration``); nothing is estimated from it,
and the excitation episode's sustained utilisation (lower_bound.py) restarts after it.
"""
from __future__ import annotations

import math

import numpy as np

CONSISTENCY_REASONS = ('wheel_disagreement', 'torque_acceleration')   # rejected_<reason> counters


class SampleConsistency:
    """The two checks, with the estimator's parameters and the vehicle's nominal wheel radius."""

    def __init__(self, p: dict, wheel_radius: float):
        self.track_over_radius = p['consistency_track_width'] / wheel_radius
        self.wheel_relative = p['consistency_wheel_relative']
        self.force_tolerance = p['consistency_force_tolerance']
        self.sigmas = p['consistency_sigmas']
        self.min_speed = p['standstill_speed'] / wheel_radius     # [rad/s]: below it nothing is checked
        self.noise_sigmas = self.sigmas * math.sqrt(2.0)          # of a difference of two wheels' noise
        self.bias_tolerance = p['consistency_bias_tolerance']
        self.last_residual = 0.0            # the last torque residual checked [utilisation]
        self.last_noise = 0.0               # its standard deviation from the signals' white noise
        self.last_systematic = 0.0          # ... and from the effective mass's uncertainty (does not average out)

    def wheels(self, wheels, yaw_rate: float, wheel_noise: float) -> bool:
        """True when each axle's wheels agree (module doc); at crawling speed always."""
        fl, fr, rl, rr = wheels
        allowance = self.track_over_radius * abs(yaw_rate) + self.noise_sigmas * wheel_noise
        min_speed, relative = self.min_speed, self.wheel_relative
        # per axle (unrolled: this runs per 100 Hz sample)
        mean = 0.5 * (abs(fl) + abs(fr))
        if not mean < min_speed and abs(fl - fr) > allowance + relative * mean:
            return False
        mean = 0.5 * (abs(rl) + abs(rr))
        return mean < min_speed or not abs(rl - rr) > allowance + relative * mean

    def torque(self, force: float, inertial_force: float, front_load: float, force_std: float,
               systematic_std: float = 0.0) -> bool:
        """True when the driveshaft force ``force`` = T / r [N] agrees with ``inertial_force`` =
        M a_x + F_0 + D v^2 [N] on an axle load ``front_load`` [N]; ``force_std``: the standard
        deviation of their difference from the signals' white noise [N], ``systematic_std`` from
        the effective mass's uncertainty (std(M) |a_x|) [N]."""
        if not (front_load > 0.0 and math.isfinite(inertial_force)):
            self.last_residual, self.last_noise, self.last_systematic = 0.0, 0.0, 0.0
            return True
        residual = (force - inertial_force) / front_load
        self.last_residual = residual
        self.last_noise = force_std / front_load
        self.last_systematic = systematic_std / front_load
        allowance = math.hypot(self.last_noise, self.last_systematic)
        return abs(residual) <= self.force_tolerance + self.sigmas * allowance

    def window_agrees(self, residuals, noises, systematic) -> bool:
        """A fit window's torque agrees with the motion on average: a torque or acceleration offset
        too small for one sample to show (tens of N m) is plain in the mean of a window's
        residuals. True when |mean| <= ``consistency_bias_tolerance`` + 3 standard errors of the
        white noise (a tenth of the samples taken as independent: the acceleration is filtered)
        + 2 x the mean systematic std; arrays of the checked samples (NaN entries skipped)."""
        keep = np.isfinite(residuals)
        n = int(np.count_nonzero(keep))
        if n < 10:
            return True
        mean = float(np.mean(residuals[keep]))
        standard_error = math.sqrt(float(np.mean(noises[keep] ** 2)) / max(n / 10.0, 1.0))
        return abs(mean) <= self.bias_tolerance + 3.0 * standard_error + 2.0 * float(np.mean(systematic[keep]))
