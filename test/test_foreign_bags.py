"""Bags written by other tools than ours give exactly the results of ours.

A recorder on a car (``ros2 bag record``) does not write what the simulator writes: the log time
is the receive time (later than the header stamp, jittered, so the two input topics interleave
differently), other topics are recorded alongside (/tf, /rosout), frames are named, the storage
may be sqlite3, and CDR may even be big-endian. The same drive is rewritten here with rosbags'
own Writer in such forms, and `friction_fusion offline` must give the same estimates as on our
bag: it processes by header stamp, decodes with the definitions the bag carries, and ignores
topics it does not use.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT, run_exe

INPUTS = ('/vehicle/chassis', '/road/surface', '/ground_truth/road')
SECONDS = 40.0
# what is compared is reading, not filtering: few particles do (the same seed on both sides)
OFFLINE = ('--particles', '10', '--seed', '0')


def _source_messages():
    from friction_io.bag import read_bag
    messages = list(read_bag(ROOT / 'bags' / 'paper', INPUTS))
    t0 = messages[0].stamp_ns
    return [m for m in messages if m.stamp_ns < t0 + SECONDS * 1e9]


def _rewrite(messages, path, storage, little_endian, jitter, extras, frame):
    """``messages`` through rosbags' Writer: log time = stamp + receive delay (jitter), extra
    topics, a frame id, CDR of the given endianness."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from friction_io.bag import typestore
    store = typestore()
    rng = np.random.default_rng(3)
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    rows = []
    for m in messages:
        msg = m.msg
        if frame and hasattr(msg, 'header'):
            msg.header.frame_id = frame
        delay = int(rng.uniform(0.2e6, 12e6)) if jitter else 0      # 0.2-12 ms receive delay
        rows.append((m.stamp_ns + delay, m.topic, m.msgtype, msg))
    if extras:
        Log, Time = store.types['rcl_interfaces/msg/Log'], store.types['builtin_interfaces/msg/Time']
        TF = store.types['tf2_msgs/msg/TFMessage']
        for k in range(int(SECONDS)):
            stamp = messages[0].stamp_ns + k * 10**9 + 123
            rows.append((stamp, '/rosout', 'rcl_interfaces/msg/Log',
                         Log(stamp=Time(sec=stamp // 10**9, nanosec=stamp % 10**9), level=20,
                             name='driver', msg=f'tick {k}', file='', function='', line=0)))
            rows.append((stamp + 7, '/tf', 'tf2_msgs/msg/TFMessage', TF(transforms=[])))
    rows.sort(key=lambda r: r[0])
    with Writer(path, version=8 if storage == 'sqlite3' else 9, storage_plugin=plugin) as writer:
        conns = {}
        for log_time, topic, msgtype, msg in rows:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], log_time,
                         bytes(store.serialize_cdr(msg, msgtype, little_endian=little_endian)))


def _estimates(path):
    from friction_io.bag import read_bag
    from friction_io.convert import message_to_fields
    return sorted((message_to_fields(m.msg) for m in read_bag(path, ['/friction/estimate'])),
                  key=lambda f: f['stamp_ns'])


@pytest.fixture(scope='module')
def ours(tmp_path_factory):
    from friction_io.bag import BagWriter
    tmp = tmp_path_factory.mktemp('ours')
    with BagWriter(tmp / 'in') as writer:
        for m in _source_messages():
            writer.write_raw(m.topic, m.rawdata, m.log_time_ns, m.msgtype)
    proc = run_exe('friction_fusion', 'offline', tmp / 'in', '-o', tmp / 'out', *OFFLINE, check=True, timeout=300)
    return _estimates(tmp / 'out'), json.loads(proc.stdout.strip().splitlines()[-1])


VARIANTS = {
    'sqlite3_received_late_with_other_topics': dict(storage='sqlite3', little_endian=True, jitter=True,
                                                    extras=True, frame='base_link'),
    'mcap_big_endian_cdr': dict(storage='mcap', little_endian=False, jitter=False, extras=False, frame=''),
}


@pytest.mark.parametrize('variant', list(VARIANTS))
def test_foreign_bag_gives_our_estimates(ours, tmp_path, variant):
    expected, summary = ours
    _rewrite(_source_messages(), tmp_path / 'in', **VARIANTS[variant])
    proc = run_exe('friction_fusion', 'offline', tmp_path / 'in', '-o', tmp_path / 'out', *OFFLINE, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = _estimates(tmp_path / 'out')
    assert len(got) == len(expected) == summary['written']['/friction/estimate'] > 700
    for a, b in zip(got, expected):
        assert a['stamp_ns'] == b['stamp_ns']
        for key in ('type_mu', 'type_mu_variance', 'type_mu_lower_quantile'):
            np.testing.assert_array_equal(a[key], b[key])
        for key in ('road_type', 'mu', 'mu_variance', 'mu_lower_quantile', 'synchronized'):
            assert a[key] == b[key], key
    evaluation = run_exe('friction_fusion', 'evaluate', tmp_path / 'in', tmp_path / 'out', '--json', check=True)
    assert json.loads(evaluation.stdout)['classification_filtered']['steps'] > 700
