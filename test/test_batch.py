"""friction_fusion batch on a LocalCluster of 2 workers and plot-sweep: outputs (bags, tables)
equal offline's, a broken bag is one failed row, --resume reruns nothing complete, a sweep gives a row per point,
a worker killed mid-task is replaced and the run completes, bad sweep keys are refused."""
from __future__ import annotations

import json
import shutil
import signal
import time
from pathlib import Path

import pytest

from conftest import run_exe, start_exe

PARTICLES = 20          # small drives, few particles: the whole module stays well under a minute
SCENARIO = """
description: short fleet drive, each surface for 2.5 s
segments:
  - {surface: dry_tarmac, duration: 2.5}
  - {surface: wet_tarmac, duration: 2.5}
  - {surface: snow, duration: 2.5}
  - {surface: ice, duration: 2.5}
driver: {strong_episodes_per_segment: 1}
"""


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    base = tmp_path_factory.mktemp('fleet')
    (base / 'short.yaml').write_text(SCENARIO)
    scenario = load_scenario(base / 'short.yaml')
    drives = []
    for seed in (1, 2, 3, 4):
        path = base / f'drive{seed}'
        write_bag(simulate_drive(scenario, seed=seed), path)
        drives.append(path)
    broken = base / 'broken'
    shutil.copytree(drives[0], broken)
    data = next(p for p in broken.iterdir() if p.suffix == '.mcap')
    # not an MCAP at all (a bag cut by a power cut is readable up to the cut)
    data.write_bytes(b'not an mcap file, whatever its name says')
    return base, drives, broken


def read_rows(path):
    from friction_fusion.batch.summary import read_summary
    return read_summary(path)


def last_json(stdout: str) -> dict:
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def first_run(fleet):
    base, drives, broken = fleet
    out = base / 'out'
    proc = run_exe('friction_fusion', 'batch', *drives, broken, '-o', out, '--workers', 2,
                   '--particles', PARTICLES, '--outputs', 'tables,bag', timeout=300)
    return out, proc


def estimates(bag):
    from friction_io.bag import read_bag
    return [(m.stamp_ns, m.msg.mu, m.msg.mu_variance, m.msg.mu_lower_quantile, m.msg.road_type)
            for m in read_bag(bag, ['/friction/estimate'])]


def test_outputs_equal_offline_and_the_broken_bag_is_one_failed_row(fleet, first_run, tmp_path):
    from friction_fusion.evaluation.metrics import evaluate
    from friction_fusion.offline.pipeline import run_offline
    _, drives, broken = fleet
    out, proc = first_run
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert 'Traceback' not in proc.stderr
    failed_lines = [line for line in proc.stderr.splitlines() if 'failed' in line]
    assert len(failed_lines) == 1 and str(broken) in failed_lines[0], proc.stderr[-2000:]
    assert last_json(proc.stdout) == {**last_json(proc.stdout), 'tasks': 5, 'ok': 4, 'failed': 1, 'ran': 5}
    rows = read_rows(out / 'summary.csv')
    assert [row['name'] for row in rows] == ['drive1', 'drive2', 'drive3', 'drive4', 'broken']
    assert [row['status'] for row in rows] == ['ok'] * 4 + ['failed']
    assert rows[4]['error'].startswith(f'cannot open bag {broken}') and '\n' not in rows[4]['error']
    assert not (out / 'broken').exists()
    assert len({row['worker'] for row in rows[:4]}) == 2          # both workers ran drives
    for drive, row in zip(drives, rows):
        reference = tmp_path / f'offline_{drive.name}'
        summary = run_offline(drive, reference, particles=PARTICLES, show_progress=False)
        assert row['output'] == str(out / drive.name) and (out / drive.name / 'batch.json').exists()
        assert estimates(out / drive.name) == estimates(reference)
        figures = evaluate(drive, reference)
        assert evaluate(drive, out / drive.name) == figures
        assert row['eval.friction.rmse'] == pytest.approx(figures['friction']['rmse'], rel=1e-12)
        assert row['eval.classification_smoothed.misclassified'] == figures['classification_smoothed']['misclassified']
        assert row['count.road'] == summary['counts']['road'] == 200
        assert row['fusion.mu_fused'] == summary['fusion']['mu_fused']
        assert row['particles'] == PARTICLES and row['seed'] == 0 and row['wall_s'] > 0
    import pandas as pd
    road = pd.read_parquet(out / 'tables' / 'road')
    assert sorted(set(road['drive'].astype(str))) == ['drive1', 'drive2', 'drive3', 'drive4']
    first = road[road['drive'] == 'drive1']
    assert first['mu'].tolist() == [e[1] for e in estimates(out / 'drive1')]
    assert first['mu_lower_quantile'].tolist() == [e[3] for e in estimates(out / 'drive1')]
    summary = pd.read_parquet(out / 'summary.parquet')
    assert summary['status'].tolist() == [row['status'] for row in rows]
    assert summary['eval.friction.rmse'].tolist()[:4] == [row['eval.friction.rmse'] for row in rows[:4]]


