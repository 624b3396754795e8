"""The Parquet tables of offline and batch: every road step's mu, lower quantile and types equal
/friction/estimate and /road/classification of the bag written in the same run; pandas and dask
read the datasets with their partition columns; evaluate's figures from the run equal those read
from the bag; a bag of some topics holds those only; a failed drive leaves no partial table;
--outputs refuses what it does not know."""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

PARTICLES = 20
SCENARIO = """
description: short drive for the tables, each surface for 6 s
segments:
  - {surface: snow, duration: 6.0}
  - {surface: dry_tarmac, duration: 6.0}
  - {surface: ice, duration: 6.0}
driver: {strong_episodes_per_segment: 1}
"""


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    base = tmp_path_factory.mktemp('tables')
    (base / 'short.yaml').write_text(SCENARIO)
    path = base / 'short'
    write_bag(simulate_drive(load_scenario(base / 'short.yaml'), seed=7), path)
    return base, path


@pytest.fixture(scope='module')
def both(drive):
    """One offline run writing the bag and the tables."""
    from friction_fusion.offline.pipeline import run_offline
    from friction_fusion.offline.outputs import parse_outputs
    base, path = drive
    out = base / 'both'
    summary = run_offline(path, out, particles=PARTICLES, seed=3, show_progress=False,
                          outputs=parse_outputs('tables,bag'), evaluation=True)
    return out, summary


def bag_fields(path, topic):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    return [message_to_fields(m.msg) for m in read_bag(path, [topic])]


def test_tables_equal_the_bag_and_pandas_reads_them(both):
    import pandas as pd
    out, summary = both
    road = pd.read_parquet(out / 'tables' / 'road')
    estimates = bag_fields(out, '/friction/estimate')
    classifications = bag_fields(out, '/road/classification')
    smoothed = {f['stamp_ns']: f['road_type'] for f in bag_fields(out, '/road/classification_smoothed')}
    truth = bag_fields(out, '/ground_truth/road')
    assert len(road) == len(estimates) == len(classifications) == len(truth) == summary['counts']['road'] > 100
    assert summary['tables']['rows']['road'] == len(road)
    assert list(road['drive'].astype(str).unique()) == ['short']
    assert road['stamp_ns'].tolist() == [e['stamp_ns'] for e in estimates] == [c['stamp_ns'] for c in classifications]
    # exact: the tables hold the very floats the bag holds
    assert road['mu'].tolist() == [e['mu'] for e in estimates]
    assert road['mu_lower_quantile'].tolist() == [e['mu_lower_quantile'] for e in estimates]
    assert road['mu_std'].tolist() == [math.sqrt(e['mu_variance']) for e in estimates]
    assert road['road_type'].tolist() == [e['road_type'] for e in estimates]
    assert road['classified_type'].tolist() == [c['road_type'] for c in classifications]
    assert road['classified_probability'].tolist() == [c['probabilities'][c['road_type']] for c in classifications]
    assert road['smoothed_type'].tolist() == [smoothed[s] for s in road['stamp_ns']]
    assert road['truth_mu'].tolist() == [t['mu_max'] for t in truth]
    assert road['truth_road_type'].tolist() == [t['road_type'] for t in truth]
    assert set(road['road_type_name']) <= {'none', 'dry_tarmac', 'wet_tarmac', 'snow', 'ice'}
    assert road['unknown_road'].dtype == bool and not road['unknown_road'].any()
    assert len(set(road['road_type'])) >= 2 and road['drive_time_s'].iloc[0] >= 0.0


def test_events_hold_every_valid_mu_and_bound_and_dask_reads_both(both):
    import dask.dataframe as dd
    import pyarrow.parquet as pq
    out, summary = both
    tyre = bag_fields(out, '/friction/tyre')
    valid = [t for t in tyre if t['mu_valid']]
    bounds = [t for t in tyre if t['mu_lower_bound_valid'] and not t['mu_valid']]
    events = dd.read_parquet(out / 'tables' / 'events').compute()
    assert len(valid) >= 1 and len(bounds) >= 1
    assert len(events) == len(valid) + len(bounds) == summary['tables']['rows']['events']
    got = events[events['kind'] == 'valid_mu']
    assert got['mu'].tolist() == [t['mu'] for t in valid]
    assert got['mu_variance'].tolist() == [t['mu_variance'] for t in valid]
    assert got['driving_condition'].tolist() == [t['driving_condition'] for t in valid]
    got = events[events['kind'] == 'lower_bound']
    assert got['mu_lower_bound'].tolist() == [t['mu_lower_bound'] for t in bounds]
    assert got['mu'].isna().all() and got['excitation_start_ns'].gt(0).all()
    road = dd.read_parquet(out / 'tables' / 'road')
    assert len(road) == summary['counts']['road']
    schema = pq.read_schema(next((out / 'tables' / 'road').rglob('*.parquet')))
    assert schema.field('stamp_ns').metadata[b'unit'] == b'ns'
    assert schema.field('drive_time_s').metadata[b'unit'] == b's'
    assert schema.metadata[b'particles'] == str(PARTICLES).encode()


