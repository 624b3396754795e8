"""The online CAN-noise measurement (vehicle_dynamics_estimator.noise) and what it changes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT
from vehicle_dynamics_estimator.noise import NoiseMonitor, _median

DT = 0.01


def feed(monitor, n, wheel_sigma, torque_factor, acc_sigma, rng, steady=True, jump_every=0):
    """n samples at 100 Hz of slowly moving signals plus white noise; the torque noise is
    ``torque_factor`` times the configured model (2 % + 5 N m) at the true torque."""
    t = np.arange(n) * DT
    wheel_true = 40.0 + 2.0 * np.sin(0.4 * np.pi * t)[:, None] + 0.3 * t[:, None]   # slow motion
    torque_true = 300.0 + 200.0 * np.sin(0.2 * np.pi * t)
    if jump_every:
        torque_true = torque_true + 400.0 * ((np.arange(n) // jump_every) % 2)    # gear-shift steps
    for k in range(n):
        model = torque_sigma_model(torque_true[k])
        monitor.add(DT, steady, wheel_true[k] + rng.normal(0, wheel_sigma, 4), 0.05,
                    torque_true[k] + rng.normal(0, torque_factor * model), model,
                    0.5 + rng.normal(0, acc_sigma), 0.05)


def torque_sigma_model(torque):
    return float(np.hypot(0.02 * torque, 5.0))


@pytest.mark.parametrize('factor', [2.0, 1.3])
def test_a_noisier_car_is_measured(factor):
    rng = np.random.default_rng(1)
    monitor = NoiseMonitor(window=60.0)
    feed(monitor, 6000, factor * 0.05, factor, factor * 0.05, rng)
    for scale in (monitor.wheel_scale, monitor.torque_scale, monitor.acceleration_scale):
        assert scale == pytest.approx(factor, rel=0.05)


def test_configured_noise_is_a_floor_and_matched_noise_stays_near_one():
    rng = np.random.default_rng(2)
    quiet, matched = NoiseMonitor(window=60.0), NoiseMonitor(window=60.0)
    feed(quiet, 3000, 0.02, 0.3, 0.01, rng)
    assert (quiet.wheel_scale, quiet.torque_scale, quiet.acceleration_scale) == (1.0, 1.0, 1.0)
    feed(matched, 3000, 0.05, 1.0, 0.05, rng)
    for scale in (matched.wheel_scale, matched.torque_scale, matched.acceleration_scale):
        assert 1.0 <= scale < 1.06


def test_torque_steps_do_not_pass_for_noise():
    # a 400 N m step every 2 s (gear shifts, launches): a few huge second differences, the median ignores them
    rng = np.random.default_rng(3)
    monitor = NoiseMonitor(window=60.0)
    feed(monitor, 4000, 0.05, 1.5, 0.05, rng, jump_every=200)
    assert monitor.torque_scale == pytest.approx(1.5, rel=0.06)


def test_unsteady_uneven_or_too_few_samples_change_nothing():
    rng = np.random.default_rng(4)
    unsteady = NoiseMonitor(window=60.0)
    feed(unsteady, 2000, 0.2, 5.0, 0.2, rng, steady=False)
    assert unsteady.wheel_scale == unsteady.torque_scale == 1.0
    early = NoiseMonitor(window=60.0)            # under minimum_seconds (5 s) of samples
    feed(early, 400, 0.2, 5.0, 0.2, rng)
    assert early.wheel_scale == 1.0
    uneven = NoiseMonitor(window=60.0)
    for k in range(2000):
        dt = DT if k % 2 else 2.5 * DT                   # never two even steps in a row
        uneven.add(dt, True, 40.0 + rng.normal(0, 0.2, 4), 0.05, 300.0, 5.0, 0.0, 0.05)
    assert uneven.wheel_scale == 1.0
    off = NoiseMonitor(window=0.0)
    feed(off, 2000, 0.2, 5.0, 0.2, rng)
    assert off.wheel_scale == off.torque_scale == off.acceleration_scale == 1.0


@pytest.fixture(scope='module')
def noisy_drive():
    from friction_fusion.sim import load_scenario, simulate_drive
    return simulate_drive(load_scenario(ROOT / 'test' / 'scenarios' / 'noisy.yaml'), seed=0)


def _run_estimator(drive, params):
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    est = VehicleDynamicsEstimator.from_params(params)
    valid = []
    for i in range(len(drive.chassis_stamp_ns)):
        sample = {'stamp_ns': int(drive.chassis_stamp_ns[i]), 'wheel_speed': drive.wheel_speed[i],
                  'driveshaft_torque': float(drive.driveshaft_torque[i]),
                  'steering_angle': float(drive.steering_angle[i]), 'yaw_rate': float(drive.yaw_rate[i]),
                  'longitudinal_acceleration': float(drive.longitudinal_acceleration[i]),
                  'lateral_acceleration': float(drive.lateral_acceleration[i]),
                  'brake_active': bool(drive.brake_active[i])}
        valid += [o for o in est.process(sample) if o['mu_valid']]
    return est, valid


def test_default_parameters_on_a_noisier_car_still_claim_mu(noisy_drive):
    """noisy.yaml: CAN noise x2 (wheel speed 0.06 rad/s against the default 0.05), no accelerometer.
    Off, every fit is a misfit; on, the monitor measures the car and μ is claimed again."""
    est, valid = _run_estimator(noisy_drive, {})
    assert est.noise.wheel_scale == pytest.approx(1.2, rel=0.05)
    assert est.noise.torque_scale == pytest.approx(2.0, rel=0.05)
    assert est.noise.acceleration_scale == 1.0                    # the car has no such signal
    _, valid_off = _run_estimator(noisy_drive, {'noise_monitor_window': 0.0})
    assert len(valid) >= 3 and len(valid_off) <= 1
    road_t = noisy_drive.road_stamp_ns
    for out in valid:      # each valid μ near the μ of the road its excitation was on
        k = min(np.searchsorted(road_t, out['excitation_start_ns']), len(road_t) - 1)
        assert abs(out['mu'] - noisy_drive.truth_mu[k]) <= 0.1


def test_a_zero_noise_model_is_skipped_not_divided_by():
    # torque_noise_relative = torque_noise_absolute = 0 is a legal configuration (no torque noise)
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    monitor = NoiseMonitor(window=60.0)
    rng = np.random.default_rng(5)
    for k in range(2000):
        monitor.add(DT, True, 40.0 + rng.normal(0, 0.05, 4), 0.05, 300.0 + rng.normal(0, 3.0), 0.0,
                    0.5, 0.05)
    assert monitor.torque_scale == 1.0 and np.isfinite(monitor.wheel_scale)
    est = VehicleDynamicsEstimator.from_params({'torque_noise_relative': 0.0, 'torque_noise_absolute': 0.0})
    sample = {'stamp_ns': 0, 'wheel_speed': [40.0] * 4, 'driveshaft_torque': 0.0, 'steering_angle': 0.0,
              'yaw_rate': 0.0, 'longitudinal_acceleration': 0.0, 'lateral_acceleration': 0.0,
              'brake_active': False}
    for k in range(1500):
        sample = {**sample, 'stamp_ns': k * 10_000_000,
                  'wheel_speed': list(40.0 + rng.normal(0, 0.05, 4)), 'driveshaft_torque': 150.0}
        out = est.process(sample)[0]
    assert est.noise.torque_scale == 1.0
    assert np.isfinite(out['normalized_force']) and np.isfinite(out['slip_stiffness'])


def _one_at_a_time(samples, size):
    """Reference: the second differences as a per-sample loop takes them (the monitor batches
    them once per second), each channel's ring of the last ``size`` samples that had one."""
    rings = {'wheels': [], 'torque': [], 'acceleration': []}
    history = {'wheels': [], 'torque': [], 'acceleration': []}
    last_dt = np.nan
    for dt, steady, wheels, wheel_std, torque, torque_std, acc, acc_std in samples:
        even = dt > 0 and last_dt == last_dt and abs(dt - last_dt) <= 0.2 * last_dt
        last_dt = dt if dt > 0 else np.nan
        ok = steady and even
        for name, values, std, entered in (('wheels', list(wheels), wheel_std, ok),
                                           ('torque', [torque], torque_std, ok),
                                           ('acceleration', [acc], acc_std, ok and np.isfinite(acc))):
            if not entered:
                history[name] = []
                continue
            history[name] = (history[name] + [(values, std)])[-3:]
            if len(history[name]) < 3:
                continue
            (a, sa), (b, sb), (c, sc) = history[name]
            model = math.sqrt(sa * sa + 4.0 * sb * sb + sc * sc)
            if not model > 0:
                continue
            ratio = [(x - 2.0 * y + z) / model for x, y, z in zip(a, b, c)]
            if all(math.isfinite(r) for r in ratio):
                rings[name].append(ratio)
    out = {}
    for name, rows in rings.items():
        ring = [None] * size
        for k, row in enumerate(rows):
            ring[k % size] = row
        out[name] = (len(rows), [v for row in ring[:min(len(rows), size)] for v in row])
    return out