def test_resume_reruns_nothing_complete(fleet, first_run):
    base, drives, broken = fleet
    out, _ = first_run
    markers = {d.name: (out / d.name / 'batch.json').stat().st_mtime_ns for d in drives}
    before = read_rows(out / 'summary.csv')
    proc = run_exe('friction_fusion', 'batch', *drives, broken, '-o', out, '--workers', 2,
                   '--particles', PARTICLES, '--outputs', 'tables,bag', '--resume', timeout=300)
    assert proc.returncode == 1, proc.stderr[-2000:]
    result = last_json(proc.stdout)
    assert (result['resumed'], result['ran'], result['failed']) == (4, 1, 1)   # only the failed drive again
    assert {d.name: (out / d.name / 'batch.json').stat().st_mtime_ns for d in drives} == markers
    assert read_rows(out / 'summary.csv')[:4] == before[:4]


def batch_in_process(capsys, *args) -> tuple[int, list[str]]:
    """The batch command in this process (its errors come before any cluster starts)."""
    from friction_fusion.batch.cli import main
    from friction_io.cli import run_cli
    code = run_cli(main, [str(a) for a in args], prog='friction_fusion batch')
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_an_existing_output_needs_resume(fleet, first_run, capsys):
    _, drives, _ = fleet
    code, lines = batch_in_process(capsys, *drives, '-o', first_run[0])
    assert code == 2 and len(lines) == 1 and 'exists; pass --resume' in lines[0]


def kill_a_worker_writing_under(proc, out, timeout: float = 120.0) -> int | None:
    """SIGKILL the first child process of ``proc`` seen with an output bag under ``out`` open
    (a worker mid-task); its pid, or None if the run ended first."""
    import psutil
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        for child in psutil.Process(proc.pid).children(recursive=True):
            try:
                if any(f.path.startswith(str(out)) and f.path.endswith('.mcap') for f in child.open_files()):
                    child.send_signal(signal.SIGKILL)
                    return child.pid
            except psutil.Error:
                continue
        time.sleep(0.05)
    return None


