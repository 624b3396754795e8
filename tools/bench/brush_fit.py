"""Benchmark (not a test; prints figures): the cost of one brush fit.

usage:
  tools/bench/brush_fit.py record WINDOWS [--drives calibration,paper,shifted,...]
  tools/bench/brush_fit.py time WINDOWS [--repeat 5] [--baseline COMMIT] [--out RESULTS.json]
                                        [--reference RESULTS.json]

``record`` runs the estimator (VehicleDynamicsEstimator, default parameters, as the node) over the
chassis samples of the bundled bags (bags/calibration, bags/paper) and of simulated scenario drives
(test/scenarios/NAME.yaml, drive seed 0, its NAME_estimator.yaml if there is one), and pickles every
window the estimator passes to fit_brush (its arguments) into WINDOWS.

``time`` fits every recorded window ``--repeat`` times and keeps the best wall time and the best
CPU time of the thread (robust to another load on the machine) of each; prints one JSON line per
window (source, samples, times, decision, mu) and a summary per source (median and max per call). ``--baseline COMMIT`` also fits every window with fit_brush as it was at COMMIT
(its package's modules read from git), each call in turn with today's so both see the same load,
and compares: equal decisions (identifiable, reason), the largest relative difference of mu, mu's
variance, C and the profile rises, and the speed-up per window. ``--out`` saves the results;
``--reference`` compares them the same way with results saved before.

As a pytest plugin (``-p brush_fit`` with tools/bench on PYTHONPATH and BRUSH_FIT_RECORD=WINDOWS)
it appends every fit_brush call of the test session to WINDOWS (source: the test's node id), so the
test suite's windows can be timed and compared the same way. Run it with FRICTION_TEST_WORKERS=0.
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / 'test' / 'scenarios'
BUNDLED = ('calibration', 'paper')


def _recorder(original, sink, source):
    """fit_brush that appends (source(), args, kwargs) to ``sink`` before fitting."""
    def recording(*args, **kwargs):
        sink({'source': source(), 'args': args, 'kwargs': kwargs})
        return original(*args, **kwargs)
    return recording


def _chassis_of_bag(path: Path):
    from friction_fusion.offline.pipeline import CHASSIS, load_inputs
    return [fields for _, _, topic, fields, _ in load_inputs(path) if topic == CHASSIS]


def _chassis_of_scenario(name: str, seed: int):
    from friction_fusion.sim import load_scenario, simulate_drive
    from friction_fusion.sim.drive import chassis_fields
    drive = simulate_drive(load_scenario(SCENARIOS / f'{name}.yaml'), seed=seed)
    stamps = drive.chassis_stamp_ns
    return [{**chassis_fields(drive, k), 'stamp_ns': int(stamps[k])} for k in range(stamps.size)]


def record(path: Path, drives: list[str]) -> None:
    from vehicle_dynamics_estimator import estimator as estimator_module
    from vehicle_dynamics_estimator.params import load_params_file
    windows = []
    original = estimator_module.fit_brush
    try:
        for name in drives:
            if name in BUNDLED:
                samples, params = _chassis_of_bag(ROOT / 'bags' / name), None
            else:
                samples = _chassis_of_scenario(name, 0)
                params_file = SCENARIOS / f'{name}_estimator.yaml'
                params = load_params_file(params_file) if params_file.exists() else None
            estimator_module.fit_brush = _recorder(original, windows.append, lambda name=name: name)
            est = estimator_module.VehicleDynamicsEstimator.from_params(params)
            rejected = 0
            for fields in samples:
                try:
                    est.process(fields)
                except ValueError:
                    rejected += 1
            count = sum(1 for w in windows if w['source'] == name)
            print(json.dumps({'drive': name, 'chassis': len(samples), 'rejected': rejected, 'fits': count}))
    finally:
        estimator_module.fit_brush = original
    with open(path, 'wb') as f:
        for w in windows:
            pickle.dump(w, f)


def load_windows(path: Path) -> list[dict]:
    windows = []
    with open(path, 'rb') as f:
        while True:
            try:
                windows.append(pickle.load(f))
            except EOFError:
                return windows


def _figures(fit) -> dict:
    return {'identifiable': bool(fit.identifiable), 'reason': fit.reason, 'mu': fit.mu,
            'mu_variance': fit.mu_variance, 'stiffness': fit.stiffness,
            'rise_low': fit.profile_rise_low, 'rise_high': fit.profile_rise_high}


def baseline_module(commit: str):
    """vehicle_dynamics_estimator.brush_fit as it was at ``commit`` (with the modules it imports
    from its package), imported under another name: to time old and new side by side."""
    import importlib
    import tempfile
    package = 'vehicle_dynamics_estimator'
    folder = Path(tempfile.mkdtemp(prefix='brush_fit_baseline_')) / 'brush_fit_baseline'
    folder.mkdir()
    (folder / '__init__.py').write_text('')
    listing = subprocess.run(['git', '-C', str(ROOT), 'ls-tree', '--name-only', commit, f'src/{package}/{package}/'],
                             capture_output=True, text=True, check=True).stdout.split()
    for path in listing:
        if path.endswith('.py'):
            text = subprocess.run(['git', '-C', str(ROOT), 'show', f'{commit}:{path}'], capture_output=True,
                                  text=True, check=True).stdout
            (folder / Path(path).name).write_text(text)
    sys.path.insert(0, str(folder.parent))
    return importlib.import_module('brush_fit_baseline.brush_fit')


def time_windows(windows: list[dict], repeat: int, baseline=None) -> tuple[list[dict], list[dict] | None]:
    """Rows of the current fit_brush (and of ``baseline``'s, timed in turn with it, so that both
    see the same load) on every window: best time of ``repeat`` calls, decision, figures."""
    from vehicle_dynamics_estimator.brush_fit import fit_brush
    fitters = [fit_brush] + ([baseline.fit_brush] if baseline is not None else [])
    rows = [[] for _ in fitters]
    for k, w in enumerate(windows):
        best = [float('inf')] * len(fitters)
        best_cpu = [float('inf')] * len(fitters)
        fits = [None] * len(fitters)
        for _ in range(repeat):
            for i, fitter in enumerate(fitters):
                tick, tick_cpu = time.perf_counter(), time.thread_time()
                fits[i] = fitter(*w['args'], **w['kwargs'])
                best[i] = min(best[i], time.perf_counter() - tick)
                best_cpu[i] = min(best_cpu[i], time.thread_time() - tick_cpu)
        for i, fit in enumerate(fits):
            rows[i].append({'window': k, 'source': w['source'], 'samples': fit.samples,
                            'time_ms': round(best[i] * 1e3, 3), 'cpu_ms': round(best_cpu[i] * 1e3, 3),
                            **_figures(fit)})
    return rows[0], (rows[1] if baseline is not None else None)


def _relative(a: float, b: float) -> float:
    if a == b:                      # equal, both inf or the same NaN-free figure
        return 0.0
    if not (abs(a) < float('inf') and abs(b) < float('inf')):
        return float('inf') if not (a != a and b != b) else 0.0
    return abs(a - b) / max(abs(a), abs(b), 1e-300)


def compare(rows: list[dict], reference: list[dict]) -> dict:
    if len(rows) != len(reference):
        return {'error': f'{len(rows)} windows against {len(reference)} in the reference'}
    differing = [r['window'] for r, q in zip(rows, reference)
                 if (r['identifiable'], r['reason']) != (q['identifiable'], q['reason'])]
    worst = {key: max((_relative(r[key], q[key]) for r, q in zip(rows, reference)), default=0.0)
             for key in ('mu', 'mu_variance', 'stiffness', 'rise_low', 'rise_high')}
    speedup = [q['time_ms'] / r['time_ms'] for r, q in zip(rows, reference) if r['time_ms'] > 0]
    total = sum(q['time_ms'] for q in reference) / max(sum(r['time_ms'] for r in rows), 1e-9)
    return {'windows': len(rows), 'decisions_differ': differing,
            **{f'max_rel_diff_{k}': v for k, v in worst.items()},
            'speedup_median': round(statistics.median(speedup), 2) if speedup else None,
            'speedup_min': round(min(speedup), 2) if speedup else None, 'speedup_total': round(total, 2)}


def summary(rows: list[dict]) -> list[dict]:
    out = []
    groups = {}
    for r in rows:
        key = r['source'] if '::' not in r['source'] else 'tests'
        groups.setdefault(key, []).append(r)
    groups['all'] = rows
    for key, group in groups.items():
        times = [r['time_ms'] for r in group]
        cpu = [r.get('cpu_ms', float('nan')) for r in group]
        out.append({'source': key, 'fits': len(group), 'valid': sum(r['identifiable'] for r in group),
                    'median_ms': round(statistics.median(times), 3), 'max_ms': round(max(times), 3),
                    'total_ms': round(sum(times), 1), 'cpu_median_ms': round(statistics.median(cpu), 3),
                    'cpu_max_ms': round(max(cpu), 3),
                    'samples_median': statistics.median(r['samples'] for r in group)})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    rec = sub.add_parser('record')
    rec.add_argument('windows', type=Path)
    rec.add_argument('--drives', default='calibration,paper,shifted,noisy,long_changes,five_surfaces,magic_formula_curves')
    tim = sub.add_parser('time')
    tim.add_argument('windows', type=Path)
    tim.add_argument('--repeat', type=int, default=5)
    tim.add_argument('--out', type=Path)
    tim.add_argument('--reference', type=Path)
    tim.add_argument('--baseline', metavar='COMMIT',
                     help="also time fit_brush as it was at COMMIT, in turn with today's, and compare")
    tim.add_argument('--quiet', action='store_true', help='summary lines only')
    args = parser.parse_args(argv)
    if args.command == 'record':
        drives = [d for d in args.drives.split(',') if d]
        unknown = [d for d in drives if d not in BUNDLED and not (SCENARIOS / f'{d}.yaml').is_file()]
        if unknown:
            raise SystemExit(f'unknown drive(s) {", ".join(unknown)}: {", ".join(BUNDLED)} or a test/scenarios/NAME.yaml')
        record(args.windows, drives)
        return 0
    try:
        windows = load_windows(args.windows)
    except (OSError, pickle.UnpicklingError, ValueError, AttributeError, ImportError) as exc:
        raise SystemExit(f'{args.windows}: not a file of recorded windows ({exc})') from None
    try:
        baseline = baseline_module(args.baseline) if args.baseline else None
    except subprocess.CalledProcessError as exc:
        raise SystemExit(f'--baseline {args.baseline}: {exc.stderr.strip()}') from None
    if args.reference and not args.reference.is_file():
        raise SystemExit(f'{args.reference}: no such file')
    rows, baseline_rows = time_windows(windows, max(args.repeat, 1), baseline)
    if not args.quiet:
        for r in rows:
            print(json.dumps(r))
    for s in summary(rows):
        print(json.dumps(s))
    if baseline_rows is not None:
        for s in summary(baseline_rows):
            print(json.dumps({'baseline': args.baseline, **s}))
        print(json.dumps({'compare_baseline': compare(rows, baseline_rows)}))
    if args.out:
        args.out.write_text(json.dumps(rows))
    if args.reference:
        print(json.dumps({'compare': compare(rows, json.loads(args.reference.read_text()))}))
    return 0


# pytest plugin: record the test session's fits (module docstring)
def pytest_configure(config):
    path = os.environ.get('BRUSH_FIT_RECORD')
    if not path:
        return
    from vehicle_dynamics_estimator import brush_fit, estimator

    current = {'test': ''}
    config._brush_fit_current = current

    def sink(window):
        with open(path, 'ab') as f:
            pickle.dump(window, f)
    wrapped = _recorder(brush_fit.fit_brush, sink, lambda: current['test'])
    brush_fit.fit_brush = wrapped      # before the test modules import it
    estimator.fit_brush = wrapped


def pytest_runtest_setup(item):
    current = getattr(item.config, '_brush_fit_current', None)
    if current is not None:
        current['test'] = item.nodeid


if __name__ == '__main__':
    sys.exit(main())