@pytest.mark.parametrize('window', [60.0, 7.3])       # 7.3 s: the ring wraps several times
def test_batched_second_differences_are_the_one_at_a_time_floats(window):
    rng = np.random.default_rng(6)
    samples = []
    for k in range(3000):
        dt = DT if rng.random() > 0.02 else float(rng.choice([0.025, 0.0]))
        wheels = 40.0 + rng.normal(0, 0.07, 4)
        if rng.random() < 0.002:
            wheels[2] = np.inf                             # a non-finite difference: all four skipped
        acc = 0.3 + rng.normal(0, 0.05) if rng.random() > 0.01 else np.nan
        torque_std = 0.0 if 1000 <= k < 1100 else 6.0      # a zero noise model: skipped
        samples.append((dt, rng.random() > 0.03, wheels, 0.05, 300.0 + rng.normal(0, 6.0), torque_std, acc, 0.05))
    monitor = NoiseMonitor(window=window)
    for sample in samples:
        monitor.add(*sample)
    monitor._refresh()                                     # the last part second too
    reference = _one_at_a_time(samples, monitor.wheels.size)
    for name in ('wheels', 'torque', 'acceleration'):
        channel = getattr(monitor, name)
        count, values = reference[name]
        assert count > 1000 and channel.count == count
        assert channel.values[:len(values)].tolist() == values


def test_window_median_is_numpys_median_to_the_bit():
    rng = np.random.default_rng(7)
    for size in list(range(1, 40)) + [5999, 6000, 24000]:
        values = np.abs(rng.standard_normal(size)) * 10.0 ** rng.integers(-3, 3)
        values[rng.integers(size)] = values[0]                  # ties
        assert _median(values.copy()) == float(np.median(values)), size
