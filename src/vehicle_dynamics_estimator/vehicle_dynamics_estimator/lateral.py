"""Lateral branch of Fig. 3 (section 4.1.2): cornering stiffness C_alpha and mu_lat from a
steady-state single-track model.

Single-track (bicycle) model in steady state, normalised axle stiffnesses C_f = C_alpha and
C_r = ratio * C_alpha (F_y/F_z per rad), lateral forces from a_y with static loads
(F_y,f / F_z,f = a_y / g):
    delta - l r / v = K a_y,   K = (1 - 1/ratio) / (g C_alpha)       (understeer gradient)
    r_nominal = v delta / (l + K v^2)                                  (nominal yaw rate)
1/C_alpha is estimated by a scalar Kalman filter on the first line. When the measured yaw rate
falls clearly short of the nominal one (the ESC-style comparison the paper names), the front axle
saturates and mu_lat ~ |a_y| / g; it is claimed once per saturated stretch, and the stretch so far
(its first and current sample) is the excitation span of that mu.
"""
from __future__ import annotations

import math

from .vehicle import VehicleParameters


class LateralEstimator:
    def __init__(self, vehicle: VehicleParameters, p: dict):
        self.vehicle = vehicle
        self.p = p
        self.ratio = p['rear_cornering_stiffness_ratio']
        self.w = 1.0 / p['nominal_cornering_stiffness']      # compliance 1/C_alpha
        self.P = (0.5 * self.w) ** 2
        self.q = (0.02 * self.w) ** 2                        # per second
        self.R = 0.003 ** 2                                  # [rad^2] steering/yaw noise in delta - l r / v
        self.mu = math.nan
        self.mu_variance = math.nan
        self._saturated: list[float] = []
        self._saturated_since = None                          # stamp [ns] of the stretch's first sample
        self._claimed = False
        self.peak = 0.0
        self.peak_time = -math.inf

    @property
    def stiffness(self) -> float:
        return 1.0 / self.w

    @property
    def stiffness_variance(self) -> float:
        return self.P / self.w ** 4

    @property
    def saturating(self) -> bool:
        """The yaw rate falls short of nominal: the front axle is saturating (a stretch is on)."""
        return self._saturated_since is not None

    def nominal_yaw_rate(self, speed: float, steer: float) -> float:
        g = self.vehicle.gravity
        K = (1.0 - 1.0 / self.ratio) * self.w / g
        return speed * steer / (self.vehicle.wheelbase + K * speed * speed)

    def step(self, stamp_ns: int, dt: float, speed: float, steer: float, yaw_rate: float,
             lateral_acceleration: float) -> dict | None:
        """One cornering sample (header stamp in ns); returns the SOURCE_LATERAL fields it has, or None."""
        p, v = self.p, self.vehicle
        t = stamp_ns * 1e-9
        ay = lateral_acceleration
        if not math.isfinite(ay) or abs(ay) < p['lateral_min_acceleration']:
            self._end_stretch()
            return None
        g = v.gravity
        force = ay / g
        nominal = self.nominal_yaw_rate(speed, steer)
        error = yaw_rate - nominal
        saturated = abs(nominal) > 1e-3 and abs(yaw_rate) < (1 - p['yaw_rate_error_saturation']) * abs(nominal)
        if abs(ay) < p['lateral_linear_acceleration'] and not saturated:
            # measurement y = delta - l r / v = phi * w, phi = (a_y/g)(1 - 1/ratio)
            self.P += self.q * dt
            phi = force * (1.0 - 1.0 / self.ratio)
            y = steer - v.wheelbase * yaw_rate / speed
            s = phi * phi * self.P + self.R
            k = self.P * phi / s
            self.w = min(max(self.w + k * (y - phi * self.w), 1.0 / 200.0), 1.0)
            self.P *= 1 - k * phi
        if abs(force) >= self.peak or t - self.peak_time > p['lower_bound_window']:
            self.peak, self.peak_time = abs(force), t
        mu_valid = False
        if saturated:
            if self._saturated_since is None:
                self._saturated_since = stamp_ns
            self._saturated.append(abs(force))
            n = len(self._saturated)
            if not self._claimed and (stamp_ns - self._saturated_since) * 1e-9 >= p['lateral_saturation_time'] and n >= 5:
                mean = sum(self._saturated) / n
                var = sum((f - mean) ** 2 for f in self._saturated) / (n - 1)
                self.mu = mean
                self.mu_variance = var / n + p['lateral_mu_model_std'] ** 2
                self._claimed = mu_valid = True
        else:
            self._end_stretch()
        return {
            'slip': force * self.w,                       # front slip angle alpha_f = (F_y/F_z) / C_alpha
            'normalized_force': force,
            'slip_stiffness': self.stiffness,
            'slip_stiffness_variance': self.stiffness_variance,
            'mu_valid': mu_valid,
            'mu': self.mu,
            'mu_variance': self.mu_variance,
            'excitation_start_ns': self._saturated_since if mu_valid else 0,
            'excitation_end_ns': stamp_ns if mu_valid else 0,
            'mu_lower_bound': self.peak,
            'longitudinal_force': v.mass * ay * v.cg_to_rear_axle / v.wheelbase,  # front-axle F_y
            'yaw_rate_nominal': nominal,
            'yaw_rate_error': error,
        }

    def _end_stretch(self) -> None:
        self._saturated = []
        self._saturated_since = None
        self._claimed = False
