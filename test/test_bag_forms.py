"""Bags this project did not write, in the forms other recorders leave them: every rosbag2 sqlite3
schema and metadata version, split bags (one file cut, one missing), message-compressed MCAP,
definitions that are empty, unparsable or older than ours, messages that do not decode.

Each is read as a vehicle engineer expects: what is readable is read (with one warning line for
what is odd), or one error line says what is wrong; `reindex` completes the bag.
(Cut MCAP files and killed recorders: test_bag_recovery.py; other recorders' timing and
big-endian CDR: test_foreign_bags.py.)
"""
from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest
import yaml

from conftest import ROOT, run_exe

CALIBRATION = ROOT / 'bags' / 'calibration'
N = 1400   # the first 10 s of the calibration drive


@pytest.fixture(scope='module')
def source():
    """(topic, type, log time, CDR) of the first N messages of the calibration drive."""
    from friction_io.bag import read_bag
    out = []
    for m in read_bag(CALIBRATION, decode=False):
        out.append((m.topic, m.msgtype, m.log_time_ns, m.rawdata))
        if len(out) == N:
            break
    return out


def _read(path, topics=None, report=None):
    from friction_io.bag import read_bag
    return [(m.topic, m.msgtype, m.log_time_ns, m.rawdata) for m in read_bag(path, topics, report=report)]


def _rosbags_read(path):
    from rosbags.highlevel import AnyReader
    from friction_io.bag import typestore
    with AnyReader([Path(path)], default_typestore=typestore()) as reader:
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()]


def _msgdef(msgtype):
    from friction_io.bag import typestore
    return typestore().generate_msgdef(msgtype, ros_version=2)[0]


def _mcap(path: Path, messages, definitions=None, name=None):
    """An MCAP bag file with the mcap package's writer; ``definitions`` overrides schemas' text."""
    from mcap.writer import CompressionType, Writer
    path.mkdir(parents=True, exist_ok=True)
    file = path / (name or f'{path.name}_0.mcap')
    with open(file, 'wb') as handle:
        writer = Writer(handle, chunk_size=16 * 1024, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='another recorder')
        schemas, channels = {}, {}
        for topic, msgtype, log_time, raw in messages:
            if topic not in channels:
                if msgtype not in schemas:
                    text = (definitions or {}).get(msgtype, None)
                    schemas[msgtype] = writer.register_schema(
                        msgtype, 'ros2msg', (_msgdef(msgtype) if text is None else text).encode())
                channels[topic] = writer.register_channel(topic, 'cdr', schemas[msgtype], {})
            writer.add_message(channels[topic], log_time, raw, log_time)
        writer.finish()
    return file


def _sqlite(file: Path, schema: int, messages, journal: str = 'DELETE', qos: str = '', hash_of=None):
    """A rosbag2 sqlite3 file of ``schema`` (1: Foxy's topics table; 2: + QoS; 3: + schema
    table; 4: + definitions and hashes, Iron/Jazzy), as ``ros2 bag record`` of that release;
    ``qos``: each topic's offered_qos_profiles in the table, ``hash_of``: type -> the hash the
    file records (default: the true RIHS01 hash)."""
    from friction_io.bag_metadata import type_hash
    hash_of = hash_of or type_hash
    conn = sqlite3.connect(file)
    conn.execute(f'PRAGMA journal_mode={journal}')
    columns = 'id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL'
    columns += ', offered_qos_profiles TEXT NOT NULL' if schema >= 2 else ''
    columns += ', type_description_hash TEXT NOT NULL' if schema >= 4 else ''
    conn.execute(f'CREATE TABLE topics({columns})')
    conn.execute('CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, '
                 'timestamp INTEGER NOT NULL, data BLOB NOT NULL)')
    if schema >= 3:
        conn.execute('CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL)')
        conn.execute('INSERT INTO schema VALUES (?, ?)', (schema, 'humble'))
    topics = {}
    for topic, msgtype, _, _ in messages:
        topics.setdefault(topic, msgtype)
    if schema >= 4:
        conn.execute('CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, '
                     'encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, '
                     'type_description_hash TEXT NOT NULL)')
        for msgtype in sorted(set(topics.values())):
            conn.execute('INSERT INTO message_definitions(topic_type, encoding, encoded_message_definition, '
                         'type_description_hash) VALUES (?, ?, ?, ?)',
                         (msgtype, 'ros2msg', _msgdef(msgtype), hash_of(msgtype)))
    ids = {}
    for i, (topic, msgtype) in enumerate(topics.items(), 1):
        row = [i, topic, msgtype, 'cdr'] + ([qos] if schema >= 2 else []) + ([hash_of(msgtype)] if schema >= 4 else [])
        conn.execute(f'INSERT INTO topics VALUES ({", ".join("?" * len(row))})', row)
        ids[topic] = i
    conn.commit()
    return conn, ids


