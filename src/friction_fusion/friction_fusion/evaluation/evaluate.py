"""``friction_fusion evaluate IN_BAG OUT_BAG [--json]``: the paper's figures for a run.

IN_BAG is the drive with ``/ground_truth/road``; OUT_BAG holds the outputs (from ``offline`` or
``record``; it may be the same bag when ``offline`` copied the truth into it).
"""
from __future__ import annotations

import argparse
import sys

from friction_io.cli import print_json_line, run_cli

from .metrics import evaluate


def format_table(result: dict) -> str:
    lines = [f"road measurements        {result['road_measurements']} ({result['clutter_measurements']} clutter)"]
    for key, label in (('classification_filtered', 'misclassified (filtered)'),
                       ('classification_smoothed', 'misclassified (smoothed)'),
                       ('classification_retrospective', 'misclassified (retro.)')):
        c = result.get(key)
        if c:
            lines.append(f"{label:25s}{c['misclassified']:6d} of {c['steps']} non-clutter "
                         f"({100.0 * c['misclassified'] / max(c['steps'], 1):.2f} %), missing {c['missing']}")
    f = result['friction']
    lines.append(f"friction coverage        {100.0 * f.get('coverage', 0):.1f} % of road measurements")
    if f.get('rmse') is not None:
        lines.append(f"mu RMSE road under car   {f['rmse']:.3f} (second half {f['rmse_second_half']:.3f})")
    if f.get('quantile_above_truth_fraction') is not None:
        lines.append(f"lower quantile > truth   {100.0 * f['quantile_above_truth_fraction']:.2f} % of road measurements, "
                     f"largest excess {f['quantile_above_truth_max_excess']:+.3f}, "
                     f"longest run {f['quantile_above_truth_longest_run']}")
    for name, t in f.get('final_type_mu', {}).items():
        lines.append(f"  final mu {name:14s} {t['estimate']:.3f} ± {t['std']:.3f}  truth {t['truth']:.3f}  "
                     f"error {t['error']:+.3f}")
    v = result['vehicle_dynamics']
    lines.append(f"vehicle dynamics         {v['valid_mu']} valid mu of {v['samples']} samples")
    if v.get('median_abs_error') is not None:
        lines.append(f"  median |error|         {v['median_abs_error']:.3f}, overestimates > 0.2: "
                     f"{v['overestimates_over_0.2']}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion evaluate', description=__doc__)
    parser.add_argument('in_bag', help='input drive with /ground_truth/road')
    parser.add_argument('out_bag', help='bag with the system outputs')
    parser.add_argument('--json', action='store_true', help='one JSON line instead of the table')
    args = parser.parse_args(argv)
    result = evaluate(args.in_bag, args.out_bag)
    if args.json:
        print_json_line(result)
    else:
        print(format_table(result))
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion evaluate'))
