"""replay and record as separate processes: what goes in comes out, decoded identically."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import run_exe, start_exe, stop_process


def _small_bag(path, n_road=20):
    from friction_io.bag import BagWriter
    t0 = 1_700_000_000 * 10**9
    with BagWriter(path) as writer:
        for i in range(n_road * 5):
            stamp = t0 + i * 10_000_000
            writer.write('/vehicle/chassis', {
                'wheel_speed': [60.0 + i, 60.1, 59.9, 60.0], 'driveshaft_torque': 100.0 + i,
                'steering_angle': 0.0, 'yaw_rate': 0.0, 'longitudinal_acceleration': math.nan,
                'lateral_acceleration': 0.1, 'brake_active': i % 7 == 0}, stamp)
            if i % 5 == 0:
                writer.write('/road/surface', {'values': [0.1 * i, 0.2, 0.3]}, stamp)
                writer.write('/ground_truth/road', {'road_type': 1 + (i // 25), 'mu_max': 1.25,
                                                    'clutter': False}, stamp)
    return path


def _decoded(path, topic):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    return [message_to_fields(m.msg) for m in read_bag(path, [topic])]


def test_replay_into_record_loses_nothing(tmp_path):
    bag = _small_bag(tmp_path / 'in')
    out = tmp_path / 'out'
    recorder = start_exe('friction_fusion', 'record', '-o', out, '/vehicle/chassis', '/road/surface',
                         '/ground_truth/road', '--idle', '3')
    try:
        proc = run_exe('friction_fusion', 'replay', bag, '--rate', '5', timeout=120)
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(proc.stdout.strip().splitlines()[-1])
        assert summary['published'] == {'/vehicle/chassis': 100, '/road/surface': 20, '/ground_truth/road': 20}
        stdout, stderr = recorder.communicate(timeout=60)
    finally:
        stop_process(recorder)
    assert recorder.returncode == 0, stderr
    assert json.loads(stdout.strip().splitlines()[-1])['counts'] == summary['published']
    for topic in ('/vehicle/chassis', '/road/surface', '/ground_truth/road'):
        sent, got = _decoded(bag, topic), _decoded(out, topic)
        assert len(sent) == len(got)
        for a, b in zip(sent, got):
            assert a['stamp_ns'] == b['stamp_ns']
            for key, value in a.items():
                if isinstance(value, (str, list)):
                    assert b[key] == value, key
                else:
                    np.testing.assert_array_equal(np.asarray(b[key], dtype=float), np.asarray(value, dtype=float))


def test_recorded_timing_follows_rate(tmp_path):
    bag = _small_bag(tmp_path / 'in', n_road=20)   # 1 s of bag time
    proc = run_exe('friction_fusion', 'replay', bag, '--rate', '2', '--wait-subscribers', '0', timeout=60)
    assert proc.returncode == 0, proc.stderr
    wall = json.loads(proc.stdout.strip().splitlines()[-1])['wall_s']
    assert 0.45 <= wall <= 1.5   # 0.99 s of bag at rate 2


@pytest.mark.parametrize('args, message', [
    (['/no/such/bag'], 'bag not found'),
    (['BAG', '--rate', '0'], '--rate must be positive'),
])
def test_replay_bad_input_is_one_line(tmp_path, args, message):
    bag = _small_bag(tmp_path / 'in', n_road=2)
    proc = run_exe('friction_fusion', 'replay', *[str(bag) if a == 'BAG' else a for a in args])
    assert proc.returncode == 2
    assert message in proc.stderr and 'Traceback' not in proc.stderr


def test_record_refuses_existing_output(tmp_path):
    (tmp_path / 'exists').mkdir()
    proc = run_exe('friction_fusion', 'record', '-o', tmp_path / 'exists')
    assert proc.returncode == 2 and 'exists' in proc.stderr and 'Traceback' not in proc.stderr


def test_record_stopped_by_sigint_closes_a_readable_bag(tmp_path):
    import os
    import signal
    from conftest import wait_for_line
    bag = _small_bag(tmp_path / 'in', n_road=10)
    out = tmp_path / 'out'
    recorder = start_exe('friction_fusion', 'record', '-o', out, '/road/surface', '--discover', '0')
    try:
        wait_for_line(recorder.stderr, 'record: ready', timeout=30)
        proc = run_exe('friction_fusion', 'replay', bag, '--rate', '10', '--topics', '/road/surface', timeout=60)
        assert proc.returncode == 0, proc.stderr
        import time
        time.sleep(0.5)
        os.killpg(recorder.pid, signal.SIGINT)
        stdout, stderr = recorder.communicate(timeout=30)
    finally:
        stop_process(recorder)
    assert recorder.returncode == 0, stderr
    assert 'Traceback' not in stderr
    assert json.loads(stdout.strip().splitlines()[-1])['counts'] == {'/road/surface': 10}
    assert len(_decoded(out, '/road/surface')) == 10