def _insert(conn, ids, messages):
    conn.executemany('INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)',
                     [(ids[topic], t, raw) for topic, _, t, raw in messages])
    conn.commit()


def _metadata(bag: Path, version: int, files, messages, qos='', serialization_format='cdr', compression=''):
    """metadata.yaml as rosbag2 of that version writes it (v4 Foxy ... v9 Jazzy); ``qos``: each
    topic's offered_qos_profiles, ``compression``: '' or 'file' (zstd)."""
    topics = {}
    for topic, msgtype, _, _ in messages:
        topics.setdefault(topic, msgtype)
    start, end = messages[0][2], messages[-1][2]
    info = {'version': version, 'storage_identifier': 'sqlite3', 'relative_file_paths': files,
            'duration': {'nanoseconds': end - start}, 'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': len(messages), 'compression_format': 'zstd' if compression else '',
            'compression_mode': compression,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t, 'type': mt, 'serialization_format': serialization_format,
                                    'offered_qos_profiles': qos},
                 'message_count': sum(1 for m in messages if m[0] == t)} for t, mt in topics.items()]}
    if version >= 5:
        info['files'] = [{'path': f, 'starting_time': {'nanoseconds_since_epoch': start},
                          'duration': {'nanoseconds': end - start}, 'message_count': 0} for f in files]
    if version >= 6:
        info['custom_data'] = {}
    if version >= 8:
        info['ros_distro'] = 'jazzy'
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': info}))


@pytest.mark.parametrize('version, schema', [(4, 1), (5, 2), (6, 3), (7, 3), (8, 4), (9, 4)])
def test_sqlite3_of_every_rosbag2_version_is_read_and_reindexed(tmp_path, source, version, schema):
    bag = tmp_path / f'v{version}'
    bag.mkdir()
    conn, ids = _sqlite(bag / 'v_0.db3', schema, source)
    _insert(conn, ids, source)
    conn.close()
    _metadata(bag, version, ['v_0.db3'], source)
    assert _read(bag) == source
    # reindex read only Jazzy's topics table (type_description_hash) before: v4-v7 were an error
    (bag / 'metadata.yaml').unlink()
    proc = run_exe('friction_fusion', 'reindex', bag)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['messages'] == N
    assert _rosbags_read(bag) == source


def test_sqlite3_without_metadata_is_read_from_its_files(tmp_path, source, capsys):
    """`ros2 bag record` writes metadata.yaml when it stops: a power cut leaves only the .db3."""
    bag = tmp_path / 'unclosed'
    bag.mkdir()
    conn, ids = _sqlite(bag / 'unclosed_0.db3', 4, source)
    _insert(conn, ids, source)
    conn.close()
    capsys.readouterr()
    assert _read(bag) == source
    assert _read(bag / 'unclosed_0.db3') == source   # the bare file too
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and 'no metadata.yaml' in err[0] and 'a bare .db3 file' in err[1], err
    assert not (bag / 'metadata.yaml').exists()      # reading changes nothing
    proc = run_exe('friction_fusion', 'bag_info', bag, '--json')
    assert proc.returncode == 0 and json.loads(proc.stdout)['messages'] == N


