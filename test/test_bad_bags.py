"""Every bag tool meets a missing or wrong-typed bag with one clear line and exit 2, and reads a
cut bag (power loss) up to the cut with one warning line and exit 0."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from conftest import ROOT, run_exe

TOOLS = [
    ('friction_fusion', 'offline', ['IN', '-o', 'OUT']),
    ('friction_fusion', 'evaluate', ['IN', 'IN']),
    ('friction_fusion', 'replay', ['IN', '--wait-subscribers', '0']),
    ('friction_fusion', 'plot', ['IN', 'IN', '-o', 'OUT']),
    ('friction_fusion', 'bag_info', ['IN']),
    ('road_classifier', 'classify', ['IN', '-o', 'OUT']),
    ('road_classifier', 'train', ['IN', '-o', 'OUT.yaml']),
    ('vehicle_dynamics_estimator', 'estimate', ['IN', '-o', 'OUT']),
]


@pytest.fixture(scope='module')
def bad_bags(tmp_path_factory):
    base = tmp_path_factory.mktemp('bad')
    garbage = base / 'garbage'
    shutil.copytree(ROOT / 'bags' / 'calibration', garbage)
    data = next(p for p in garbage.iterdir() if p.suffix == '.mcap')
    data.write_bytes(b'not an mcap file, whatever its name says')
    wrong = base / 'wrong_type'
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(wrong, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic in ('/vehicle/chassis', '/road/surface', '/ground_truth/road'):
            conn = writer.add_connection(topic, 'std_msgs/msg/String', typestore=store)
            for i in range(3):
                msg = store.types['std_msgs/msg/String'](data=f'not a {topic} message {i}')
                writer.write(conn, 1000 + i, store.serialize_cdr(msg, 'std_msgs/msg/String'))
    return {'missing': base / 'missing', 'garbage': garbage, 'wrong_type': wrong}


# bag_info lists any well-formed bag whatever its types, so wrong types are no error for it.
CASES = [(kind, *tool) for kind in ('missing', 'garbage', 'wrong_type') for tool in TOOLS
         if not (kind == 'wrong_type' and tool[1] == 'bag_info')]


@pytest.mark.parametrize('kind, package, tool, args', CASES, ids=[f'{c[2]}-{c[0]}' for c in CASES])
def test_bad_bag_gets_one_line(bad_bags, tmp_path, kind, package, tool, args):
    bag = bad_bags[kind]
    argv = [str(bag) if a == 'IN' else str(tmp_path / a) if a.startswith('OUT') else a for a in args]
    proc = run_exe(package, tool, *argv, timeout=120)
    assert proc.returncode == 2, (proc.returncode, proc.stdout[-500:], proc.stderr[-2000:])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert 'error' in lines[0] and 'Traceback' not in proc.stderr
    assert not any(Path(a).exists() for a in argv if a.startswith(str(tmp_path / 'OUT')))


def test_bag_info_lists_a_wrong_typed_bag(bad_bags):
    """bag_info is what one runs to see what a bag holds: a wrong type is listed, not refused."""
    import json
    proc = run_exe('friction_fusion', 'bag_info', bad_bags['wrong_type'], '--json')
    assert proc.returncode == 0 and proc.stderr == '', proc.stderr
    topics = json.loads(proc.stdout)['topics']
    assert topics == {t: {'type': 'std_msgs/msg/String', 'count': 3}
                      for t in ('/vehicle/chassis', '/road/surface', '/ground_truth/road')}


def _cut_bag(base: Path, fraction: float) -> Path:
    bag = base / f'cut_{fraction}'
    shutil.copytree(ROOT / 'bags' / 'calibration', bag)
    data = bag / 'calibration.mcap'
    raw = data.read_bytes()
    data.write_bytes(raw[: int(len(raw) * fraction)])
    return bag


@pytest.fixture(scope='module')
def cut_bags(tmp_path_factory):
    """The calibration drive cut by a 'power loss' (no summary, no footer, a chunk cut in two):
    at 6 % of its bytes (about 5 s of drive), and at 92 % (every road type, for train)."""
    base = tmp_path_factory.mktemp('cut')
    short = _cut_bag(base, 0.06)
    outputs = base / 'outputs'
    run_exe('friction_fusion', 'offline', short, '-o', outputs, '--particles', '10', check=True, timeout=180)
    return {'short': short, 'long': _cut_bag(base, 0.92), 'outputs': outputs}


@pytest.mark.parametrize('package, tool, args', TOOLS, ids=[t[1] for t in TOOLS])
def test_cut_bag_is_read_with_one_warning(cut_bags, tmp_path, package, tool, args):
    bag = cut_bags['long' if tool == 'train' else 'short']
    argv = [str(bag) if a == 'IN' else str(tmp_path / a) if a.startswith('OUT') else a for a in args]
    if tool in ('evaluate', 'plot'):
        argv[1] = str(cut_bags['outputs'])
    if tool == 'replay':
        argv += ['--rate', '50']
    proc = run_exe(package, tool, *argv, timeout=180)
    assert proc.returncode == 0, (proc.stdout[-500:], proc.stderr[-2000:])
    assert 'Traceback' not in proc.stderr
    warnings = [line for line in proc.stderr.splitlines() if 'is cut at byte' in line]
    assert len(warnings) == 1, proc.stderr
    assert warnings[0].startswith(f'warning: bag {bag} is cut at byte ') and 'messages read, up to' in warnings[0]
