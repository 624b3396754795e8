"""offline --jobs 2: the estimator in a process of its own gives the same outputs in the same
order as --jobs 1; a refused sample is counted, a failing estimator is one clear error."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ROOT, run_exe

CALIBRATION = ROOT / 'bags' / 'calibration'


def every_message(path) -> dict:
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    out = {}
    for message in read_bag(path):
        out.setdefault(message.topic, []).append((message.stamp_ns, message_to_fields(message.msg)))
    return out


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple, np.ndarray)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return a == b


def test_jobs_2_writes_what_jobs_1_writes_message_for_message(tmp_path):
    from friction_fusion.offline.pipeline import run_offline
    one = run_offline(CALIBRATION, tmp_path / 'one', seed=3, particles=30, show_progress=False, jobs=1)
    two = run_offline(CALIBRATION, tmp_path / 'two', seed=3, particles=30, show_progress=False, jobs=2)
    assert one['counts'] == two['counts'] and one['written'] == two['written']
    assert one['fusion'] == two['fusion'] and one['log_evidence'] == two['log_evidence']
    assert 0.0 < two['seconds']['estimator'] < 60.0          # the child's CPU time came back
    a, b = every_message(tmp_path / 'one'), every_message(tmp_path / 'two')
    assert a.keys() == b.keys() and len(a['/friction/tyre']) > 1000
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        for (stamp_a, fields_a), (stamp_b, fields_b) in zip(a[topic], b[topic]):
            assert stamp_a == stamp_b and same(fields_a, fields_b), (topic, stamp_a)


class Scripted:
    """An estimator stand-in: sample k gives [{'k': k}], refuses (ValueError) where k % 7 == 3,
    and fails outright at ``fail_at``."""

    def __init__(self, fail_at=None):
        self.fail_at = fail_at

    def process(self, fields):
        k = fields['k']
        if k == self.fail_at:
            raise RuntimeError(f'broken at {k}')
        if k % 7 == 3:
            raise ValueError('refused')
        return [{'k': k}]


def test_outputs_come_back_in_order_across_chunks_and_refusals_as_none():
    from friction_fusion.offline.estimator_process import EstimatorProcess
    samples = [{'k': k} for k in range(1000)]
    with EstimatorProcess(Scripted(), samples, chunk=64) as ahead:
        got = [ahead.next() for _ in samples]
    assert got == [None if k % 7 == 3 else [{'k': k}] for k in range(1000)]
    assert ahead.seconds >= 0.0 and not ahead._process.is_alive()


def test_a_failing_estimator_is_an_error_at_its_sample_and_the_child_ends():
    from friction_fusion.offline.estimator_process import EstimatorProcess, EstimatorProcessError
    samples = [{'k': k} for k in range(300)]
    ahead = EstimatorProcess(Scripted(fail_at=200), samples, chunk=64)
    got = [ahead.next() for _ in range(200)]          # every sample before the failure
    assert got[198] == [{'k': 198}] and got[199] is None and got[3] is None
    with pytest.raises(EstimatorProcessError, match='RuntimeError: broken at 200'):
        ahead.next()
    ahead.close()
    assert not ahead._process.is_alive()


def test_stopping_early_stops_the_child():
    from friction_fusion.offline.estimator_process import EstimatorProcess
    ahead = EstimatorProcess(Scripted(), [{'k': k} for k in range(100000)], chunk=16)
    assert ahead.next() == [{'k': 0}]
    ahead.close()
    assert not ahead._process.is_alive()


def test_command_line_jobs(tmp_path):
    proc = run_exe('friction_fusion', 'offline', str(CALIBRATION), '-o', str(tmp_path / 'x'), '--jobs', '3')
    assert proc.returncode == 2 and 'invalid choice' in proc.stderr and 'Traceback' not in proc.stderr