def test_sweep_over_particles_a_row_per_point_with_a_worker_killed_mid_task(fleet, first_run, capsys):
    """8 rows for 4 drives x 2 values; one worker is killed while writing an output: Dask runs
    its task again on another worker, and the run completes with every output as offline's."""
    base, drives, _ = fleet
    out = base / 'sweep'
    proc = start_exe('friction_fusion', 'batch', *drives, '-o', out, '--workers', 2,
                     '--sweep', f'particles=10,{PARTICLES}', '--outputs', 'bag')
    killed = kill_a_worker_writing_under(proc, out)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed is not None, 'no worker was seen writing an output'
    assert proc.returncode == 0, stderr[-2000:]
    rows = read_rows(out / 'summary.csv')
    assert len(rows) == 8 and all(row['status'] == 'ok' for row in rows)
    assert not any(row['worker'].endswith(f':{killed}') for row in rows)
    assert [(row['name'], row['sweep.particles']) for row in rows] == [
        (d.name, p) for d in drives for p in (10, PARTICLES)]
    assert all(row['output'] == str(out / row['name'] / f'particles={row["sweep.particles"]}') for row in rows)
    assert all((Path(row['output']) / 'batch.json').exists() for row in rows)
    # the point particles=20 is the first run's configuration: the same outputs, the same figures
    first = {row['name']: row for row in read_rows(first_run[0] / 'summary.csv')}
    for row in rows:
        if row['sweep.particles'] == PARTICLES:
            assert estimates(row['output']) == estimates(first_run[0] / row['name'])
            assert row['eval.friction.rmse'] == first[row['name']]['eval.friction.rmse']
    ten = [row['eval.classification_filtered.misclassified'] for row in rows if row['sweep.particles'] == 10]
    twenty = [row['eval.classification_filtered.misclassified'] for row in rows if row['sweep.particles'] == 20]
    assert ten != twenty                      # the swept parameter reached the classifier

    from friction_fusion.batch.plot_sweep import main
    from friction_io.cli import run_cli
    assert run_cli(main, [str(out / 'summary.csv'), '-o', str(base / 'plots')]) == 0
    names = {line.rsplit('/', 1)[-1] for line in capsys.readouterr().out.split()}
    assert {'eval.friction.rmse.png', 'eval.classification_smoothed.misclassified.png', 'wall_s.png'} <= names
    assert not any('.truth' in name or 'road_measurements' in name for name in names)
    data = (base / 'plots' / 'eval.friction.rmse.png').read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 10_000
    assert run_cli(main, [str(first_run[0] / 'summary.csv'), '-o', str(base / 'p2')]) == 2   # no sweep in it
    assert 'no swept parameter' in capsys.readouterr().err


@pytest.mark.parametrize('sweep, message', [
    ('classifier_node.no_such_parameter=1,2', 'unknown sweep key'),
    ('wheel_node.mass=1', 'unknown sweep key'),
    ('fusion_node.quantile_level=0.05,0.7', 'sweep point fusion_node.quantile_level=0.7'),
    ('particles=10,0', 'integer >= 1'),
])
def test_bad_sweeps_are_refused_before_anything_runs(fleet, tmp_path, capsys, sweep, message):
    _, drives, _ = fleet
    code, lines = batch_in_process(capsys, drives[0], '-o', tmp_path / 'out', '--sweep', sweep)
    assert code == 2 and len(lines) == 1 and message in lines[0], lines
    assert not (tmp_path / 'out').exists()


def test_no_profile_history_on_the_embedded_workers_and_a_warning_for_a_cluster_that_keeps_one(capsys):
    """Dask's statistical profiler kept a call tree per second of work in each worker (the growth
    of a worker's memory from drive to drive): batch's own workers run without it, and the workers
    of an existing cluster that run it (Dask's default) are warned about."""
    import logging

    from distributed import LocalCluster

    from friction_fusion.batch.cluster import dask_client
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol='tcp://', host='127.0.0.1',
                      scheduler_port=0, dashboard_address=None, silence_logs=logging.CRITICAL) as other:
        with dask_client(None, other.scheduler_address) as client:
            client.submit(time.sleep, 1.0, pure=False).result()
            assert client.profile()['count'] >= 10           # 10 ms samples of the running task
    assert "1 of 1 workers run Dask's profiler" in capsys.readouterr().err
    with dask_client(1, None) as client:
        client.submit(time.sleep, 1.0, pure=False).result()
        assert client.profile()['count'] == 0
    assert 'profiler' not in capsys.readouterr().err