def test_evaluation_from_the_run_equals_evaluate_on_its_bag(drive, both):
    from friction_fusion.evaluation.metrics import evaluate
    _, path = drive
    out, summary = both
    assert summary['evaluation'] == evaluate(path, out)
    assert summary['evaluation']['friction']['coverage'] == 1.0


def test_tables_only_and_a_bag_of_two_topics_give_the_same_tables(drive, both, tmp_path):
    import pandas as pd
    from friction_fusion.offline.pipeline import main
    from friction_io.bag import read_bag
    from friction_io.cli import run_cli
    _, path = drive
    reference = pd.read_parquet(both[0] / 'tables' / 'road')
    assert run_cli(main, [str(path), '-o', str(tmp_path / 'tables_only'), '--outputs', 'tables',
                          '--particles', str(PARTICLES), '--seed', '3']) == 0
    assert sorted(p.name for p in (tmp_path / 'tables_only').iterdir()) == ['tables']
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / 'tables_only' / 'tables' / 'road'), reference)
    assert run_cli(main, [str(path), '-o', str(tmp_path / 'two'), '--outputs',
                          'bag:/friction/estimate,/road/classification', '--particles', str(PARTICLES),
                          '--seed', '3']) == 0
    assert {m.topic for m in read_bag(tmp_path / 'two')} == {'/friction/estimate', '/road/classification'}
    assert [e['mu'] for e in bag_fields(tmp_path / 'two', '/friction/estimate')] == reference['mu'].tolist()


@pytest.mark.parametrize('spec, message', [
    ('tables,csv', "unknown output 'csv'"),
    ('bag:/no/such', "no topic '/no/such'"),
    ('tables,,bag', 'empty item'),
])
def test_bad_outputs_are_one_line(drive, tmp_path, capsys, spec, message):
    from friction_fusion.offline.pipeline import main
    from friction_io.cli import run_cli
    _, path = drive
    assert run_cli(main, [str(path), '-o', str(tmp_path / 'o'), '--outputs', spec]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0] and not (tmp_path / 'o').exists()


def test_a_batch_task_of_a_broken_drive_is_a_failed_row_without_tables(drive, tmp_path):
    """The task of batch on a worker, in this process: tables written for a good drive, none
    for one whose bag cannot be read (and, once pruned as batch does at its end, no empty
    partition directory)."""
    import pandas as pd
    from friction_fusion.batch.plan import make_plan
    from friction_fusion.batch.summary import write_summary_parquet
    from friction_fusion.batch.sweep import parse_sweep
    from friction_fusion.batch.task import run_task
    from friction_fusion.offline.tables import prune_empty
    _, path = drive
    broken = tmp_path / 'broken'
    shutil.copytree(path, broken)
    data = next(p for p in broken.iterdir() if p.suffix == '.mcap')
    data.write_bytes(b'not an mcap file, whatever its name says')
    out = tmp_path / 'out'
    point = (parse_sweep(f'particles={PARTICLES}').settings[0],)
    tasks, documents = make_plan([str(path), str(broken)], out, {}, [point], 3, None)
    for params_file in documents:              # as batch writes them before the tasks run
        params_file.parent.mkdir(parents=True, exist_ok=True)
        params_file.write_text('{}\n')
    # the remains of an earlier attempt at the broken drive, cut short after its road table
    remains = out / 'tables' / 'road' / 'drive=broken' / f'particles={PARTICLES}' / 'part-0.parquet'
    remains.parent.mkdir(parents=True)
    remains.write_bytes(b'PAR1')
    rows = [run_task(task) for task in tasks]
    assert [row['status'] for row in rows] == ['ok', 'failed'] and rows[1]['error'], rows[0]['error']
    assert rows[0]['tables.road_rows'] > 100 and rows[0]['eval.friction.coverage'] == 1.0
    road = pd.read_parquet(out / 'tables' / 'road')
    assert set(road['drive'].astype(str)) == {'short'} and set(road['particles']) == {PARTICLES}
    assert not (out / 'tables' / 'road' / 'drive=broken' / f'particles={PARTICLES}').exists()
    assert not (out / 'tables' / 'events' / 'drive=broken' / f'particles={PARTICLES}').exists()
    assert not (out / 'broken' / f'particles={PARTICLES}').exists()
    prune_empty(out / 'tables')                 # as batch does once its tasks are done
    assert sorted(p.name for p in (out / 'tables' / 'road').iterdir()) == ['drive=short']
    assert (out / 'short' / f'particles={PARTICLES}' / 'batch.json').exists()
    write_summary_parquet(out / 'summary.parquet', rows)
    summary = pd.read_parquet(out / 'summary.parquet')
    assert summary['status'].tolist() == ['ok', 'failed']
    assert summary['count.road'].iloc[0] == rows[0]['count.road'] and np.isnan(summary['count.road'].iloc[1])
