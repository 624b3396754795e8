"""Bags that survive a power cut: a killed recorder, a bag cut anywhere, a chunk with flipped bytes."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, run_exe, start_exe, stop_process, wait_for_line
from friction_io.bag import TOPICS

CALIBRATION = ROOT / 'bags' / 'calibration'


def _messages(path, topics=None, report=None):
    from friction_io.bag import read_bag
    return [(m.topic, m.log_time_ns, m.rawdata) for m in read_bag(path, topics, report=report)]


def _raw_messages(bag):
    """(topic, log time, CDR bytes) straight from the tolerant MCAP walk, without decoding."""
    from friction_io import mcap_scan
    layout = mcap_scan.scan(next(bag.glob('*.mcap')))
    return [(layout.channels[cid].topic, t, bytes(data))
            for _, cid, t, data in mcap_scan.messages([layout], [set(layout.channels)], lambda *_: None)]


def _cut_copy(source: Path, dest: Path, size: int) -> Path:
    shutil.copytree(source, dest)
    data = next(dest.glob('*.mcap'))
    data.write_bytes(data.read_bytes()[:size])
    return dest


@pytest.fixture(scope='module')
def full_calibration():
    return _messages(CALIBRATION)


def test_cut_at_seeded_offsets_reads_a_growing_prefix(tmp_path, full_calibration, capsys):
    from friction_fusion.bags.bag_info import main as bag_info
    from friction_io.cli import run_cli
    size = next(CALIBRATION.glob('*.mcap')).stat().st_size
    rng = np.random.default_rng(12)
    offsets = sorted({0, 5, 30, *rng.integers(0, size, 17).tolist()})
    counts = []
    for offset in offsets:
        bag = _cut_copy(CALIBRATION, tmp_path / f'cut_{offset}', offset)
        code = run_cli(bag_info, [str(bag), '--json'], prog='bag_info')
        out, err = capsys.readouterr()
        assert code == 0 and 'Traceback' not in err, err
        summary = json.loads(out.strip().splitlines()[-1])
        assert summary['truncated'] is True and summary['cut'][0]['byte'] <= offset
        assert len([line for line in err.splitlines() if 'is cut at byte' in line]) == 1, err
        read = _raw_messages(bag)
        assert summary['messages'] == len(read)
        # what is read is exactly the start of the drive: nothing invented, nothing skipped
        assert read == full_calibration[:len(read)]
        counts.append(len(read))
        shutil.rmtree(bag)
    assert counts == sorted(counts), counts
    assert counts[0] == 0 and counts[-1] > 0.5 * len(full_calibration)


def test_offline_on_a_cut_bag_gives_the_uncut_outputs_up_to_the_cut(tmp_path):
    # The uncut drive: the first 12 s of calibration, reindexed into a complete bag.
    uncut = _cut_copy(CALIBRATION, tmp_path / 'uncut', 210_000)
    reindexed = run_exe('friction_fusion', 'reindex', uncut, check=True)
    assert json.loads(reindexed.stdout.strip().splitlines()[-1])['files'][0]['rewritten'] is True
    size = next(uncut.glob('*.mcap')).stat().st_size
    cut = _cut_copy(uncut, tmp_path / 'cut', int(size * np.random.default_rng(3).uniform(0.4, 0.8)))
    for bag, out in ((uncut, 'out_uncut'), (cut, 'out_cut')):
        proc = run_exe('friction_fusion', 'offline', bag, '-o', tmp_path / out, '--particles', '10')
        assert proc.returncode == 0 and 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    cut_inputs = _messages(cut)
    last_input = cut_inputs[-1][1]
    assert 0 < len(cut_inputs) < len(_messages(uncut))
    # Every output up to the cut is the uncut run's, byte for byte. Two topics depend by design
    # on what comes later: the retrospective history of the final best particle (left out), and
    # the fixed-lag marginal's last `fixed_lag` (20) messages, which the end of the bag publishes
    # from the final posterior (all earlier smoothed messages must be equal).
    smoothed, lag = '/road/classification_smoothed', 20
    live = [t for t in TOPICS if t.startswith(('/friction/', '/road/'))
            and t not in (smoothed, '/road/classification_retrospective', '/road/surface')]
    uncut_outputs = [m for m in _messages(tmp_path / 'out_uncut', live) if m[1] <= last_input]
    cut_outputs = _messages(tmp_path / 'out_cut', live)
    assert len(cut_outputs) > 1000
    assert cut_outputs == uncut_outputs
    cut_smoothed = _messages(tmp_path / 'out_cut', [smoothed])[:-lag]
    uncut_smoothed = _messages(tmp_path / 'out_uncut', [smoothed])[:len(cut_smoothed)]
    assert len(cut_smoothed) > 100 and cut_smoothed == uncut_smoothed


def test_flipped_bytes_skip_one_chunk_and_reindex_drops_it(tmp_path, full_calibration, capsys):
    from friction_io.bag import BagReport
    from friction_io.bag_stream import FlushingBagWriter
    from friction_io.mcap_scan import _chunk_records, scan
    from mcap.records import Message
    bag = tmp_path / 'chunked'
    with FlushingBagWriter(bag, chunk_bytes=32 * 1024) as writer:
        for topic, log_time, raw in full_calibration:
            writer.write_raw(topic, raw, log_time, TOPICS[topic])
    layout = scan(next(bag.glob('*.mcap')))
    assert layout.complete and len(layout.chunks) > 20
    victim = layout.chunks[len(layout.chunks) // 2]
    in_victim = {(r.log_time, bytes(r.data)) for r in _chunk_records(victim) if isinstance(r, Message)}
    data = bytearray(layout.path.read_bytes())
    middle = victim.data_offset + len(victim.data) // 2
    data[middle:middle + 4] = bytes(b ^ 0x5A for b in data[middle:middle + 4])
    layout.path.write_bytes(bytes(data))
    (bag / 'metadata.yaml').unlink()   # a bag whose metadata never got written is read too
    capsys.readouterr()
    report = BagReport()
    read = _messages(bag, report=report)
    err = capsys.readouterr().err
    assert [offset for _, offset, _ in report.bad_chunks] == [victim.offset]
    assert len([line for line in err.splitlines() if 'skipped' in line]) == 1, err
    assert 'crc' in report.bad_chunks[0][2].lower()
    kept = [m for m in full_calibration if (m[1], m[2]) not in in_victim]
    assert 100 < len(full_calibration) - len(kept) < 1000 and read == kept

    proc = run_exe('friction_fusion', 'reindex', bag, check=True)
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary['messages'] == len(kept)
    assert [c['byte'] for c in summary['files'][0]['chunks_dropped']] == [victim.offset]
    assert _rosbags_count(bag) == len(kept) == len(_messages(bag))


def _rosbags_count(bag):
    from rosbags.highlevel import AnyReader
    from friction_io.bag import typestore
    with AnyReader([bag], default_typestore=typestore()) as reader:
        return sum(1 for _ in reader.messages())


def test_recorder_killed_keeps_everything_up_to_its_last_flush(tmp_path, full_calibration):
    flush_every = 0.5
    out = tmp_path / 'rec'
    topics = ('/vehicle/chassis', '/road/surface')
    recorder = start_exe('friction_fusion', 'record', '-o', out, *topics, '--flush-every', flush_every,
                         '--discover', '0')
    replay = None
    try:
        wait_for_line(recorder.stderr, 'record: ready', timeout=60)
        assert (out / 'metadata.yaml').exists()   # valid from the start
        replay = start_exe('friction_fusion', 'replay', CALIBRATION, '--topics', *topics, '--rate', '2')
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _recorded(out) < 800:
            time.sleep(0.2)
        time.sleep(1.3)
        killed_ns = time.time_ns()
        os.killpg(recorder.pid, signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        if replay is not None:
            stop_process(replay)
        stop_process(recorder)
    info = run_exe('friction_fusion', 'bag_info', out, '--json')
    assert info.returncode == 0 and 'Traceback' not in info.stderr, info.stderr
    summary = json.loads(info.stdout.strip().splitlines()[-1])
    assert summary['truncated'] is True
    # Everything received up to the last flush is there: at most --flush-every (plus the time
    # the flush takes and a loaded machine's scheduling) is lost.
    lost_s = (killed_ns - summary['last_log_time_ns']) * 1e-9
    assert 0 <= lost_s <= flush_every + 0.5, lost_s
    # ... and it is the drive's start, gap-free.
    from friction_io.bag import read_bag
    read = _messages(out)
    for topic in topics:
        sent = [m.stamp_ns for m in read_bag(CALIBRATION, [topic])]
        got = [m.stamp_ns for m in read_bag(out, [topic])]
        assert len(got) > 100 and got == sent[:len(got)], topic
    proc = run_exe('friction_fusion', 'reindex', out, check=True)
    reindexed = json.loads(proc.stdout.strip().splitlines()[-1])
    assert reindexed['messages'] == summary['messages'] == len(read)
    assert reindexed['files'][0]['cut_at_byte'] == summary['cut'][0]['byte']
    assert _rosbags_count(out) == len(read)
    assert json.loads(run_exe('friction_fusion', 'bag_info', out, '--json').stdout)['truncated'] is False


def _recorded(bag: Path) -> int:
    import yaml
    try:
        return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['message_count']
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0


def test_sqlite3_recording_killed_keeps_its_last_commit(tmp_path, full_calibration):
    """The flushing writer on sqlite3 storage commits at each flush; a process that dies right
    after leaves every committed message, and reindex rebuilds a lost metadata.yaml."""
    import sys
    out = tmp_path / 'sq'
    code = f'''
import os
from friction_io.bag import TOPICS, read_bag
from friction_io.bag_stream import FlushingBagWriter
writer = FlushingBagWriter({str(out)!r}, storage='sqlite3').__enter__()
for n, m in enumerate(read_bag({str(CALIBRATION)!r}, decode=False), 1):
    writer.write_raw(m.topic, m.rawdata, m.log_time_ns, TOPICS[m.topic])
    if n % 1000 == 0:
        writer.flush()
    if n == 2500:
        os._exit(0)   # killed: 500 messages after the last commit
'''
    subprocess.run([sys.executable, '-c', code], check=True, timeout=120)
    assert _messages(out) == full_calibration[:2000]
    (out / 'metadata.yaml').unlink()
    assert _messages(out) == full_calibration[:2000]   # read from the .db3 (was an error line)
    proc = run_exe('friction_fusion', 'reindex', out, check=True)
    assert json.loads(proc.stdout.strip().splitlines()[-1])['messages'] == 2000
    assert _messages(out) == full_calibration[:2000]


def test_sqlite3_write_ahead_log_left_by_a_power_cut(tmp_path, full_calibration, capsys):
    """`ros2 bag record --storage-preset-profile resilient` writes sqlite3 in WAL mode: committed
    transactions sit in FILE.db3-wal until a checkpoint. A power cut leaves the log unmerged, its
    last transaction maybe torn. rosbags opens the file immutable and sees none of the log; every
    committed message is read here (one warning line), and reindex merges the log."""
    import sqlite3
    from friction_io.bag import BagReport
    from friction_io.bag_stream import FlushingBagWriter
    source = full_calibration[:3000]
    closed = tmp_path / 'closed'
    with FlushingBagWriter(closed, storage='sqlite3') as writer:   # the schema and definitions
        for topic, log_time, raw in source[:1000]:
            writer.write_raw(topic, raw, log_time, TOPICS[topic])
    bag = tmp_path / 'wal'
    bag.mkdir()
    shutil.copy(closed / 'metadata.yaml', bag / 'metadata.yaml')
    db = tmp_path / 'closed.db3'
    shutil.copy(closed / 'closed.db3', db)
    conn = sqlite3.connect(db)
    conn.execute('PRAGMA journal_mode=WAL')
    conn.execute('PRAGMA wal_autocheckpoint=0')   # the recorder's log is never checkpointed
    topic_ids = dict((name, i) for i, name in conn.execute('SELECT id, name FROM topics'))
    sizes = []
    for batch in (source[1000:2000], source[2000:3000]):   # two commits, in the log only
        conn.executemany('INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)',
                         [(topic_ids[topic], t, raw) for topic, t, raw in batch])
        conn.commit()
        sizes.append(Path(f'{db}-wal').stat().st_size)
    # the power cut: the files as they are on disk, the log torn inside its last transaction
    shutil.copy(db, bag / 'closed.db3')
    log = Path(f'{db}-wal').read_bytes()
    (bag / 'closed.db3-wal').write_bytes(log[:(sizes[0] + sizes[1]) // 2])
    conn.close()
    assert len(_rosbags_messages(bag)) == 1000          # what rosbags alone reads
    capsys.readouterr()
    report = BagReport()
    assert _messages(bag, report=report) == source[:2000]   # every committed message, in order
    err = capsys.readouterr().err.splitlines()
    assert err == [f'warning: bag {bag}: the write-ahead log of closed.db3 not merged: read from its '
                   'files, every committed message (friction_fusion reindex completes the bag)'], err
    assert report.unclosed and (bag / 'closed.db3-wal').stat().st_size > 0   # the bag is untouched
    proc = run_exe('friction_fusion', 'reindex', bag, check=True)
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary['messages'] == 2000 and summary['files'][0]['wal_merged'] is True
    assert not (bag / 'closed.db3-wal').exists() or (bag / 'closed.db3-wal').stat().st_size == 0
    assert len(_rosbags_messages(bag)) == 2000
    capsys.readouterr()
    assert _messages(bag) == source[:2000] and capsys.readouterr().err == ''


def _rosbags_messages(bag):
    from rosbags.highlevel import AnyReader
    from friction_io.bag import typestore
    with AnyReader([bag], default_typestore=typestore()) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def test_chunks_read_one_after_another_come_in_the_merge_order(monkeypatch):
    """A lone file whose chunks follow one another in time is read chunk after chunk; the order is
    the heap merge's, message for message, also when a chunk's messages stray outside the time
    range its header gives (from there on the merge takes over)."""
    from friction_io import mcap_scan
    path = next(CALIBRATION.glob('*.mcap'))

    def read(stray_chunk=None, merge=False):
        layout = mcap_scan.scan(path)
        if stray_chunk is not None:          # a header that claims less than its chunk holds
            chunk = layout.chunks[stray_chunk]
            chunk.end_ns = chunk.start_ns
        with monkeypatch.context() as patch:
            if merge:
                patch.setattr(mcap_scan, '_sequential_chunks', lambda *_: None)
            else:
                assert mcap_scan._sequential_chunks([layout], [set(layout.channels)]) is not None
            return [(cid, t, bytes(data)) for _, cid, t, data in
                    mcap_scan.messages([layout], [set(layout.channels)], lambda *_: None)]

    merged = read(merge=True)
    assert len(merged) == 11200 and read() == merged
    assert [t for _, t, _ in merged] == sorted(t for _, t, _ in merged)
    assert read(stray_chunk=0) == read(stray_chunk=0, merge=True)
