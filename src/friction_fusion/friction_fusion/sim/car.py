"""The front-wheel-drive car: longitudinal and yaw dynamics, traction control, ABS, radii.

Per 10 ms step (quasi-static tyres, explicit Euler for speed and the two lags):

- driver demand -> driveshaft torque demand, limited by the engine (max torque, power P >= M v / r);
  driveline lag: first order, time constant ``driveline_time_constant``;
- braking force split ``brake_front_share`` front / rest rear (rear wheels then slip);
- axle loads from load transfer (paper eq. 3): F_zf = m g l_r / l - m a_x h / l, F_zr = m g - F_zf,
  with a_x = (F_xf + F_xr - F_resistance) / m solved together with the forces (fixed point);
- traction control caps the front force at ``traction_control_limit`` * mu * F_zf (the torque
  actually delivered is what the CAN bus reports); ABS caps each axle's braking force likewise;
- dynamic rolling radius of each wheel r = r0 (1 + mismatch on the front) - s (F_z,wheel - F_z,wheel static),
  s = ``radius_load_sensitivity``: unloading the front in traction makes its radius grow (Fig. 4 shift);
- m is the scenario's ``vehicle.mass`` (the simulated car, e.g. loaded; the estimator keeps its own
  configured mass); the CAN torque signal is ``car.torque_signal_gain`` x the delivered torque
  (applied with the CAN noise in :mod:`.drive`);
- the rear wheels carry no torque: without braking their slip is exactly 0;
- slip of each axle from its surface's tyre curve inverted (:func:`.tyre.slip_from_force`: brush
  or Magic Formula);
- with ``combined_slip`` (friction ellipse) a curve's lateral share f_y = |a_y| / g of each axle's
  friction leaves mu_x = sqrt(mu^2 - f_y^2) for longitudinal force: traction control, ABS and the
  longitudinal curve scale by mu_x / mu (a_y of the step before: the forces are decided first);
- yaw: the driver steers the road's curves through a linear single-track model with per-surface
  cornering stiffness (understeer gradient K), yaw rate lags its steady state and lateral
  acceleration saturates at ``lateral_limit`` * mu * g.
"""
from __future__ import annotations

import math

import numpy as np

from .driver import ACCELERATE, BRAKE, CRUISE, LAUNCH, LAUNCH_MAX_BRAKING, DriverSchedule
from .scenario import Scenario
from .tyre import MAGIC_FORMULA, longitudinal_share, slip_from_force

_BRAKE_THRESHOLD = 0.5   # [m/s^2] cruising decelerations below this are left to rolling resistance


def understeer_gradient(scenario: Scenario, cornering_stiffness):
    """K [s^2/m] of the single-track model: steady yaw rate = v delta / (l + K v^2)."""
    veh, car = scenario.vehicle, scenario.car
    c_front = np.asarray(cornering_stiffness) * veh.static_front_axle_load
    c_rear = np.asarray(cornering_stiffness) * car.rear_cornering_factor * veh.static_rear_axle_load
    return veh.mass / veh.wheelbase * (veh.cg_to_rear_axle / c_front - veh.cg_to_front_axle / c_rear)


