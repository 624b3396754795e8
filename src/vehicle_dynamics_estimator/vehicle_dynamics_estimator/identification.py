"""Parameter identification of Fig. 3: ground speed, acceleration, axle load (eq. 3), force (eq. 2),
rolling radii and the front-axle slip (eq. 1).

Plain floats on purpose: this runs once per 100 Hz sample, where numpy's per-call overhead would
cost more than the arithmetic.
"""
from __future__ import annotations

import math

from .vehicle import VehicleParameters


def front_axle_load(vehicle: VehicleParameters, longitudinal_acceleration: float) -> float:
    """Eq. 3: F_z,f = m (g l_r - a_x h) / l, the front-axle vertical load under load transfer [N]."""
    v = vehicle
    return v.mass * (v.gravity * v.cg_to_rear_axle - longitudinal_acceleration * v.cg_height) / v.wheelbase


def rear_axle_load(vehicle: VehicleParameters, longitudinal_acceleration: float) -> float:
    """Rear-axle counterpart of eq. 3: F_z,r = m (g l_f + a_x h) / l [N]."""
    v = vehicle
    return v.mass * (v.gravity * v.cg_to_front_axle + longitudinal_acceleration * v.cg_height) / v.wheelbase


def dynamic_radius(vehicle: VehicleParameters, axle_load: float, static_axle_load: float) -> float:
    """Dynamic rolling radius of a wheel carrying half of ``axle_load``: it shrinks by the load
    sensitivity per N above the static wheel load (the paper's Fig. 4 'shift to the left')."""
    return vehicle.wheel_radius - vehicle.radius_load_sensitivity * 0.5 * (axle_load - static_axle_load)


def normalized_force(driveshaft_torque: float, front_radius: float, front_load: float) -> float:
    """Eq. 2: F_x,norm = M_ds / (r_f,w F_z,f), rolling resistance and wheel inertia neglected."""
    return driveshaft_torque / (front_radius * front_load)


def front_slip(front_wheel_speed_sum: float, rear_wheel_speed_sum: float,
               front_radius: float, rear_radius: float) -> float:
    """Eq. 1: kappa = (omega_FL + omega_FR) r_f / ((omega_RL + omega_RR) r_r) - 1.

    The rear (non-driven) wheels give the ground speed; r_f includes the identified front/rear
    rolling-radius ratio and both radii the load compensation. The caller guarantees the rear
    speed is well above zero (standstill is a driving condition, not a division).
    """
    return front_wheel_speed_sum * front_radius / (rear_wheel_speed_sum * rear_radius) - 1.0


class LoadTransfer:
    """Eq. 3 and the dynamic radii of one car, its constants taken once: per 100 Hz sample the
    same arithmetic as :func:`front_axle_load`, :func:`rear_axle_load` and :func:`dynamic_radius`
    (equal floats), without the vehicle's properties recomputed at every call."""

    def __init__(self, vehicle: VehicleParameters):
        v = vehicle
        self.mass = v.mass
        self.wheelbase = v.wheelbase
        self.cg_height = v.cg_height
        self.cg_to_rear_axle = v.cg_to_rear_axle
        self.front_moment = v.gravity * v.cg_to_rear_axle      # g l_r
        self.rear_moment = v.gravity * v.cg_to_front_axle      # g l_f
        self.wheel_radius = v.wheel_radius
        self.half_sensitivity = v.radius_load_sensitivity * 0.5
        self.static_front = v.static_front_axle_load
        self.static_rear = v.static_rear_axle_load

    def front_load(self, longitudinal_acceleration: float) -> float:
        return self.mass * (self.front_moment - longitudinal_acceleration * self.cg_height) / self.wheelbase

    def rear_radius(self, longitudinal_acceleration: float) -> float:
        """Dynamic radius of a rear wheel under the rear-axle load at this acceleration."""
        load = self.mass * (self.rear_moment + longitudinal_acceleration * self.cg_height) / self.wheelbase
        return self.wheel_radius - self.half_sensitivity * (load - self.static_rear)

    def front_radius(self, front_load: float) -> float:
        """Dynamic radius of a front wheel (rolling-radius ratio 1) under ``front_load``."""
        return self.wheel_radius - self.half_sensitivity * (front_load - self.static_front)


