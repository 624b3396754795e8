"""Benchmark (not a test; prints figures): a car heavier or lighter than configured,
a torque signal a few per cent off, through `friction_fusion offline` + `evaluate`.

usage: tools/bench.sh mass [--before] [--seeds 0,1,2,3,4] [--cases 1725x1.0,1875x1.05,...]

Per case (simulated vehicle mass [kg] x torque-signal gain; the estimator is configured with its
default 1500 kg) and seed: the `paper` scenario with `vehicle.mass` and `car.torque_signal_gain`
set is simulated, the classifier trained once on bags/calibration, `friction_fusion offline`
(defaults, --seed S) and `friction_fusion evaluate --json` run. One JSON line per drive:
  m_err_60s   effective mass error (published effective_mass / (mass x gain) - 1) at 60 s
  valid, medae, max_over   valid mu, median |error|, largest overestimate (vehicle_dynamics.truth rules)
  q_above     fraction of road measurements whose lower quantile is above the true mu
  rmse        mu RMSE of the road under the car
then one summary line per case (worst over its seeds). --before runs with
effective_mass_prior_std 0: the configured mass taken as exact, which is main's estimator before
the on-line mass (same F_norm and mu variances, bit for bit).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
RUN = str(ROOT / 'run')
CASES = '1350x0.95,1350x1.05,1725x1.0,1875x0.95,1875x1.05,1500x1.0'


def run(*args) -> dict:
    p = subprocess.run([RUN, *map(str, args)], capture_output=True, text=True)
    if p.returncode:
        raise SystemExit(f'{" ".join(map(str, args))}: {p.stderr.strip()}')
    return json.loads(p.stdout.strip().splitlines()[-1])


def tyre_figures(in_bag: Path, out_bag: Path, true_mass: float) -> dict:
    from friction_fusion.evaluation.metrics import read_truth
    from friction_io.bag import read_bag
    from vehicle_dynamics_estimator.truth import mu_errors
    truth = read_truth(in_bag)
    t0 = None
    mass_60 = np.nan
    valid = ([], [], [], [])
    for m in read_bag(out_bag, ['/friction/tyre']):
        t0 = m.stamp_ns if t0 is None else t0
        if np.isnan(mass_60) and m.stamp_ns - t0 >= 60_000_000_000:
            mass_60 = m.msg.effective_mass
        if m.msg.mu_valid:
            for column, value in zip(valid, (m.msg.mu, m.stamp_ns, m.msg.excitation_start_ns,
                                             m.msg.excitation_end_ns)):
                column.append(value)
    err, excess = mu_errors(*valid, truth.stamp_ns, truth.mu)
    return {'m_err_60s': round(float(mass_60 / true_mass - 1.0), 4), 'valid': int(err.size),
            'medae': round(float(np.median(np.abs(err))), 4) if err.size else None,
            'max_over': round(float(excess.max()), 4) if err.size else None}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--before', action='store_true', help='configured mass taken as exact (main)')
    parser.add_argument('--seeds', default='0,1,2,3,4')
    parser.add_argument('--cases', default=CASES, help='MASSxGAIN,... (simulated car)')
    parser.add_argument('--work', default=os.environ.get('BENCH_OUT', '/tmp/friction_bench') + '/mass')
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    params = work / 'params.yaml'
    if not params.exists():
        run('road_classifier', 'train', ROOT / 'bags' / 'calibration', '-o', params)
    run_params = params
    if args.before:
        run_params = work / 'params_before.yaml'
        run_params.write_text(params.read_text() + '\nestimator_node:\n  ros__parameters:\n'
                              '    effective_mass_prior_std: 0.0\n')
    label = 'before' if args.before else 'after'
    for case in args.cases.split(','):
        mass, gain = (float(v) for v in case.split('x'))
        rows = []
        for seed in (int(s) for s in args.seeds.split(',')):
            d = work / f'{label}_{case}_{seed}'
            shutil.rmtree(d, ignore_errors=True)
            d.mkdir()
            scenario = yaml.safe_load((ROOT / 'src/friction_fusion/friction_fusion/sim/scenarios/paper.yaml').read_text())
            scenario['vehicle'] = {'mass': mass}
            scenario['car'] = {'torque_signal_gain': gain}
            (d / 'scenario.yaml').write_text(yaml.safe_dump(scenario))
            run('friction_fusion', 'simulate', '--scenario', d / 'scenario.yaml', '--seed', seed, '-o', d / 'in')
            run('friction_fusion', 'offline', d / 'in', '-o', d / 'out', '--seed', seed, '--params', run_params)
            ev = run('friction_fusion', 'evaluate', d / 'in', d / 'out', '--json')
            row = {'run': label, 'mass': mass, 'gain': gain, 'seed': seed,
                   **tyre_figures(d / 'in', d / 'out', mass * gain),
                   'q_above': round(ev['friction']['quantile_above_truth_fraction'], 4),
                   'rmse': round(ev['friction']['rmse'], 4)}
            rows.append(row)
            print(json.dumps(row), flush=True)
            shutil.rmtree(d / 'in')
            shutil.rmtree(d / 'out')

        def worst(key, f=max):
            values = [r[key] for r in rows if r[key] is not None]
            return f(values) if values else None
        print(json.dumps({'run': label, 'case': case, 'drives': len(rows),
                          'max_abs_m_err_60s': worst('m_err_60s', lambda v: max(map(abs, v))),
                          'max_medae': worst('medae'), 'max_over': worst('max_over'),
                          'max_q_above': worst('q_above'), 'mean_rmse': round(float(np.mean([r['rmse'] for r in rows])), 4),
                          'valid_mu': sum(r['valid'] for r in rows)}), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