def run_car(scenario: Scenario, schedule: DriverSchedule, surface_index: np.ndarray, dt: float) -> dict:
    """Integrate the car over the driver's schedule; returns noise-free truth arrays (n,) or (n, 4)."""
    veh, car = scenario.vehicle, scenario.car
    surfaces = scenario.surfaces
    mu_of = np.array([s.mu for s in surfaces])
    calpha_of = np.array([s.cornering_stiffness for s in surfaces])
    k_of = understeer_gradient(scenario, calpha_of)
    n = surface_index.shape[0]
    m, g, l, h = veh.mass, veh.gravity, veh.wheelbase, veh.cg_height
    static_front, static_rear = veh.static_front_axle_load, veh.static_rear_axle_load
    r0, sens = veh.wheel_radius, veh.radius_load_sensitivity
    r0_front = r0 * (1.0 + car.radius_mismatch)
    lag = 1.0 - math.exp(-dt / car.driveline_time_constant)
    yaw_lag = 1.0 - math.exp(-dt / car.yaw_time_constant)
    drv = scenario.driver
    resist_const = car.rolling_resistance * m * g
    drag = 0.5 * car.air_density * car.drag_area

    names = ('speed', 'acceleration', 'front_force', 'rear_force', 'front_load', 'rear_load',
             'front_radius', 'rear_radius', 'driveshaft_torque', 'brake_force', 'yaw_rate',
             'lateral_acceleration', 'steering_angle')
    out = {k: np.empty(n) for k in names}
    brake_active = np.zeros(n, dtype=bool)
    tc_active = np.zeros(n, dtype=bool)
    abs_active = np.zeros(n, dtype=bool)
    share_arr = np.ones(n)

    v, torque_lag, yaw = car.initial_speed, 0.0, 0.0
    r_front, r_rear = r0_front, r0
    front_force = rear_force = 0.0
    last_episode, launch_braking, episode_start = -1, False, 0
    mode_arr, level_arr, episode_arr = schedule.mode, schedule.level, schedule.episode
    lateral_arr = schedule.lateral_demand
    for k in range(n):
        mode, level = int(mode_arr[k]), float(level_arr[k])
        if episode_arr[k] != last_episode:
            last_episode, launch_braking, episode_start = episode_arr[k], True, k
        resistance = resist_const + drag * v * v
        mu = mu_of[surface_index[k]]
        # friction left for the longitudinal force beside the lateral share (friction ellipse)
        share = longitudinal_share(mu, yaw * v / g) if car.combined_slip else 1.0
        share_arr[k] = share
        caution = min(1.0, mu / drv.caution_mu)   # the driver sees a slippery road and goes gently
        # --- driver: force demand (>= 0: engine, < 0: brakes) ---
        force_demand, brake = 0.0, 0.0
        if mode == CRUISE:
            a_limit = caution * drv.cruise_max_acceleration
            a_demand = min(max(drv.speed_gain * (level - v), -a_limit), a_limit)
            if a_demand < -caution * _BRAKE_THRESHOLD:
                brake = max(-a_demand * m - resistance, 0.0)
            else:
                force_demand = max(a_demand * m + resistance, 0.0)
        elif mode == ACCELERATE:
            force_demand = caution * level * m + resistance
        elif mode == LAUNCH:
            if launch_braking and v > level and (k - episode_start) * dt < LAUNCH_MAX_BRAKING:
                brake = max(caution * drv.launch_deceleration * m - resistance, 0.0)
            else:
                launch_braking = False
                force_demand = math.inf
        elif mode == BRAKE:
            brake = max(caution * level * m - resistance, 0.0)
        if v > drv.max_speed:
            force_demand = 0.0
        if v < drv.min_speed:
            brake = 0.0
        # --- engine and driveline ---
        torque_limit = min(car.max_driveshaft_torque, car.engine_power * r_front / max(v, 1.0))
        torque_lag += lag * (min(force_demand * r_front, torque_limit) - torque_lag)
        torque_lag = min(torque_lag, torque_limit)   # the engine's limits hold for what it delivers
        brake_front, brake_rear = car.brake_front_share * brake, (1.0 - car.brake_front_share) * brake
        # --- forces, loads and radii together (fixed point; converges by a factor ~mu h / l) ---
        tc = ab = False
        for _ in range(5):
            front_load = static_front - h / l * (front_force + rear_force - resistance)
            rear_load = m * g - front_load
            r_front = r0_front - sens * 0.5 * (front_load - static_front)
            r_rear = r0 - sens * 0.5 * (rear_load - static_rear)
            cap_front = car.traction_control_limit * share * mu * front_load
            cap_front_brake = car.abs_limit * share * mu * front_load
            cap_rear = car.abs_limit * share * mu * rear_load
            front_force = torque_lag / r_front - brake_front
            tc = front_force > cap_front
            ab = front_force < -cap_front_brake or brake_rear > cap_rear
            front_force = min(max(front_force, -cap_front_brake), cap_front)
            rear_force = -min(brake_rear, cap_rear)
        front_load = static_front - h / l * (front_force + rear_force - resistance)
        rear_load = m * g - front_load
        if tc:  # traction control takes torque away: the driveline holds what is delivered
            torque_lag = (front_force + brake_front) * r_front
        a_x = (front_force + rear_force - resistance) / m
        # --- yaw: the driver follows the road's curve through the single-track model ---
        speed = max(v, 1.0)
        k_us = k_of[surface_index[k]]
        steering = caution * lateral_arr[k] * (l + k_us * speed * speed) / (speed * speed)
        yaw_ss = speed * steering / (l + k_us * speed * speed)
        yaw_max = car.lateral_limit * mu * g / speed
        yaw += yaw_lag * (min(max(yaw_ss, -yaw_max), yaw_max) - yaw)
        yaw = min(max(yaw, -yaw_max), yaw_max)       # onto a slipperier surface: the car slides

        o = out
        o['speed'][k], o['acceleration'][k] = v, a_x
        o['front_force'][k], o['rear_force'][k] = front_force, rear_force
        o['front_load'][k], o['rear_load'][k] = front_load, rear_load
        o['front_radius'][k], o['rear_radius'][k] = r_front, r_rear
        o['driveshaft_torque'][k] = torque_lag
        o['brake_force'][k] = brake_front + brake_rear
        o['yaw_rate'][k], o['lateral_acceleration'][k] = yaw, yaw * v
        o['steering_angle'][k] = steering
        brake_active[k], tc_active[k], abs_active[k] = brake > 0.0, tc, ab
        v = max(v + a_x * dt, 0.1)

    out['brake_active'], out['traction_control_active'], out['abs_active'] = brake_active, tc_active, abs_active
    mu = mu_of[surface_index]
    stiffness = np.array([s.slip_stiffness for s in surfaces])[surface_index]
    out['front_normalized_force'] = out['front_force'] / out['front_load']
    out['rear_normalized_force'] = out['rear_force'] / out['rear_load']
    magic = np.array([s.tyre.model == MAGIC_FORMULA for s in surfaces])[surface_index]
    shape = np.array([s.tyre.shape for s in surfaces])[surface_index]
    curvature = np.array([s.tyre.curvature for s in surfaces])[surface_index]
    # the whole longitudinal curve scales by the share: F(kappa) = share F0(kappa)
    out['front_slip'] = slip_from_force(out['front_normalized_force'] / share_arr, mu, stiffness,
                                        shape, curvature, magic)
    out['rear_slip'] = slip_from_force(out['rear_normalized_force'] / share_arr, mu, stiffness,
                                       shape, curvature, magic)
    out['longitudinal_share'] = share_arr
    half_track = 0.5 * car.track_width * out['yaw_rate']
    front = (1.0 + out['front_slip']) / out['front_radius']
    rear = (1.0 + out['rear_slip']) / out['rear_radius']
    v = out['speed']
    out['wheel_speed'] = np.stack([(v - half_track) * front, (v + half_track) * front,
                                   (v - half_track) * rear, (v + half_track) * rear], axis=1)
    out['mu'], out['slip_stiffness'] = mu, stiffness
    out['cornering_stiffness'] = calpha_of[surface_index]
    return out