def test_split_bags_are_read_and_reindexed(tmp_path, source):
    """`ros2 bag record --max-bag-size` writes several files; a power cut cuts the last."""
    half = N // 2
    mcap = tmp_path / 'split_mcap'
    _mcap(mcap, source[:half], name='split_mcap_0.mcap')
    last = _mcap(mcap, source[half:], name='split_mcap_1.mcap')
    last.write_bytes(last.read_bytes()[:int(last.stat().st_size * 0.6)])
    db3 = tmp_path / 'split_db3'
    db3.mkdir()
    for k, part in enumerate((source[:half], source[half:])):
        conn, ids = _sqlite(db3 / f'split_db3_{k}.db3', 4, part)
        _insert(conn, ids, part)
        conn.close()
    _metadata(db3, 9, ['split_db3_0.db3', 'split_db3_1.db3'], source)
    cut = _read(mcap)
    assert half < len(cut) < N and cut == source[:len(cut)]
    assert _read(db3) == source
    for bag, ext, expected in ((mcap, 'mcap', cut), (db3, 'db3', source)):
        (bag / 'metadata.yaml').unlink(missing_ok=True)
        proc = run_exe('friction_fusion', 'reindex', bag)
        assert proc.returncode == 0, proc.stderr
        summary = json.loads(proc.stdout)
        assert summary['messages'] == len(expected) and len(summary['files']) == 2
        files = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['files']
        assert [f['path'] for f in files] == [f'{bag.name}_0.{ext}', f'{bag.name}_1.{ext}']
        assert [f['message_count'] for f in files] == [half, len(expected) - half]
        assert _rosbags_read(bag) == expected


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_a_file_metadata_names_but_missing_is_left_out_with_a_warning(tmp_path, source, storage, capsys):
    half = N // 2
    bag = tmp_path / storage
    bag.mkdir()
    if storage == 'mcap':
        _mcap(bag, source[:half], name='b_0.mcap')
        files = ['b_0.mcap', 'b_1.mcap']
    else:
        conn, ids = _sqlite(bag / 'b_0.db3', 4, source[:half])
        _insert(conn, ids, source[:half])
        conn.close()
        files = ['b_0.db3', 'b_1.db3']
    _metadata(bag, 9, files, source)
    capsys.readouterr()
    assert _read(bag) == source[:half]   # sqlite3 was an error ("Some database files are missing")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and f'metadata.yaml names {files[1]}, not there' in err[0], err


