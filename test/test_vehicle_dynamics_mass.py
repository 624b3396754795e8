"""The car as it is today: the on-line effective mass M = m / g_T.

Filter tests on synthetic samples of T/r = M a + F_0 + D v^2 (seeded, milliseconds), then two
simulated paper drives at the corners of the goal range (mass -10 % and +25 % of the configured
1500 kg, torque gain -5 % and +5 %) through the estimator core.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from friction_fusion.sim import simulate_drive
from friction_fusion.sim.drive import chassis_fields
from friction_fusion.sim.scenario import load_scenario
from vehicle_dynamics_estimator import condition as cond
from vehicle_dynamics_estimator.effective_mass import effective_mass_filter
from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
from vehicle_dynamics_estimator.params import resolve
from vehicle_dynamics_estimator.truth import mu_errors
from vehicle_dynamics_estimator.vehicle import VehicleParameters

DT = 0.01
RADIUS = 0.31


def new_filter(**params):
    return effective_mass_filter(VehicleParameters(), resolve(params))


def drive_filter(f, rng, mass, seconds, t0=0.0, rolling=200.0, drag=0.39):
    """Feed ``seconds`` of a synthetic drive: cruise wobbles and accelerations up to 2.5 m/s^2."""
    n = int(round(seconds / DT))
    t = t0 + DT * np.arange(n)
    acc = 0.4 * np.sin(2 * np.pi * t / 13.0) + 1.2 * np.maximum(np.sin(2 * np.pi * t / 31.0), 0.0) ** 2 * 2
    speed = 20.0 + 4.0 * np.sin(2 * np.pi * t / 47.0)
    force = mass * acc + rolling + drag * speed ** 2
    torque = force * RADIUS
    torque_std = np.hypot(0.02 * torque, 5.0)
    measured_torque = torque + torque_std * rng.standard_normal(n)
    measured_acc = acc + 0.05 * rng.standard_normal(n)
    for k in range(n):
        f.step(float(t[k]), False, True, measured_torque[k] / RADIUS, measured_acc[k], speed[k],
               (torque_std[k] / RADIUS) ** 2, 0.0025)
    return float(t[-1])


def test_filter_learns_the_effective_mass_with_an_honest_standard_deviation():
    z = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        true_mass = 1500.0 * (0.85 + 0.45 * rng.random())
        f = new_filter()
        assert f.std == pytest.approx(150.0) and not f.converged
        drive_filter(f, rng, true_mass, 60.0, rolling=150.0 + 100.0 * rng.random())
        assert abs(f.mass / true_mass - 1.0) < 0.01, (seed, f.mass, true_mass)
        assert f.converged and f.std < 0.01 * f.mass
        z.append((f.mass - true_mass) / f.std)
        assert f.counters['effective_mass_outliers'] == 0
    # the published standard deviation covers the error (not a hundred times too small)
    assert np.max(np.abs(z)) < 3.5, z


def test_converged_rule_and_mu_variance():
    f = new_filter()
    # before convergence the relative variance handed to mu is the prior's (0.1^2)
    assert f.relative_variance == pytest.approx(0.01)
    assert f.mu_variance(0.5, 0.001) == pytest.approx(0.001 + 0.25 * 0.01)
    drive_filter(f, np.random.default_rng(3), 1800.0, 30.0)
    assert f.converged
    assert f.relative_variance == pytest.approx((f.std / f.mass) ** 2)
    assert f.relative_variance < 1e-4
    assert f.axle_load(1000.0) == pytest.approx(1000.0 * f.mass / 1500.0)


def test_a_stop_longer_than_the_forget_time_relearns_a_load_change():
    rng = np.random.default_rng(1)
    f = new_filter()
    t = drive_filter(f, rng, 1500.0, 40.0)
    assert abs(f.mass / 1500.0 - 1.0) < 0.01 and f.converged
    # a short stop (traffic, 3 s) keeps what was learnt
    for k in range(300):
        f.step(t + DT * (k + 1), True, False, 0.0, 0.0, 0.0, 1.0, 1.0)
    t += 3.0
    assert f.converged and f.counters['effective_mass_forgets'] == 0
    # passengers get in: 8 s standstill, then 350 kg more
    for k in range(800):
        f.step(t + DT * (k + 1), True, False, 0.0, 0.0, 0.0, 1.0, 1.0)
    t += 8.0
    assert f.counters['effective_mass_forgets'] == 1
    assert not f.converged and f.std >= 150.0
    assert f.relative_variance >= 0.01
    drive_filter(f, rng, 1850.0, 30.0, t0=t + DT)
    assert abs(f.mass / 1850.0 - 1.0) < 0.01 and f.converged


def test_a_gap_in_the_data_forgets_and_a_zero_prior_learns_nothing():
    rng = np.random.default_rng(2)
    f = new_filter()
    t = drive_filter(f, rng, 1700.0, 30.0)
    assert f.converged
    f.step(t + 10.0, False, True, 1700.0 * 0.5 + 350.0, 0.5, 20.0, 400.0, 0.0025)   # 10 s without data: parked?
    assert f.counters['effective_mass_forgets'] == 1 and not f.converged and f.std >= 150.0
    drive_filter(f, rng, 1700.0, 20.0, t0=t + 10.0 + DT)
    assert f.converged and abs(f.mass / 1700.0 - 1.0) < 0.01
    fixed = new_filter(effective_mass_prior_std=0.0)
    drive_filter(fixed, rng, 1900.0, 30.0)
    assert fixed.mass == 1500.0 and fixed.std == 0.0 and fixed.relative_variance == 0.0
    assert fixed.mu_variance(0.7, 0.002) == 0.002


def test_outlier_blocks_are_refused():
    rng = np.random.default_rng(4)
    f = new_filter()
    t = drive_filter(f, rng, 1600.0, 30.0)
    mass = f.mass
    for k in range(40):                                  # 0.4 s of a 3000 N bump (a kerb, a tow)
        f.step(t + DT * (k + 1), False, True, 3000.0 + 0.5 * 1600.0, 0.5, 20.0, 400.0, 0.0025)
    assert f.counters['effective_mass_outliers'] >= 1
    assert f.mass == pytest.approx(mass, rel=1e-3)


def run_core(mass, gain, seed):
    scenario = load_scenario('paper')
    scenario = replace(scenario, vehicle=VehicleParameters(mass=mass),
                       car=replace(scenario.car, torque_signal_gain=gain))
    drive = simulate_drive(scenario, seed)
    est = VehicleDynamicsEstimator.from_params(None)
    first = []
    for k in range(len(drive.chassis_stamp_ns)):
        sample = chassis_fields(drive, k)
        sample['stamp_ns'] = int(drive.chassis_stamp_ns[k])
        first.append(est.process(sample)[0])
    return drive, est, first


@pytest.mark.parametrize('mass,gain,seed', [(1350.0, 0.95, 1), (1875.0, 1.05, 2)])
def test_a_car_off_its_configuration_learns_its_mass_and_keeps_mu_honest(mass, gain, seed):
    drive, est, out = run_core(mass, gain, seed)
    true_mass = drive.effective_mass
    at_60 = out[6000]
    assert abs(at_60['effective_mass'] / true_mass - 1.0) <= 0.03, at_60['effective_mass']
    assert abs(at_60['effective_mass'] - true_mass) <= 3.0 * at_60['effective_mass_std']
    assert abs(out[-1]['effective_mass'] / true_mass - 1.0) <= 0.01
    assert est.effective_mass.converged
    valid = [o for o in out if o['mu_valid']]
    assert len(valid) >= 3
    stamps = [o['stamp_ns'] for o in valid]
    err, excess = mu_errors([o['mu'] for o in valid], stamps, [o['excitation_start_ns'] for o in valid],
                            [o['excitation_end_ns'] for o in valid], drive.road_stamp_ns, drive.truth_mu)
    assert np.median(np.abs(err)) <= 0.05 and np.max(excess) <= 0.1, (err, excess)
    # mu variance carries the mass's relative variance: at least the fit's, at most prior-sized
    for o in valid:
        assert o['mu_variance'] >= o['mu'] ** 2 * (o['effective_mass_std'] / o['effective_mass']) ** 2
    # F_norm of eq. 2-3 with the learnt mass follows the truth in traction (off by the mass error before)
    traction = np.array([o['driving_condition'] == cond.TRACTION for o in out])
    k = np.flatnonzero(traction & (np.arange(len(out)) > 6000) & (drive.true_normalized_force > 0.1))
    force = np.array([out[j]['normalized_force'] for j in k])
    assert np.median(force / drive.true_normalized_force[k]) == pytest.approx(1.0, abs=0.02)
