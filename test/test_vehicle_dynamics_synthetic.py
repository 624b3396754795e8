"""Synthetic straight-line drives for the vehicle_dynamics_estimator tests (brush model, eq. 1-3).

Shared drives and fixtures only (no tests here); the test modules import them.

Not a simulator of the project: just enough physics, built from the same equations the
estimator inverts, to give known slip, force, mu and C.
"""
from __future__ import annotations

import numpy as np

from vehicle_dynamics_estimator.identification import dynamic_radius, front_axle_load, rear_axle_load
from vehicle_dynamics_estimator.vehicle import VehicleParameters


ROLLING_DRAG = 0.1     # [m/s^2] resistance / mass of the synthetic car


def slip_for_force(force, mu, stiffness):
    u = np.clip(np.abs(force) / mu, 0.0, 0.999)
    return np.sign(force) * 3.0 * mu * (1.0 - np.cbrt(1.0 - u)) / stiffness


def traction_drive(rng, mu=1.25, stiffness=25.0, utilisations=(0.6,), forces=None, ratio=1.0, v0=12.0,
                   cruise=3.0, ramp=1.0, hold=1.5, wheel_noise=0.03, torque_noise=5.0,
                   acc_noise=0.05, acceleration_signal=True, dt=0.01):
    """Free rolling, then for each target utilisation (or normalised force) a torque ramp, a hold
    and a release; rows are estimator samples plus true_* values."""
    vehicle = VehicleParameters()
    targets = []
    levels = [f / mu for f in forces] if forces is not None else utilisations
    for u in levels:
        targets += [(cruise, 0.0, 0.0), (ramp, 0.0, u), (hold, u, u), (0.3, u, 0.0)]
    targets.append((cruise, 0.0, 0.0))
    rows = []
    v = v0
    t = 0.0
    for duration, u0, u1 in targets:
        n = int(round(duration / dt))
        for i in range(n):
            u = u0 + (u1 - u0) * (i + 1) / n
            force = u * mu
            # m a = F_norm F_zf - F_res with F_zf from eq. 3, solved for a; F_res = 0.1 m (rolling drag,
            # in traction as when coasting: the estimator's effective mass reads m a = F_x - F_res)
            a = ((force * front_axle_load(vehicle, 0.0) - ROLLING_DRAG * vehicle.mass)
                 / (vehicle.mass + force * vehicle.mass * vehicle.cg_height / vehicle.wheelbase))
            load_f = front_axle_load(vehicle, a)
            r_f = ratio * dynamic_radius(vehicle, load_f, vehicle.static_front_axle_load)
            r_r = dynamic_radius(vehicle, rear_axle_load(vehicle, a), vehicle.static_rear_axle_load)
            kappa = float(slip_for_force(force, mu, stiffness))
            torque = force * load_f * r_f
            w_r = v / r_r
            w_f = v * (1 + kappa) / r_f
            wheels = np.array([w_f, w_f, w_r, w_r]) + rng.normal(0, wheel_noise, 4)
            rows.append(dict(stamp_ns=int(round(t * 1e9)) + 1_000_000_000, wheel_speed=wheels,
                             driveshaft_torque=torque + rng.normal(0, torque_noise), steering_angle=0.0,
                             yaw_rate=0.0,
                             longitudinal_acceleration=a + rng.normal(0, acc_noise) if acceleration_signal else float('nan'),
                             lateral_acceleration=0.0, brake_active=False,
                             true_kappa=kappa, true_force=force, true_speed=v))
            v += a * dt
            t += dt
    return rows


def run(estimator, rows):
    outs = []
    for row in rows:
        outs.extend(estimator.process(row))
    return outs
