"""``friction_fusion graph``: the three nodes in one process, their links handed over in process.

Its outputs, recorded from outside the process, equal the offline pipeline's (and so the
three-process graph's: test_live_graph.py holds that one equal to offline on the same terms);
an invalid parameter is one error line.
"""
from __future__ import annotations

import json

from conftest import ROOT, run_exe, start_exe, stop_process, wait_for_line
from test_fusion_graph import cut_bag
from test_live_graph import _assert_same, _decoded

CALIBRATION = ROOT / 'bags' / 'calibration'
OUTPUTS = ['/friction/tyre', '/road/classification', '/road/particles', '/friction/estimate',
           '/friction/road_type_evidence']
SEED, PARTICLES = 11, 40


def test_composed_graph_equals_offline(tmp_path):
    drive = tmp_path / 'drive'
    cut_bag(CALIBRATION, drive, 0.0, 20.0)       # 400 road measurements
    run_exe('friction_fusion', 'offline', drive, '-o', tmp_path / 'offline', '--seed', SEED,
            '--particles', PARTICLES, check=True, timeout=300)
    graph = start_exe('friction_fusion', 'graph', '--ros-args', '-p', f'classifier_node:seed:={SEED}',
                      '-p', f'classifier_node:particles:={PARTICLES}', pipe=False)
    recorder = start_exe('friction_fusion', 'record', '-o', tmp_path / 'live', '--idle', '4',
                         '--discover', '20', *OUTPUTS)
    try:
        wait_for_line(recorder.stderr, 'record: ready', timeout=30)
        replay = run_exe('friction_fusion', 'replay', drive, '--max-rate', '--topics',
                         '/vehicle/chassis', '/road/surface', timeout=300)
        assert replay.returncode == 0, replay.stderr
        recorder.communicate(timeout=120)
        alive = graph.poll() is None
    finally:
        stop_process(recorder)
        stop_process(graph)
    log = open(graph.log_path).read()
    assert alive and 'Traceback' not in log, log[-2000:]
    assert f'classifier_node: {PARTICLES} particles' in log    # its own parameter section
    published = json.loads(replay.stdout.strip().splitlines()[-1])
    assert published['answered'] == published['published']['/road/surface'] == 400   # none lost
    for topic in OUTPUTS:
        _assert_same(_decoded(tmp_path / 'offline', topic), _decoded(tmp_path / 'live', topic), topic)


def test_composed_graph_refuses_an_invalid_parameter_in_one_line():
    proc = run_exe('friction_fusion', 'graph', '--ros-args', '-p', 'fusion_node:quantile_level:=0.9',
                   timeout=60)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if 'error' in line]
    assert len(errors) == 1 and 'fusion_node' in errors[0] and 'quantile_level' in errors[0], proc.stderr
