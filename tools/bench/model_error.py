"""Measure the estimator's model error: valid mu against truth on tyres and vehicle
parameters the estimator does not assume. Not a test; prints one JSON row per case and a summary.

usage: tools/bench/model_error.py [--seeds 0,1,2] [--floor 0.0] [--relative 0.05]

Cases: the Magic-Formula-with-curves scenario (test/scenarios/magic_formula_curves.yaml) and the
brush-tyre `paper` scenario, each with the estimator's vehicle mass right, 5 % low and 5 % high.
Per valid mu: relative error e = mu / truth - 1 (truth mid-excitation) and the fit's own relative
std s (variance without the floor: run with --floor 0). The floor f is chosen so that the
standardised errors e / sqrt(s^2 + f^2) have unit RMS over all cases (printed as floor_unit_rms),
and the largest |e| / sqrt(s^2 + f^2) is printed for it.

Low friction is not covered by a relative floor alone: on the Magic Formula ice tyre (mu 0.12)
fits read 0.011-0.023 high with a fit std of 0.005, whatever their share of mu. So the absolute
error e_abs = mu - truth is also standardised by the fit's std s_abs, the relative floor
``--relative`` (mu_model_error_relative) and an absolute floor a (mu_model_error_absolute):
z = e_abs / sqrt(s_abs^2 + (r mu)^2 + a^2). ``absolute_floor_for_quantile`` is the smallest a
for which no valid mu lies above the truth by more than 1.645 z (each fit's own 5 % lower
quantile below the truth: what the braking system reads), and ``z_over_max_at_floors`` the
largest overestimate's z with the configured pair.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

ROOT = Path(__file__).resolve().parents[2]


def run_case(scenario_name, seed, mass_factor, floor):
    from friction_fusion.sim import load_scenario, simulate_drive
    from friction_fusion.sim.drive import chassis_fields
    from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
    from vehicle_dynamics_estimator.truth import mu_errors
    scenario = load_scenario(scenario_name)
    drive = simulate_drive(scenario, seed=seed)
    params = {'mu_model_error_relative': floor, 'mu_model_error_absolute': 0.0,
              'vehicle.mass': scenario.vehicle.mass * mass_factor}
    est = VehicleDynamicsEstimator.from_params(params)
    mu, var, stamp, start, end = [], [], [], [], []
    for k in range(len(drive.chassis_stamp_ns)):
        sample = {**chassis_fields(drive, k), 'stamp_ns': int(drive.chassis_stamp_ns[k])}
        for o in est.process(sample):
            if o['mu_valid'] and o['source'] == 0:
                mu.append(o['mu']); var.append(o['mu_variance']); stamp.append(o['stamp_ns'])
                start.append(o['excitation_start_ns']); end.append(o['excitation_end_ns'])
    truth_stamp = drive.chassis_stamp_ns
    err, _ = mu_errors(mu, stamp, start, end, truth_stamp, drive.true_mu)
    mu = np.asarray(mu)
    truth = mu - err
    return err / truth, np.sqrt(np.asarray(var)) / np.maximum(mu, 1e-9), est.counters, mu, np.asarray(err)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='0,1,2')
    parser.add_argument('--floor', type=float, default=0.0, help='mu_model_error_relative of the runs')
    parser.add_argument('--relative', type=float, default=0.05,
                        help='relative floor with which the absolute floor is chosen (default %(default)s)')
    args = parser.parse_args(argv)
    rel_err, rel_std, mus, abs_err = [], [], [], []
    for scenario in (str(ROOT / 'test' / 'scenarios' / 'magic_formula_curves.yaml'), 'paper'):
        for mass_factor in (1.0, 0.95, 1.05):
            for seed in (int(s) for s in args.seeds.split(',')):
                e, s, counters, mu, err = run_case(scenario, seed, mass_factor, args.floor)
                rel_err.append(e)
                rel_std.append(s)
                mus.append(mu)
                abs_err.append(err)
                print(json.dumps({'scenario': Path(scenario).stem, 'mass_factor': mass_factor, 'seed': seed,
                                  'valid': int(e.size), 'fits': counters['fits'],
                                  'rel_err_median': round(float(np.median(e)), 4) if e.size else None,
                                  'rel_err_max': round(float(np.max(e)), 4) if e.size else None,
                                  'rel_err_min': round(float(np.min(e)), 4) if e.size else None,
                                  'rel_std_median': round(float(np.median(s)), 4) if s.size else None,
                                  'lower_bounds': counters['lower_bounds']}), flush=True)
    e, s = np.concatenate(rel_err), np.concatenate(rel_std)
    summary = {'valid': int(e.size), 'rel_err_rms': round(float(np.sqrt(np.mean(e ** 2))), 4),
               'rel_err_abs_max': round(float(np.max(np.abs(e))), 4),
               'z_rms_without_floor': round(float(np.sqrt(np.mean((e / s) ** 2))), 2)}
    if e.size and summary['z_rms_without_floor'] > 1.0:
        floor = brentq(lambda f: np.mean(e ** 2 / (s ** 2 + f ** 2)) - 1.0, 0.0, 1.0)
        summary['floor_unit_rms'] = round(float(floor), 4)
        summary['z_abs_max_at_floor'] = round(float(np.max(np.abs(e) / np.sqrt(s ** 2 + floor ** 2))), 2)
    mu, err = np.concatenate(mus), np.concatenate(abs_err)
    fit_var = (s * mu) ** 2                                   # the fit's own (and the mass's) variance
    def worst_over(a):
        return float(np.max(err / np.sqrt(fit_var + (args.relative * mu) ** 2 + a * a)))
    summary['relative'] = args.relative
    summary['z_over_max_without_absolute'] = round(worst_over(0.0), 2)
    if worst_over(0.0) > 1.645:
        floor = brentq(lambda a: worst_over(a) - 1.645, 0.0, 1.0)
        summary['absolute_floor_for_quantile'] = round(float(floor), 4)
    worst = int(np.argmax(err / np.sqrt(fit_var + (args.relative * mu) ** 2)))
    summary['worst_overestimate'] = {'mu': round(float(mu[worst]), 4),
                                     'truth': round(float(mu[worst] - err[worst]), 4),
                                     'fit_std': round(float(np.sqrt(fit_var[worst])), 4)}
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