class SpeedAccelerationFilter:
    """Kalman filter on [v, a_x] with white jerk, fed by the rear-wheel ground speed.

    It differentiates and filters the rear wheel speeds into a longitudinal acceleration, as the
    paper does where the car has no acceleration signal. The covariance is symmetric and kept
    as its three distinct floats ``p00``, ``p01``, ``p11`` (``P`` shows it as a matrix).
    """

    def __init__(self, speed_noise: float, jerk_noise: float):
        self.R = speed_noise ** 2
        self.q = jerk_noise ** 2
        self._noise_dt = math.nan               # the step of the last process noise (CAN steps repeat)
        self._noise = (0.0, 0.0, 0.0)
        self.reset()

    @property
    def P(self) -> list[list[float]]:
        return [[self.p00, self.p01], [self.p01, self.p11]]

    def reset(self) -> None:
        self.v = math.nan
        self.a = 0.0
        self.p00 = self.p01 = self.p11 = 0.0

    def update(self, speed: float, dt: float) -> tuple[float, float]:
        if self.v != self.v:  # first sample: speed known, acceleration unknown
            self.v, self.a = speed, 0.0
            self.p00, self.p01, self.p11 = self.R, 0.0, 25.0
            return self.v, self.a
        p00, p01, p11 = self.p00, self.p01, self.p11
        # predict, constant-acceleration model with white jerk
        v = self.v + dt * self.a
        a = self.a
        if dt != self._noise_dt:
            # the white-jerk process noise over dt (q dt^3/3, q dt^2/2, q dt), kept for the next
            # step of the same length
            q = self.q
            self._noise_dt, self._noise = dt, (q * dt ** 3 / 3, q * dt ** 2 / 2, q * dt)
        q00, q01, q11 = self._noise
        p00, p01, p11 = (p00 + 2 * dt * p01 + dt * dt * p11 + q00,
                         p01 + dt * p11 + q01,
                         p11 + q11)
        # update with the measured speed
        s = p00 + self.R
        k0, k1 = p00 / s, p01 / s
        innovation = speed - v
        self.v, self.a = v + k0 * innovation, a + k1 * innovation
        kept = 1 - k0
        self.p00, self.p01, self.p11 = kept * p00, kept * p01, p11 - k1 * p01
        return self.v, self.a

    def update_acceleration(self, acceleration: float, variance: float) -> None:
        """Fuse an accelerometer reading: the speed then follows torque steps without lag."""
        p00, p01, p11 = self.p00, self.p01, self.p11
        s = p11 + variance
        k0, k1 = p01 / s, p11 / s
        innovation = acceleration - self.a
        self.v += k0 * innovation
        self.a += k1 * innovation
        self.p00, self.p01, self.p11 = p00 - k0 * p01, p01 - k0 * p11, p11 - k1 * p11


class RadiusRatioFilter:
    """Scalar Kalman filter of the front/rear dynamic rolling-radius ratio rho (random walk).

    In free rolling kappa = 0, so eq. 1 solved for the ratio gives one measurement per sample:
    rho = (omega_RL + omega_RR) r_r / ((omega_FL + omega_FR) r_f,0), with r_f,0 the load-compensated
    front radius for rho = 1. Its noise follows from the wheel-speed noise.
    """

    def __init__(self, initial: float, initial_std: float, drift: float, wheel_speed_noise: float):
        self.rho = initial
        self.P = initial_std ** 2
        self.q = drift ** 2
        self.wheel_speed_noise = wheel_speed_noise
        self.updates = 0

    def predict(self, dt: float) -> None:
        self.P += self.q * dt

    def update(self, front_sum: float, rear_sum: float, front_radius_unit: float, rear_radius: float) -> None:
        z = rear_sum * rear_radius / (front_sum * front_radius_unit)
        # var of a sum of two wheels is 2 sigma^2; relative errors of both sums add
        rel_var = 2 * self.wheel_speed_noise ** 2 * (1 / front_sum ** 2 + 1 / rear_sum ** 2)
        R = z * z * rel_var
        k = self.P / (self.P + R)
        self.rho += k * (z - self.rho)
        self.P *= 1 - k
        self.updates += 1
