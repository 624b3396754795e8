"""Evidence that may be wrong: CAN faults during excitation on ice and snow (prints figures).

    python tools/bench/evidence_faults.py [--seeds 0 1 2 3 4] [--root CHECKOUT] [--particles 100]

Per scenario of test/scenarios (can_faults.yaml: the paper-like drive with 8 CAN gaps, a stuck
wheel-speed sensor twice for 8 s, 40 torque spikes of +-2000 N m and a torque offset, all during
excitation on ice and snow; can_faults_combined.yaml: the same over 12 minutes with Magic Formula
tyres, curves, a heavier car, a noisier road sensor and clutter; and each without its faults) and
seed: simulate with this checkout, run ``friction_fusion offline`` of ``--root`` (default this
checkout: pass another checkout to measure its code on the same drives), bundled parameters,
classifier seed = drive seed, and print honesty figures (friction_fusion.evaluation.honesty): the share of
road measurements whose lower quantile is above the true mu (goal <= 1 % in every seed of the
fault drives), its largest excess after a surface's first valid mu (goal <= 0.05), the median
distance of the quantile below the truth after it (goal: on a fault drive at most 0.02 more than
on the same drive without its faults), the valid mu's median |error| (goal <= 0.02) and largest
overestimate (goal <= 0.1), and the share of lower bounds above the truth (what the fusion's
``bound_outlier_probability`` is chosen from).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ('can_faults', 'can_faults_none', 'can_faults_combined', 'can_faults_combined_none')


def run(root: Path, *args) -> None:
    done = subprocess.run([str(root / 'run'), *map(str, args)], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f'{" ".join(map(str, args))}: {done.stderr.strip()}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2, 3, 4])
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS),
                        help='names of test/scenarios files or bundled scenarios (paper, calibration, winter)')
    parser.add_argument('--root', type=Path, default=ROOT, help='checkout whose offline runs the drives')
    parser.add_argument('--particles', type=int, default=100)
    parser.add_argument('--json', action='store_true', help='one JSON row per drive instead of the table')
    args = parser.parse_args(argv)
    from friction_fusion.evaluation.honesty import honesty_figures, read_run
    rows = []
    with tempfile.TemporaryDirectory(prefix='evidence_faults_') as work:
        for name in args.scenarios:
            for seed in args.seeds:
                d = Path(work) / f'{name}_{seed}'
                d.mkdir()
                scenario = ROOT / 'test' / 'scenarios' / f'{name}.yaml'
                run(ROOT, 'friction_fusion', 'simulate', '--scenario', scenario if scenario.exists() else name,
                    '--seed', seed, '-o', d / 'in')
                run(args.root, 'friction_fusion', 'offline', d / 'in', '-o', d / 'out', '--seed', seed,
                    '--particles', args.particles)
                figures = honesty_figures(read_run(d / 'in', d / 'out'))
                row = {'scenario': name, 'seed': seed, **figures}
                rows.append(row)
                if args.json:
                    print(json.dumps(row), flush=True)
                else:
                    print(_line(row), flush=True)
    if not args.json:
        print(_summary(rows))
    return 0


def _fmt(value, digits=3):
    return '-' if value is None else f'{value:.{digits}f}'


def _line(row: dict) -> str:
    ice = row['per_surface'].get(4, {})
    return (f"{row['scenario']:<26} seed {row['seed']}: RMSE {_fmt(row['rmse'])}, above {100 * row['above_fraction']:5.2f} % "
            f"(ice {100 * ice.get('above_fraction', 0.0):5.1f} %), max excess {_fmt(row['max_excess_after_first_valid'])}, "
            f"median gap {_fmt(row['median_gap_after_first_valid'])}, valid mu {row['valid_mu']} "
            f"(median |err| {_fmt(row['valid_median_abs_error'])}, max over {_fmt(row['valid_max_over'])}), "
            f"bounds {row['bounds']} ({row['bounds_above_truth']} above truth, max over {_fmt(row['bound_max_over'])})")


def _summary(rows: list) -> str:
    out = ['', 'summary (worst seed; gap: median over seeds)']
    for name in dict.fromkeys(r['scenario'] for r in rows):
        mine = [r for r in rows if r['scenario'] == name]
        excess = [r['max_excess_after_first_valid'] for r in mine if r['max_excess_after_first_valid'] is not None]
        gaps = [r['median_gap_after_first_valid'] for r in mine if r['median_gap_after_first_valid'] is not None]
        errors = [e for r in mine for e in r['valid_abs_errors']]
        over = [r['valid_max_over'] for r in mine if r['valid_max_over'] is not None]
        bounds = sum(r['bounds'] for r in mine)
        above_bounds = sum(r['bounds_above_truth'] for r in mine)
        out.append(f"{name:<26} above max {100 * max(r['above_fraction'] for r in mine):5.2f} %, "
                   f"max excess {_fmt(max(excess) if excess else None)}, median gap {_fmt(np.median(gaps) if gaps else None)}, "
                   f"valid |err| median {_fmt(np.median(errors) if errors else None)} (all seeds), max over {_fmt(max(over) if over else None)}, "
                   f"bounds above truth {above_bounds}/{bounds}")
    out.append('')
    out.append('what the faults cost: median gap below the truth after a surface\'s first valid mu, fault drive minus '
               'the same drive and seed without its faults, per surface measured in both (goal <= 0.02)')
    for name in dict.fromkeys(r['scenario'] for r in rows):
        if name.endswith('_none'):
            continue
        reference = {r['seed']: r for r in rows if r['scenario'] == f'{name}_none'}
        costs = []
        for r in rows:
            if r['scenario'] != name or r['seed'] not in reference:
                continue
            for surface, figures in r['per_surface'].items():
                other = reference[r['seed']]['per_surface'].get(surface, {})
                if figures['median_gap_after_first_valid'] is not None and \
                        other.get('median_gap_after_first_valid') is not None:
                    costs.append(figures['median_gap_after_first_valid'] - other['median_gap_after_first_valid'])
        if costs:
            out.append(f"{name:<26} median {np.median(costs):+.3f}, largest {max(costs):+.3f} over {len(costs)} "
                       f"(seed, surface) pairs")
    return '\n'.join(out)


if __name__ == '__main__':
    sys.exit(main())
