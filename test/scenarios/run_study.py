"""Robustness study over the scenarios of this folder (not a test; see test/test_unseen_drives.py).

usage: python test/scenarios/run_study.py shifted:0,1,2,3 noisy:0,1,2 long_changes:0,1,2
Per scenario and seed: simulate, (NAME_calibration.yaml present: simulate a calibration drive with
seed 1000+S and `road_classifier train` it; NAME_estimator.yaml: estimator parameters), offline,
evaluate; one JSON row each. Work directories under $STUDY_DIR (default /tmp/study).
"""
import json, subprocess, sys, os, shutil
from pathlib import Path
SC = str(Path(__file__).resolve().parent); R = str(Path(SC).parent.parent / 'run')
OUT = os.environ.get('STUDY_DIR', '/tmp/study')
def run(*a):
    p = subprocess.run([R, *map(str, a)], capture_output=True, text=True)
    if p.returncode: raise SystemExit(f'{a}: {p.stderr}')
    return json.loads(p.stdout.strip().splitlines()[-1])
rows = []
for name, seeds in [(s.split(':')[0], [int(x) for x in s.split(':')[1].split(',')]) for s in sys.argv[1:]]:
    for seed in seeds:
        d = f'{OUT}/{name}_{seed}'; shutil.rmtree(d, ignore_errors=True); os.makedirs(d)
        sim = run('friction_fusion', 'simulate', '--scenario', f'{SC}/{name}.yaml', '--seed', seed, '-o', f'{d}/in')
        extra = []
        if os.path.exists(f'{SC}/{name}_calibration.yaml'):
            run('friction_fusion', 'simulate', '--scenario', f'{SC}/{name}_calibration.yaml', '--seed', 1000 + seed, '-o', f'{d}/cal')
            tr = run('road_classifier', 'train', f'{d}/cal', '-o', f'{d}/P.yaml')
            txt = open(f'{d}/P.yaml').read()     # classifier_node and fusion_node sections
            if os.path.exists(f'{SC}/{name}_estimator.yaml') and not os.environ.get('STUDY_DEFAULT_ESTIMATOR'):
                txt += '\n' + open(f'{SC}/{name}_estimator.yaml').read()
            open(f'{d}/Pc.yaml', 'w').write(txt)
            extra = ['--params', f'{d}/Pc.yaml']
        off = run('friction_fusion', 'offline', f'{d}/in', '-o', f'{d}/out', '--seed', seed, *extra)
        ev = run('friction_fusion', 'evaluate', f'{d}/in', f'{d}/out', '--json')
        vd, fr = ev['vehicle_dynamics'], ev['friction']
        pt = off['truth']['per_type']
        row = dict(scen=name, seed=seed, nonclutter=ev['classification_filtered']['steps'],
                   mis_f=ev['classification_filtered']['misclassified'], mis_s=ev['classification_smoothed']['misclassified'],
                   valid=vd['valid_mu'], lat=vd.get('valid_lateral'), medae=vd['median_abs_error'], over=vd['overestimates_over_0.2'],
                   rmse=fr['rmse'], rmse2=fr['rmse_second_half'], qabove=fr['quantile_above_truth_fraction'], cov=fr['coverage'],
                   types={k: (v['valid_mu_on_type'], round(v['error'], 3)) for k, v in pt.items()},
                   sec=off['seconds']['total'])
        rows.append(row); print(json.dumps(row), flush=True)
json.dump(rows, open(f'{OUT}/rows_{os.getpid()}.json', 'w'))