def test_message_compressed_mcap_reads_like_the_original(tmp_path, source):
    """`ros2 bag record --compression-mode message`: each message zstd-compressed in the file."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from friction_io.bag import typestore
    writer = Writer(tmp_path / 'compressed', version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for topic, msgtype, log_time, raw in source:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=typestore())
            writer.write(conns[topic], log_time, raw)
    assert _read(tmp_path / 'compressed') == source


def test_messages_that_do_not_decode_are_skipped_and_counted(tmp_path, source):
    from friction_io.bag import BagReport
    from friction_io.cli import UserError
    roads = [i for i, m in enumerate(source) if m[0] == '/road/surface']
    broken = list(source)
    for i in roads[10:12]:
        topic, msgtype, t, raw = broken[i]
        broken[i] = (topic, msgtype, t, raw[:len(raw) // 3])   # cut short
    chassis = next(i for i, m in enumerate(source) if m[0] == '/vehicle/chassis')
    broken[chassis] = broken[chassis][:3] + (b'',)              # empty
    bad = set(roads[10:12]) | {chassis}
    _mcap(tmp_path / 'two', broken)
    report = BagReport()
    assert _read(tmp_path / 'two', report=report) == [m for i, m in enumerate(source) if i not in bad]
    assert {t: c for t, (c, _, _) in report.malformed.items()} == {'/road/surface': 2, '/vehicle/chassis': 1}
    proc = run_exe('vehicle_dynamics_estimator', 'estimate', tmp_path / 'two', '-o', tmp_path / 'est')
    assert proc.returncode == 0, proc.stderr     # was exit 2: one bad message refused the whole drive
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    samples = sum(1 for m in source if m[0] == '/vehicle/chassis')
    assert lines == [f'warning: bag {tmp_path / "two"}: 1 of {samples} messages on /vehicle/chassis '
                     'do not decode, skipped (the first at log time '
                     f'{source[chassis][2]} ns: SerdeError: Invalid or unsupported CDR encapsulation.)'], lines
    assert json.loads(proc.stdout)['chassis_samples'] == samples - 1
    # Most of a topic not decoding is no damage: the definition is not the one it was written with.
    for i in roads[:12]:
        topic, msgtype, t, raw = broken[i]
        broken[i] = (topic, msgtype, t, raw[:5])
    _mcap(tmp_path / 'many', broken)
    with pytest.raises(UserError, match=r'10 of 10 friction_msgs/msg/RoadSurfaceMeasurement messages on '
                                        r'/road/surface do not decode'):
        _read(tmp_path / 'many', ['/road/surface'])


def test_definitions_empty_unparsable_or_older_than_ours(tmp_path, source):
    from friction_io.cli import UserError
    widget = [(m[0].replace('/ground_truth/road', '/acme/widget'), 'acme_msgs/msg/Widget', m[2], m[3])
              for m in source if m[0] == '/ground_truth/road']
    drive = sorted(source + widget, key=lambda m: m[2])
    inputs = ['/vehicle/chassis', '/road/surface']
    expected = [m for m in source if m[0] in inputs]
    # a recorder that stored no definition text for our types: ours are used
    empty = {t: '' for t in ('friction_msgs/msg/ChassisSignals', 'friction_msgs/msg/RoadSurfaceMeasurement')}
    _mcap(tmp_path / 'empty', drive, {**empty, 'acme_msgs/msg/Widget': 'float32 level\n'})
    assert _read(tmp_path / 'empty', inputs) == expected
    # another tool's topic whose definition rosbags cannot parse: only an error if it is read
    _mcap(tmp_path / 'unparsable', drive, {'acme_msgs/msg/Widget': 'int32 x\nfloat32[ y\n'})
    assert _read(tmp_path / 'unparsable', inputs) == expected   # was an error for the whole bag
    with pytest.raises(UserError, match='unreadable message definition of acme_msgs/msg/Widget') as error:
        _read(tmp_path / 'unparsable', ['/acme/widget'])
    assert '\n' not in str(error.value)
    # our message recorded with an older definition (a field fewer): one line, not 8000 samples
    # silently rejected as malformed by the estimator
    old = _msgdef('friction_msgs/msg/ChassisSignals').replace('float64 yaw_rate', 'float64 yaw_rate_old')
    _mcap(tmp_path / 'old', source, {'friction_msgs/msg/ChassisSignals': old})
    proc = run_exe('vehicle_dynamics_estimator', 'estimate', tmp_path / 'old', '-o', tmp_path / 'est')
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f'vehicle_dynamics_estimator estimate: error: bag {tmp_path / "old"}: its definition of '
        'friction_msgs/msg/ChassisSignals (topic /vehicle/chassis) lacks field(s) yaw_rate of this '
        'friction_msgs; it was recorded with another version of the messages']
    assert not (tmp_path / 'est').exists()


def test_an_empty_directory_or_file_is_said_so(tmp_path):
    from friction_io.cli import UserError
    (tmp_path / 'empty').mkdir()
    with pytest.raises(UserError, match=r'holds no bag file \(.mcap, .db3\) and no metadata.yaml'):
        _read(tmp_path / 'empty')
    (tmp_path / 'zero').mkdir()
    (tmp_path / 'zero' / 'zero_0.mcap').write_bytes(b'')
    proc = run_exe('friction_fusion', 'offline', tmp_path / 'zero', '-o', tmp_path / 'out')
    assert proc.returncode == 2 and not (tmp_path / 'out').exists()
    assert proc.stderr.strip().splitlines() == [
        f'friction_fusion offline: error: bag {tmp_path / "zero"} lacks topic(s) /vehicle/chassis, '
        '/road/surface (it has: none; zero_0.mcap is empty (0 bytes))']


# ---- the forms of rosbag2's own test bags (github.com/ros2/rosbag2), written here ----

M = 300   # messages per bag: these tests are about forms, not volume
# offered_qos_profiles as rosbag2 of Foxy to Humble serialises them (a YAML list in a string)
QOS_RECORDED = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n'
                '    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n'
                '  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n'
                '  avoid_ros_namespace_conventions: false')
QOS_OFFERED_TWICE = QOS_RECORDED.replace('depth: 0', 'depth: 1') + '\n' + QOS_RECORDED.replace('depth: 0', 'depth: 2')


def _form(bag: Path, form: str, messages) -> Path:
    """One form of rosbag2's test bags; returns what a user would hand the tools."""
    bag.mkdir()
    if form == 'qos_differs':          # rosbag2_py sqlite3/convert_a: table QoS '', metadata's two profiles
        conn, ids = _sqlite(bag / 'rewriter_a_0.db3', 2, messages)
        _insert(conn, ids, messages)
        conn.close()
        _metadata(bag, 5, ['rewriter_a_0.db3'], messages, qos=QOS_OFFERED_TWICE)
    elif form == 'foxy_wal':           # rosbag2_py sqlite3/talker: v4, WAL, no hashes, -shm left
        conn, ids = _sqlite(bag / 'talker.db3', 4, messages, journal='WAL', qos=QOS_RECORDED,
                            hash_of=lambda msgtype: '')
        _insert(conn, ids, messages)
        conn.execute('PRAGMA wal_checkpoint(TRUNCATE)')
        shutil.copy(bag / 'talker.db3-shm', bag / 'kept.shm')   # as the closed recorder left them
        conn.close()
        (bag / 'kept.shm').rename(bag / 'talker.db3-shm')
        (bag / 'talker.db3-wal').write_bytes(b'')
        _metadata(bag, 4, ['talker.db3'], messages, qos=QOS_RECORDED.replace('durability: 2', 'durability: 1'))
    elif form == 'bare':               # rosbag2_cpp bags/topics_and_services.db3: Jazzy schema, no directory
        conn, ids = _sqlite(bag / 'topics_and_services.db3', 4, messages, qos=QOS_RECORDED)
        _insert(conn, ids, messages)
        conn.close()
        return bag / 'topics_and_services.db3'
    elif form == 'split_no_metadata':  # rosbag2_py sqlite3/reindex_test_bags/multiple_files
        for k, part in enumerate((messages[:M // 3], messages[M // 3:2 * M // 3], messages[2 * M // 3:])):
            conn, ids = _sqlite(bag / f'{bag.name}_{k}.db3', 2, part, qos=QOS_RECORDED)
            _insert(conn, ids, part)
            conn.close()
    return bag


@pytest.mark.parametrize('form', ['qos_differs', 'foxy_wal', 'bare', 'split_no_metadata'])
def test_rosbag2s_own_sqlite3_forms_are_read_in_full_and_reindexed(tmp_path, source, form, capsys):
    """rosbags, matching metadata.yaml's QoS and hashes against the table's, drops what differs
    without a word; every message is read here, and reindex leaves a bag every reader reads,
    with no -shm/-wal beside it."""
    from friction_fusion.bags.bag_info import summarise
    from friction_fusion.bags.reindex import reindex
    messages = source[:M]
    bag = _form(tmp_path / 'bag', form, messages)
    assert _read(bag) == messages
    assert summarise(bag)['messages'] == M
    directory = bag.parent if bag.is_file() else bag
    if form in ('qos_differs', 'foxy_wal'):
        assert _rosbags_read(bag) == []        # the form is the one that read as empty
    assert reindex(directory)['messages'] == M
    assert sorted(p.name for p in directory.iterdir() if p.name.endswith(('-shm', '-wal'))) == []
    assert _read(directory) == messages and summarise(directory)['messages'] == M
    assert sorted(_rosbags_read(directory)) == sorted(messages)   # rosbags orders ties its own way
    err = capsys.readouterr().err
    assert ('no metadata.yaml' in err) == (form == 'split_no_metadata'), err
    assert ('a bare .db3 file' in err) == (form == 'bare'), err


def test_a_declared_foreign_serialization_is_counted_and_refused_for_decoding(tmp_path, source):
    """rosbag2_tests sqlite3/wrong_rmw_test: metadata.yaml says 'wrong_format', the table 'cdr'."""
    from friction_fusion.bags.bag_info import summarise
    from friction_io.cli import UserError
    messages = source[:M]
    bag = tmp_path / 'wrong_rmw'
    bag.mkdir()
    conn, ids = _sqlite(bag / 'wrong_rmw_0.db3', 2, messages)
    _insert(conn, ids, messages)
    conn.close()
    _metadata(bag, 4, ['wrong_rmw_0.db3'], messages, serialization_format='wrong_format')
    assert summarise(bag)['messages'] == M
    with pytest.raises(UserError, match=r"topic /\S+ is serialized as 'wrong_format', not CDR"):
        _read(bag)


def test_sqlite3_messages_that_read_as_nothing_are_never_silent(tmp_path, source, capsys):
    """A file whose messages name topic ids its topics table lacks (damaged, hand-edited): one
    warning line, and reindex says it too; a type nobody defines is one error line."""
    from friction_fusion.bags.reindex import reindex
    from friction_io.cli import UserError
    messages = source[:M]
    bag = tmp_path / 'orphans'
    bag.mkdir()
    conn, ids = _sqlite(bag / 'orphans_0.db3', 2, messages)
    _insert(conn, {topic: i + 100 for topic, i in ids.items()}, messages)
    conn.close()
    capsys.readouterr()
    assert _read(bag) == []
    err = capsys.readouterr().err.splitlines()
    assert any(f'{M} messages name a topic id that no topics table holds' in line for line in err), err
    assert reindex(bag)['messages'] == 0
    # a type neither the bag (schema 2: no definitions) nor this installation defines
    widget = [('/acme/widget', 'acme_msgs/msg/Widget', t, raw) for _, _, t, raw in messages[:20]]
    foreign = tmp_path / 'foreign'
    foreign.mkdir()
    conn, ids = _sqlite(foreign / 'foreign_0.db3', 2, messages + widget)
    _insert(conn, ids, sorted(messages + widget, key=lambda m: m[2]))
    conn.close()
    inputs = ['/vehicle/chassis', '/road/surface']
    assert _read(foreign, inputs) == [m for m in messages if m[0] in inputs]
    with pytest.raises(UserError, match='acme_msgs/msg/Widget, which neither the bag nor this installation '
                                        'defines') as error:
        _read(foreign)
    assert '\n' not in str(error.value)


def test_a_file_compressed_sqlite3_bag_is_read_in_full(tmp_path, source):
    """`ros2 bag record --compression-mode file`: each .db3 zstd-compressed whole (.db3.zstd)."""
    import zstandard
    messages = source[:M]
    bag = tmp_path / 'compressed'
    bag.mkdir()
    conn, ids = _sqlite(tmp_path / 'c_0.db3', 4, messages, qos=QOS_RECORDED)
    _insert(conn, ids, messages)
    conn.close()
    (bag / 'c_0.db3.zstd').write_bytes(zstandard.ZstdCompressor().compress((tmp_path / 'c_0.db3').read_bytes()))
    _metadata(bag, 5, ['c_0.db3.zstd'], messages, compression='file')
    assert _read(bag) == messages
