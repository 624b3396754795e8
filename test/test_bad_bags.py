"""Every bag tool meets a missing, truncated or wrong-typed bag with one clear line and exit 2."""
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
    truncated = base / 'truncated'
    shutil.copytree(ROOT / 'bags' / 'calibration', truncated)
    data = next(p for p in truncated.iterdir() if p.suffix == '.mcap')
    raw = data.read_bytes()
    data.write_bytes(raw[: len(raw) // 3])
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
    return {'missing': base / 'missing', 'truncated': truncated, 'wrong_type': wrong}


# bag_info lists any well-formed bag whatever its types, so wrong types are no error for it.
CASES = [(kind, *tool) for kind in ('missing', 'truncated', 'wrong_type') for tool in TOOLS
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
