"""Honest-friction benchmark: figures of the friction output over the bundled drives,
the unseen-drive scenarios and the Magic-Formula-with-curves drive, per seed. Not a test.

usage: tools/bench/bench_friction.py [--seeds 0,1,2,3,4] [--drives paper,calibration,...]
       [--run PATH/run] [--sim-run PATH/run] [--work DIR]

Per drive and seed: simulate (scenario drives; the drive's seed = the seed, a calibration drive
1000 + seed trained with `road_classifier train` where the scenario has one), `friction_fusion
offline --seed S --particles 100`, then from the bags:
  q_above   fraction of road measurements whose mu_lower_quantile exceeds the true mu
  rmse      RMSE of mu (road under the car) over the whole drive
  valid, med_err, max_excess   valid mu: count, median |error|, largest excess over the truth
  q_dry_final  (bags/paper) dry tarmac's final lower quantile
One JSON row per run, then a summary row per drive (worst over seeds). ``--run`` picks the
workspace whose estimator and fusion are measured (e.g. a copy of main for the "before"),
``--sim-run`` the one that simulates (the Magic Formula tyre exists only in the new simulator).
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

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'test' / 'scenarios'
DRIVES = ('paper', 'calibration', 'shifted', 'noisy', 'long_changes', 'five_surfaces', 'magic_formula_curves')
FIVE_NAMES = 'dry_tarmac,wet_tarmac,snow,ice,gravel'


def run(exe, *args):
    proc = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
    if proc.returncode:
        raise SystemExit(f'{" ".join(map(str, args))}: {proc.stderr.strip()[-2000:]}')
    return proc.stdout


def prepare(drive, seed, work, sim_run):
    """(input bag, extra offline args) of one drive and seed."""
    if (ROOT / 'bags' / drive).is_dir():
        return ROOT / 'bags' / drive, []
    d = work / f'{drive}_{seed}'
    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    run(sim_run, 'friction_fusion', 'simulate', '--scenario', SCENARIOS / f'{drive}.yaml', '--seed', seed,
        '-o', d / 'in')
    extra = []
    calibration = SCENARIOS / f'{drive}_calibration.yaml'
    if calibration.exists():
        run(sim_run, 'friction_fusion', 'simulate', '--scenario', calibration, '--seed', 1000 + seed,
            '-o', d / 'cal')
        names = ['--type-names', FIVE_NAMES] if drive == 'five_surfaces' else []
        run(sim_run, 'road_classifier', 'train', d / 'cal', '-o', d / 'P.yaml', *names)
        text = (d / 'P.yaml').read_text()
        estimator = SCENARIOS / f'{drive}_estimator.yaml'
        if estimator.exists():
            text += '\n' + estimator.read_text()
        (d / 'Pc.yaml').write_text(text)
        extra = ['--params', d / 'Pc.yaml']
    return d / 'in', extra


def figures(in_bag, out_bag):
    from friction_fusion.evaluation.metrics import read_outputs, read_truth, vehicle_dynamics_figures
    from friction_io.bag import read_bag
    from vehicle_dynamics_estimator.truth import mu_errors
    truth = read_truth(in_bag)
    out = read_outputs(out_bag)
    index = {int(s): i for i, s in enumerate(truth.stamp_ns)}
    stamps = np.asarray(out.estimate_stamp, dtype=np.int64)
    matched = np.array([index.get(int(s), -1) for s in stamps])
    ok = matched >= 0
    true_mu = truth.mu[matched[ok]]
    mu = np.asarray(out.estimate_mu)[ok]
    q = np.asarray(out.estimate_q)[ok]
    valid = np.asarray(out.tyre_valid, dtype=bool)
    span = np.asarray(out.tyre_span, dtype=np.int64).reshape(-1, 2)[valid]
    err, excess = mu_errors(np.asarray(out.tyre_mu, dtype=float)[valid],
                            np.asarray(out.tyre_stamp, dtype=np.int64)[valid], span[:, 0], span[:, 1],
                            truth.stamp_ns, truth.mu)
    final_q = None
    for m in read_bag(out_bag, ['/friction/estimate']):
        final_q = list(m.msg.type_mu_lower_quantile)
    row = {'estimates': int(ok.sum()),
           'q_above': round(float(np.mean(q > true_mu)), 4),
           'q_nonfinite': int(np.sum(~np.isfinite(q))),
           'rmse': round(float(np.sqrt(np.mean((mu - true_mu) ** 2))), 4),
           'valid': int(valid.sum()),
           'med_err': round(float(np.median(np.abs(err))), 4) if err.size else None,
           'max_excess': round(float(np.max(excess)), 4) if excess.size else None,
           'q_dry_final': round(final_q[0], 3) if final_q else None}
    vd = vehicle_dynamics_figures(truth, out)
    row['valid_lateral'] = vd.get('valid_lateral')
    return row


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='0,1,2,3,4')
    parser.add_argument('--drives', default=','.join(DRIVES))
    parser.add_argument('--run', default=str(ROOT / 'run'), help='workspace run script measured')
    parser.add_argument('--sim-run', default=str(ROOT / 'run'), help='workspace run script that simulates')
    parser.add_argument('--work', default=os.environ.get('BENCH_OUT', '/tmp/bench_friction'))
    parser.add_argument('--particles', type=int, default=100)
    args = parser.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for drive in args.drives.split(','):
        for seed in (int(s) for s in args.seeds.split(',')):
            in_bag, extra = prepare(drive, seed, work, args.sim_run)
            out_bag = work / f'{drive}_{seed}_out'
            shutil.rmtree(out_bag, ignore_errors=True)
            summary = json.loads(run(args.run, 'friction_fusion', 'offline', in_bag, '-o', out_bag, '--seed', seed,
                                     '--particles', args.particles, *extra).strip().splitlines()[-1])
            row = {'drive': drive, 'seed': seed, **figures(in_bag, out_bag),
                   'seconds': summary.get('seconds', {}).get('total')}
            rows.append(row)
            print(json.dumps(row), flush=True)
    for drive in args.drives.split(','):
        mine = [r for r in rows if r['drive'] == drive]
        valid_err = [r['med_err'] for r in mine if r['med_err'] is not None]
        excess = [r['max_excess'] for r in mine if r['max_excess'] is not None]
        print(json.dumps({'summary': drive, 'worst_q_above': max(r['q_above'] for r in mine),
                          'worst_rmse': max(r['rmse'] for r in mine),
                          'worst_med_err': max(valid_err) if valid_err else None,
                          'worst_excess': max(excess) if excess else None,
                          'q_dry_final': [r['q_dry_final'] for r in mine] if drive == 'paper' else None}),
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
