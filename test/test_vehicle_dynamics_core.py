"""vehicle_dynamics_estimator core: eq. 1-3, identification, the brush fit and bad input (no ROS)."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from test_vehicle_dynamics_synthetic import run, traction_drive
from vehicle_dynamics_estimator import condition as cond
from vehicle_dynamics_estimator.brush_fit import brush_force, brush_jacobian, fit_brush
from vehicle_dynamics_estimator.estimator import SOURCE_LATERAL, SOURCE_LONGITUDINAL, VehicleDynamicsEstimator
from vehicle_dynamics_estimator.identification import (LoadTransfer, RadiusRatioFilter, dynamic_radius,
                                                       front_axle_load, front_slip, normalized_force,
                                                       rear_axle_load)
from vehicle_dynamics_estimator.params import PARAMETERS, defaults, load_params_file, resolve
from vehicle_dynamics_estimator.vehicle import VehicleParameters

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / 'src' / 'vehicle_dynamics_estimator'


def message_fields(name: str) -> list[str]:
    names = []
    for line in (ROOT / 'src' / 'friction_msgs' / 'msg' / f'{name}.msg').read_text().splitlines():
        line = line.split('#')[0].strip()
        if line and '=' not in line:
            names.append(line.split()[1])
    return [n for n in names if n != 'header']


# --- eq. 1-3 against hand-computed values ---------------------------------------------------

def test_eq3_front_axle_load_hand_computed():
    v = VehicleParameters()
    # m (g l_r - a h) / l = 1500 (9.81 * 1.6 - 2 * 0.55) / 2.6
    assert front_axle_load(v, 2.0) == pytest.approx(1500 * (15.696 - 1.1) / 2.6, rel=1e-12)
    assert front_axle_load(v, 2.0) == pytest.approx(8420.769230769, rel=1e-9)
    assert front_axle_load(v, 0.0) == pytest.approx(v.static_front_axle_load, rel=1e-12)
    assert front_axle_load(v, 2.0) + rear_axle_load(v, 2.0) == pytest.approx(1500 * 9.81, rel=1e-12)


def test_eq2_normalized_force_hand_computed():
    assert normalized_force(1000.0, 0.31, 8420.769230769) == pytest.approx(0.383075, rel=1e-5)
    assert normalized_force(0.0, 0.31, 9000.0) == 0.0


def test_eq1_slip_hand_computed():
    assert front_slip(130.0, 128.0, 0.31, 0.31) == pytest.approx(0.015625, rel=1e-12)
    # radii enter as the ratio of circumferential speeds: 130*0.312 / (128*0.309) - 1
    assert front_slip(130.0, 128.0, 0.312, 0.309) == pytest.approx(0.0254854, rel=1e-5)


def test_dynamic_radius_shrinks_with_load():
    v = VehicleParameters()
    # 1000 N more on the axle = 500 N per wheel: 0.31 - 1.5e-6 * 500
    assert dynamic_radius(v, 10000.0, 9000.0) == pytest.approx(0.30925, rel=1e-12)
    assert dynamic_radius(v, 8000.0, 9000.0) == pytest.approx(0.31075, rel=1e-12)


@pytest.mark.parametrize('vehicle', [VehicleParameters(),
                                     VehicleParameters(mass=1823.0, wheelbase=2.71, cg_to_front_axle=1.13,
                                                       cg_height=0.61, wheel_radius=0.327,
                                                       radius_load_sensitivity=2.2e-6)])
def test_load_transfer_gives_the_floats_of_eq3_and_the_dynamic_radii(vehicle):
    # the estimator's per-sample form (constants taken once) must not move a single bit
    loads = LoadTransfer(vehicle)
    for a in np.random.default_rng(3).uniform(-9.0, 9.0, 2000).tolist() + [0.0, -0.0, 1e-300]:
        front = front_axle_load(vehicle, a)
        assert loads.front_load(a) == front
        assert loads.front_radius(front) == dynamic_radius(vehicle, front, vehicle.static_front_axle_load)
        assert loads.rear_radius(a) == dynamic_radius(vehicle, rear_axle_load(vehicle, a),
                                                      vehicle.static_rear_axle_load)


# --- brush model -----------------------------------------------------------------------------

def test_brush_force_saturates_and_jacobian_matches_finite_differences():
    slip = np.linspace(-0.1, 0.1, 41)
    f = brush_force(slip, 1.0, 30.0)
    assert np.max(np.abs(f)) == pytest.approx(1.0)
    assert brush_force(0.001, 1.0, 30.0) == pytest.approx(30.0 * 0.001, rel=0.02)  # slope C at 0
    theta = np.array([0.8, 25.0, 0.001])
    J = brush_jacobian(slip, *theta)
    for j in range(3):
        h = np.zeros(3)
        h[j] = 1e-7 * max(1.0, abs(theta[j]))
        fd = (brush_force(slip, *(theta + h)) - brush_force(slip, *(theta - h))) / (2 * h[j])
        inside = np.abs(25.0 * np.abs(slip - 0.001) / (3 * 0.8) - 1.0) > 1e-3
        np.testing.assert_allclose(J[inside, j], fd[inside], rtol=1e-5, atol=1e-7)


def test_fit_recovers_known_curve_and_refuses_linear_data():
    rng = np.random.default_rng(3)
    slip = np.concatenate([rng.uniform(0.0, 0.002, 200), np.linspace(0.0, 0.06, 300)])
    force = brush_force(slip, 1.0, 25.0) + rng.normal(0, 0.004, slip.size)
    slip_obs = slip + rng.normal(0, 0.0005, slip.size)
    fit = fit_brush(slip_obs, force, np.full(slip.size, 0.0005), np.full(slip.size, 0.004), 0.0, 0.001, 2.0, 0.005)
    assert fit.identifiable, fit
    assert fit.mu == pytest.approx(1.0, abs=0.03)
    assert fit.stiffness == pytest.approx(25.0, rel=0.05)
    # the same tyre seen only up to 15 % utilisation: mu must not be claimed
    low = slip < 0.006
    fit = fit_brush(slip_obs[low], force[low], np.full(low.sum(), 0.0005), np.full(low.sum(), 0.004),
                    0.0, 0.001, 2.0, 0.005)
    assert not fit.identifiable


# --- synthetic traction drives (brush model, known mu and C) -----------------------------------

def valid_mu(outputs):
    return [o['mu'] for o in outputs if o['source'] == SOURCE_LONGITUDINAL and o['mu_valid']]


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_fit_recovers_mu_within_005_at_high_utilisation(seed):
    rows = traction_drive(np.random.default_rng(seed), mu=1.25, stiffness=25.0,
                          utilisations=(0.5, 0.6, 0.75, 0.9), ratio=1.004, hold=2.0)
    est = VehicleDynamicsEstimator.from_params(None)
    mus = valid_mu(run(est, rows))
    assert len(mus) >= 2
    assert all(abs(m - 1.25) <= 0.05 for m in mus), mus


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_no_mu_claimed_at_low_utilisation_on_dry(seed):
    rows = traction_drive(np.random.default_rng(seed), mu=1.25, stiffness=25.0,
                          utilisations=(0.1, 0.2, 0.2, 0.15), ratio=1.004)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    assert valid_mu(outputs) == []
    assert est.counters['fits'] >= 1            # it tried, and refused
    lower = [o['mu_lower_bound'] for o in outputs if o['driving_condition'] == cond.TRACTION]
    assert 0.2 <= max(lower) <= 1.25            # the utilised friction is still published


def test_wet_stiffer_than_dry_never_gives_higher_mu():
    forces = (0.2, 0.4, 0.6, 0.7)                # the same driver on both roads
    results = {}
    for name, mu, stiffness in (('dry', 1.25, 25.0), ('wet', 0.75, 30.0)):
        mus = []
        for seed in range(2):
            rows = traction_drive(np.random.default_rng(seed), mu=mu, stiffness=stiffness, forces=forces, ratio=1.004)
            mus += valid_mu(run(VehicleDynamicsEstimator.from_params(None), rows))
        results[name] = mus
    assert results['dry'] and results['wet']
    assert max(results['wet']) < min(results['dry'])
    assert max(results['wet']) < 0.75 + 0.05


def test_rolling_radius_ratio_converges_to_simulated_offset():
    rows = traction_drive(np.random.default_rng(5), utilisations=(0.3,), ratio=1.006, cruise=4.0)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    last = outputs[-1]
    assert last['rolling_radius_ratio'] == pytest.approx(1.006, abs=2e-4)
    assert 0 < last['rolling_radius_ratio_variance'] < (5e-4) ** 2
    assert est.ratio.updates > 300


def test_radius_ratio_filter_variance_shrinks_like_one_over_n():
    f = RadiusRatioFilter(1.0, 0.01, 0.0, 0.05)
    rng = np.random.default_rng(0)
    for _ in range(400):
        front = 2 * 40.0 / 1.003 + rng.normal(0, 0.05 * math.sqrt(2))
        rear = 2 * 40.0 + rng.normal(0, 0.05 * math.sqrt(2))
        f.update(front, rear, 0.31, 0.31)
    assert f.rho == pytest.approx(1.003, abs=1e-4)
    rel = 0.05 * math.sqrt(2 / 80.0 ** 2 + 2 / 80.0 ** 2)
    assert f.P == pytest.approx(rel ** 2 / 400, rel=0.1)


def test_acceleration_from_wheels_when_the_signal_is_missing():
    rows = traction_drive(np.random.default_rng(2), utilisations=(0.7, 0.85), ratio=1.004, acceleration_signal=False)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    assert est.counters['acceleration_from_wheels'] == len(rows)
    true_acc = np.diff([r['true_speed'] for r in rows]) / 0.01
    used = np.array([o['longitudinal_acceleration_used'] for o in outputs[1:]])
    steady = slice(150, len(used))
    assert np.sqrt(np.mean((used[steady] - true_acc[steady]) ** 2)) < 0.3
    # the filter's lag during torque ramps costs some accuracy, never the safety margin
    assert all(abs(m - 1.25) <= 0.08 for m in valid_mu(outputs)) and valid_mu(outputs)


def test_slip_stiffness_filter_finds_the_low_slip_slope():
    rows = traction_drive(np.random.default_rng(4), mu=1.25, stiffness=25.0, utilisations=(0.15, 0.2, 0.15),
                          ratio=1.004)
    est = VehicleDynamicsEstimator.from_params(None)
    out = run(est, rows)[-1]
    # secant of the brush curve over the low-slip region lies a few % under C; noise attenuates
    assert 20.0 <= out['slip_stiffness'] <= 26.0
    assert 0 < out['slip_stiffness_variance'] < 4.0
    assert abs(out['slip_offset']) < 0.001


def test_valid_mu_outputs_never_share_data():
    rows = traction_drive(np.random.default_rng(1), utilisations=(0.8, 0.85, 0.9), ratio=1.004, hold=1.0, cruise=1.5)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = [o for o in run(est, rows) if o['source'] == SOURCE_LONGITUDINAL]
    valid_idx = [i for i, o in enumerate(outputs) if o['mu_valid']]
    assert len(valid_idx) >= 2
    assert est.counters['fits_valid'] == len(valid_idx) <= est.counters['fits']
    assert min(np.diff(valid_idx)) >= PARAMETERS['fit_min_samples'].default
    # between fits mu is kept for display, but not valid
    after = outputs[valid_idx[0] + 1]
    assert not after['mu_valid'] and after['mu'] == outputs[valid_idx[0]]['mu']


def test_valid_mu_names_the_excitation_that_identified_it():
    rows = traction_drive(np.random.default_rng(1), utilisations=(0.8, 0.85, 0.9), ratio=1.004, hold=1.0, cruise=1.5)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    assert all({'excitation_start_ns', 'excitation_end_ns'} <= set(o) for o in outputs)
    assert all(o['excitation_start_ns'] == o['excitation_end_ns'] == 0 for o in outputs
               if not o['mu_valid'] and not o['mu_lower_bound_valid'])
    assert not any(o['mu_valid'] and o['mu_lower_bound_valid'] for o in outputs)
    stamps = np.array([o['stamp_ns'] for o in outputs])
    forces = np.array([o['normalized_force'] for o in outputs])
    valid = [o for o in outputs if o['mu_valid']]
    assert len(valid) >= 2
    previous_stamp = 0
    for o in valid:
        start, end = o['excitation_start_ns'], o['excitation_end_ns']
        # the high-force part of this fit's data: after the previous fit, ended an episode gap before the stamp
        assert previous_stamp < start < end < o['stamp_ns'] - 0.4e9
        inside = (stamps >= start) & (stamps <= end)
        assert forces[stamps == start][0] >= 0.5 * np.nanmax(forces[inside]) - 1e-12
        assert np.nanmax(forces[inside]) >= 0.7 * o['mu']            # the excitation reaches the curve
        previous_stamp = o['stamp_ns']


def test_low_friction_detected_on_ice_at_low_utilisation_not_on_dry():
    flags = {}
    for name, mu, stiffness, forces in (('ice', 0.1, 8.0, (0.06, 0.08)), ('dry', 1.25, 25.0, (0.3, 0.4))):
        rows = traction_drive(np.random.default_rng(0), mu=mu, stiffness=stiffness, forces=forces, ratio=1.004)
        outputs = run(VehicleDynamicsEstimator.from_params(None), rows)
        traction = [o for o in outputs if o['driving_condition'] == cond.TRACTION]
        flags[name] = np.mean([o['low_friction_detected'] for o in traction])
    assert flags['ice'] > 0.5
    assert flags['dry'] == 0.0


# --- the output contract -------------------------------------------------------------------------

def test_every_output_has_every_message_field():
    names = set(message_fields('TyreFrictionMeasurement'))
    rows = traction_drive(np.random.default_rng(0), utilisations=(0.8,), ratio=1.004)
    rows[10] = {**rows[10], 'driveshaft_torque': float('nan')}
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    for out in outputs:
        assert names <= set(out), names - set(out)
        assert 'stamp_ns' in out
    assert [o['stamp_ns'] for o in outputs] == [r['stamp_ns'] for r in rows]
    assert outputs[10]['driving_condition'] == cond.INVALID_INPUT and not outputs[10]['mu_valid']


def test_lateral_branch_estimates_cornering_stiffness():
    v = VehicleParameters()
    c_alpha, ratio, speed = 10.0, 1.3, 20.0
    K = (1 - 1 / ratio) / (v.gravity * c_alpha)
    rng = np.random.default_rng(0)
    est = VehicleDynamicsEstimator.from_params({'rear_cornering_stiffness_ratio': ratio})
    lateral = []
    for k in range(600):
        ay = 2.0 + 1.0 * math.sin(k / 100)
        yaw = ay / speed
        steer = yaw * (v.wheelbase + K * speed ** 2) / speed
        w_r = speed / v.wheel_radius
        sample = dict(stamp_ns=1_000_000_000 + k * 10_000_000, wheel_speed=np.full(4, w_r) + rng.normal(0, 0.03, 4),
                      driveshaft_torque=30.0, steering_angle=steer + rng.normal(0, 0.001),
                      yaw_rate=yaw + rng.normal(0, 0.005), longitudinal_acceleration=0.0,
                      lateral_acceleration=ay + rng.normal(0, 0.05), brake_active=False)
        lateral += [o for o in est.process(sample) if o['source'] == SOURCE_LATERAL]
    assert len(lateral) > 500
    assert lateral[-1]['slip_stiffness'] == pytest.approx(c_alpha, rel=0.15)
    assert abs(lateral[-1]['yaw_rate_error']) < 0.02
    assert not any(o['mu_valid'] for o in lateral)      # no saturation, no mu_lat claimed


def test_lateral_mu_names_its_saturated_stretch():
    v = VehicleParameters()
    K = (1 - 1 / 1.3) / (v.gravity * 15.0)
    speed, saturation_from = 20.0, 300
    est = VehicleDynamicsEstimator.from_params(None)
    lateral = []
    for k in range(400):
        ay = 2.0 if k < saturation_from else 6.0
        steer = ay / speed * (v.wheelbase + K * speed ** 2) / speed
        yaw = ay / speed if k < saturation_from else 0.4 * ay / speed     # the front axle slides
        sample = dict(stamp_ns=1_000_000_000 + k * 10_000_000, wheel_speed=np.full(4, speed / v.wheel_radius),
                      driveshaft_torque=30.0, steering_angle=steer, yaw_rate=yaw, longitudinal_acceleration=0.0,
                      lateral_acceleration=ay, brake_active=False)
        lateral += [o for o in est.process(sample) if o['source'] == SOURCE_LATERAL]
    (claimed,) = [o for o in lateral if o['mu_valid']]
    assert claimed['mu'] == pytest.approx(6.0 / v.gravity)
    assert claimed['excitation_start_ns'] == 1_000_000_000 + saturation_from * 10_000_000
    assert claimed['excitation_end_ns'] == claimed['stamp_ns']
    assert claimed['stamp_ns'] - claimed['excitation_start_ns'] >= PARAMETERS['lateral_saturation_time'].default * 1e9
    assert all(o['excitation_start_ns'] == o['excitation_end_ns'] == 0 for o in lateral if not o['mu_valid'])


# --- bad input -------------------------------------------------------------------------------------

def base_sample(k, **changes):
    sample = dict(stamp_ns=1_000_000_000 + k * 10_000_000, wheel_speed=np.full(4, 40.0), driveshaft_torque=100.0,
                  steering_angle=0.0, yaw_rate=0.0, longitudinal_acceleration=0.2, lateral_acceleration=0.0,
                  brake_active=False)
    sample.update(changes)
    return sample


def test_standstill_and_crawling_give_no_slip_and_no_crash():
    est = VehicleDynamicsEstimator.from_params(None)
    for k in range(50):
        w = 0.0 if k < 25 else 3.0      # standstill, then 0.9 m/s crawling
        out = est.process(base_sample(k, wheel_speed=np.full(4, w)))[0]
        assert out['driving_condition'] == cond.STANDSTILL
        assert math.isnan(out['slip']) and not out['mu_valid']
        assert math.isfinite(out['normalized_force'])
    assert est.counters['condition_standstill'] == 50


@pytest.mark.parametrize('change, reason', [
    ({'driveshaft_torque': float('nan')}, 'nan_torque'),
    ({'wheel_speed': np.array([40.0, float('nan'), 40.0, 40.0])}, 'nan_wheel_speed'),
    ({'yaw_rate': float('nan')}, 'nan_steering_or_yaw'),
    ({'wheel_speed': np.array([40.0, 40.0, 55.0, 40.0])}, 'wheel_speed_spike'),
    ({'wheel_speed': [1.0, 2.0]}, 'malformed'),
    ({'driveshaft_torque': 'x'}, 'malformed'),
])
def test_bad_samples_are_rejected_counted_and_harmless(change, reason):
    est = VehicleDynamicsEstimator.from_params(None)
    for k in range(20):
        est.process(base_sample(k))
    out = est.process(base_sample(20, **change))
    assert len(out) == 1 and out[0]['driving_condition'] == cond.INVALID_INPUT and not out[0]['mu_valid']
    assert est.counters[f'rejected_{reason}'] == 1
    follow = est.process(base_sample(21))[0]
    assert follow['driving_condition'] != cond.INVALID_INPUT
    assert follow['ground_speed'] == pytest.approx(40.0 * 0.31, rel=0.01)


def test_stamps_going_backwards_are_rejected():
    est = VehicleDynamicsEstimator.from_params(None)
    for k in range(10):
        est.process(base_sample(k))
    assert est.process(base_sample(5))[0]['driving_condition'] == cond.INVALID_INPUT
    assert est.process(base_sample(9))[0]['driving_condition'] == cond.INVALID_INPUT   # duplicate
    assert est.counters['rejected_stamp_not_increasing'] == 2
    assert est.process(base_sample(10))[0]['driving_condition'] != cond.INVALID_INPUT


def test_a_real_wheel_speed_step_is_accepted_after_a_few_samples():
    est = VehicleDynamicsEstimator.from_params(None)
    for k in range(10):
        est.process(base_sample(k))
    conditions = [est.process(base_sample(10 + k, wheel_speed=np.full(4, 60.0)))[0]['driving_condition']
                  for k in range(8)]
    n = PARAMETERS['spike_reset_samples'].default
    assert conditions[:n - 1] == [cond.INVALID_INPUT] * (n - 1)
    assert cond.INVALID_INPUT not in conditions[n - 1:]


# --- parameters -----------------------------------------------------------------------------------

def test_parameters_refuse_bad_values_naming_them():
    with pytest.raises(ValueError, match='vehicle.mass'):
        VehicleDynamicsEstimator.from_params({'vehicle.mass': -5.0})
    with pytest.raises(ValueError, match='no_such'):
        VehicleDynamicsEstimator.from_params({'no_such': 1.0})
    with pytest.raises(ValueError, match='fit_window_samples'):
        VehicleDynamicsEstimator.from_params({'fit_window_samples': 'many'})
    with pytest.raises(ValueError, match='cg_to_front_axle'):
        VehicleDynamicsEstimator.from_params({'vehicle.cg_to_front_axle': 3.0})


def test_default_yaml_is_the_parameter_table(tmp_path):
    assert resolve(load_params_file(PKG / 'config' / 'default.yaml')) == defaults()
    custom = tmp_path / 'p.yaml'
    custom.write_text('estimator_node:\n  ros__parameters:\n    vehicle:\n      mass: 1800.0\n'
                      'classifier_node:\n  ros__parameters:\n    vehicle:\n      mass: 900.0\n')
    assert resolve(load_params_file(custom))['vehicle.mass'] == 1800.0   # other nodes' sections ignored
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [1, 2\n')
    with pytest.raises(ValueError, match='YAML'):
        load_params_file(bad)


def test_parameters_doc_lists_every_parameter():
    doc = (ROOT / 'docs' / 'parameters.md').read_text()
    missing = [n for n in PARAMETERS if not re.search(rf'^\| `{re.escape(n)}` \|', doc, re.MULTILINE)]
    assert not missing


def test_mu_errors_judge_a_valid_mu_on_the_road_of_its_excitation():
    from vehicle_dynamics_estimator.truth import mu_errors
    truth_stamps = [0, 100, 200, 300]          # dry 1.25 until 200, then ice 0.1
    truth_mu = [1.25, 1.25, 0.1, 0.1]
    # a dry fit completed on ice: its excitation [50, 150] was on dry -> no overestimate
    # a fit with a span straddling the change [150, 250]: highest truth 1.25 -> no overestimate
    # a 0.5 claimed on ice inside [210, 290]: overestimate 0.4; no span: judged at its stamp
    err, excess = mu_errors([1.2, 1.2, 0.5, 0.5], [250, 260, 295, 295], [50, 150, 210, 0], [150, 250, 290, 0],
                            truth_stamps, truth_mu)
    np.testing.assert_allclose(err, [-0.05, 1.1, 0.4, 0.4])   # the middle of [150, 250] is on ice
    np.testing.assert_allclose(excess, [-0.05, -0.05, 0.4, 0.4])


def test_brush_fit_jacobian_is_exact_and_the_fit_reaches_its_own_minimum():
    """The residual weights depend on (mu, C, delta): the Jacobian includes their derivative
    (central differences agree), so the fit stops where no small step lowers its cost."""
    from vehicle_dynamics_estimator.brush_fit import BrushCost, fit_brush
    rng = np.random.default_rng(4)
    slip = np.concatenate([rng.uniform(0.0, 0.01, 150), rng.uniform(0.01, 0.045, 150)])
    force = brush_force(slip, 0.75, 30.0, 0.0005) + rng.normal(0.0, 0.004, slip.size)
    slip_noise = np.full(slip.size, 0.002)
    slip = slip + rng.normal(0.0, 0.002, slip.size)
    cost = BrushCost(slip, force, slip_noise ** 2, np.full(slip.size, 0.004 ** 2), 0.0, 0.001)
    theta = np.array([0.8, 25.0, 0.0003])
    numeric = np.column_stack([(cost.residuals(theta + h) - cost.residuals(theta - h)) / (2 * h[j])
                               for j, h in enumerate(np.diag([1e-6, 1e-4, 1e-8]))])
    np.testing.assert_allclose(cost.jacobian(theta), numeric, rtol=1e-4, atol=1e-6)
    fit = fit_brush(slip, force, slip_noise, 0.004, 0.0, 0.001, 2.0, 0.07)
    best = float(np.sum(cost.residuals((fit.mu, fit.stiffness, fit.offset)) ** 2))
    for step in ([1e-3, 0, 0], [-1e-3, 0, 0], [0, 0.05, 0], [0, -0.05, 0], [0, 0, 1e-5], [0, 0, -1e-5]):
        moved = np.array([fit.mu, fit.stiffness, fit.offset]) + step
        assert float(np.sum(cost.residuals(moved) ** 2)) >= best - 1e-6
    assert fit.identifiable and abs(fit.mu - 0.75) < 0.05


@pytest.mark.parametrize('seed', [0, 1])
def test_every_excitation_episode_without_a_valid_mu_publishes_a_lower_bound(seed):
    """Utilisations 0.1-0.2 of mu 1.25 identify no mu, but each episode proves mu >= ~its peak
    force: one bound per episode, below the truth, within the noise margin of the peak."""
    utilisations = (0.1, 0.2, 0.2, 0.15)
    rows = traction_drive(np.random.default_rng(seed), mu=1.25, stiffness=25.0,
                          utilisations=utilisations, ratio=1.004)
    est = VehicleDynamicsEstimator.from_params(None)
    outputs = run(est, rows)
    bounds = [o for o in outputs if o['mu_lower_bound_valid']]
    assert valid_mu(outputs) == []
    assert len(bounds) == est.counters['lower_bounds'] >= 2
    for o in bounds:
        assert 0.0 < o['mu_lower_bound'] <= 1.25
        assert 0 < o['excitation_start_ns'] <= o['excitation_end_ns'] <= o['stamp_ns']
    top = max(o['mu_lower_bound'] for o in bounds)
    assert 0.8 * 0.2 * 1.25 <= top <= 0.2 * 1.25 + 0.02


def test_an_ill_posed_window_is_a_counted_invalid_fit_not_an_exception():
    n = 80
    for slip, force in [(np.full(n, np.nan), np.linspace(0.0, 0.5, n)),
                        (np.linspace(0.0, 0.05, n), np.full(n, np.inf)),
                        (np.linspace(0.0, 0.05, 3), np.linspace(0.0, 0.3, 3))]:
        fit = fit_brush(slip, force, np.full(slip.size, 0.002), 0.004, 0.0, 0.001, 2.0, 0.1)
        assert not fit.identifiable and fit.reason == 'failed' and fit.mu_variance == float('inf')


# --- a fit's result due a fixed data time after its window closed (pending_fit.py) -------------

def _fit_outputs(delay: float, idle_slices: int = 0, seed: int = 1, epoch_ns: int = 0):
    """A drive's longitudinal outputs at ``fit_result_delay`` = delay; ``idle_slices`` slices of
    the pending fit computed after every sample, as the node's idle time would; ``epoch_ns`` added
    to every stamp."""
    rows = traction_drive(np.random.default_rng(seed), utilisations=(0.8, 0.85, 0.9, 0.15, 0.2),
                          ratio=1.004, hold=1.0, cruise=1.5)
    for row in rows:
        row['stamp_ns'] += epoch_ns
    est = VehicleDynamicsEstimator.from_params({'fit_result_delay': delay})
    outputs, ahead = [], 0
    for row in rows:
        outputs.extend(o for o in est.process(row) if o['source'] == SOURCE_LONGITUDINAL)
        if idle_slices:
            ahead += int(est.pending is not None and not est.pending.computed and est.pending.due_ns > row['stamp_ns'])
            est.advance_pending_fit(idle_slices)
    return est, outputs, ahead


# stamps from 1 s, and from an epoch like a recorded drive's (1.7e9 s), where float seconds
# would round t + 0.25 past the sample stamped exactly 0.25 s later
@pytest.mark.parametrize('epoch_ns', [0, 1_699_999_999_000_000_000])
def test_a_fit_result_is_applied_its_delay_after_the_window_closed_with_the_same_numbers(epoch_ns):
    at_once, now, _ = _fit_outputs(0.0, epoch_ns=epoch_ns)
    later, delayed, _ = _fit_outputs(0.25, epoch_ns=epoch_ns)
    stamps = np.array([o['stamp_ns'] for o in now])
    valid_now = [o for o in now if o['mu_valid']]
    valid_later = [o for o in delayed if o['mu_valid']]
    assert len(valid_now) >= 3 and len(valid_later) == len(valid_now)
    assert at_once.counters['fits'] == later.counters['fits'] and at_once.counters['fits_valid'] == len(valid_now)
    for a, b in zip(valid_now, valid_later):
        # the same fit, bit for bit, named by the same data, on the first sample 0.25 s later
        assert (a['mu'], a['mu_variance'], a['excitation_start_ns'], a['excitation_end_ns']) == (
            b['mu'], b['mu_variance'], b['excitation_start_ns'], b['excitation_end_ns'])
        assert b['stamp_ns'] == stamps[np.searchsorted(stamps, a['stamp_ns'] + 0.25e9)]
    # the bounds of the episodes without a valid mu: the same ones, none lost to the delay
    bounds = [(o['mu_lower_bound'], o['excitation_start_ns'], o['excitation_end_ns']) for o in now if o['mu_lower_bound_valid']]
    assert len(bounds) >= 1
    assert bounds == [(o['mu_lower_bound'], o['excitation_start_ns'], o['excitation_end_ns'])
                      for o in delayed if o['mu_lower_bound_valid']]
    assert (at_once.counters['lower_bounds'], at_once.counters['lower_bounds_superseded']) == (
        later.counters['lower_bounds'], later.counters['lower_bounds_superseded'])


def test_a_pending_fit_computed_in_idle_slices_gives_the_same_outputs():
    _, plain, _ = _fit_outputs(0.25)
    est, sliced, ahead = _fit_outputs(0.25, idle_slices=1)
    assert ahead > 10                   # slices were computed on samples before the results were due
    assert sliced == plain              # every field of every output, bit for bit (NaN-free fields compared)


def test_a_pending_fit_that_raises_in_a_slice_raises_at_its_due_time():
    from vehicle_dynamics_estimator.pending_fit import PendingFit

    def failing():
        yield
        raise ArithmeticError('slice 2')
    pending = PendingFit(failing(), 1_000_000_000, 1_250_000_000, (0, 0), 0.0)
    assert pending.advance(1) and not pending.advance(1)       # computed: the error is kept
    assert not pending.due(1_249_999_999) and pending.due(1_250_000_000)
    assert pending.due(500_000_000)                            # (time went back: due)
    with pytest.raises(ArithmeticError, match='slice 2'):
        pending.finish()


def test_the_brush_fit_in_slices_is_the_fit_at_once():
    from vehicle_dynamics_estimator.brush_fit import fit_brush_steps
    from vehicle_dynamics_estimator.stepwise import SlicedTask
    rng = np.random.default_rng(4)
    slip = np.concatenate([rng.uniform(0.0, 0.002, 200), np.linspace(0.0, 0.06, 300)])
    force = brush_force(slip, 0.9, 22.0) + rng.normal(0, 0.004, slip.size)
    args = (slip + rng.normal(0, 0.0005, slip.size), force, np.full(slip.size, 0.0005),
            np.full(slip.size, 0.004), 0.0, 0.001, 2.0, 0.005)
    task = SlicedTask(fit_brush_steps(*args))
    while not task.advance(1):
        pass
    assert task.units >= 10                      # grid rows, fit iterations, profile refits
    assert task.result == fit_brush(*args) and task.result.identifiable


def test_bounds_held_for_a_fit_that_raises_are_published_not_lost():
    from vehicle_dynamics_estimator.pending_fit import PendingFit

    def failing():
        yield
        raise FloatingPointError('bad window')
    est = VehicleDynamicsEstimator.from_params({'fit_result_delay': 0.25})
    est.pending = PendingFit(failing(), 1_000_000_000, 1_250_000_000, (0, 0), 0.0)
    held = object()
    est.pending.held_bounds.append(held)
    with pytest.raises(FloatingPointError):
        est._apply_fit()
    assert est.pending is None and list(est.ready_bounds) == [held]
