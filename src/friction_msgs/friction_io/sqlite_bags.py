"""rosbag2 sqlite3 files read from their own tables, in every form rosbag2 has written them.

The tables are the truth, ``metadata.yaml`` is not needed: Foxy's ``topics`` table (no QoS, no
definition hash, no ``schema`` table) up to Jazzy's (``message_definitions``, hashes), rollback
journal or WAL, a recording never closed (no ``metadata.yaml``, its last transactions still in
``FILE.db3-wal``), a bare ``.db3``, a split bag. A ``metadata.yaml`` whose QoS or hashes differ
from the tables' (older rosbag2 versions wrote such bags) changes nothing here.

Files are opened immutable, so reading never creates ``-shm`` or ``-wal`` files beside a bag; a
write-ahead log left unmerged is merged in a copy (:func:`open_for_reading`).
"""
from __future__ import annotations

import heapq
import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

from .bag_metadata import BagTally, TopicTally


@dataclass
class SqliteTopic:
    """One row of a file's ``topics`` table (columns a schema lacks are '')."""
    id: int
    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: str
    type_hash: str


def sqlite_files(path: Path) -> list[Path]:
    """The sqlite3 files of a bag: a bare ``.db3`` or a directory's ``*.db3``; [] for others."""
    if path.is_file():
        return [path] if path.suffix == '.db3' else []
    return sorted(p for p in path.glob('*.db3') if p.is_file())


def has_unmerged_log(file: Path) -> bool:
    """Whether a sqlite3 file has a non-empty write-ahead log beside it (``FILE-wal``)."""
    wal = file.with_name(file.name + '-wal')
    return wal.exists() and wal.stat().st_size > 0


def merge_wal(file: Path) -> bool:
    """Merge the write-ahead log a sqlite3 recording left unmerged (``FILE-wal``: the recorder was
    killed or lost power in WAL mode) into ``file``, as sqlite does on its next open; True if
    there was one. sqlite keeps only the log's committed transactions. Raises sqlite3.Error."""
    if not has_unmerged_log(file):
        return False
    conn = sqlite3.connect(file)
    try:
        conn.execute('PRAGMA wal_checkpoint(TRUNCATE)').fetchall()
        conn.execute('PRAGMA journal_mode=DELETE').fetchall()
    finally:
        conn.close()
    return True


def open_for_reading(file: Path, tmp: Path) -> tuple[sqlite3.Connection, bool]:
    """``(connection, log merged)``: ``file`` opened immutable (nothing written beside it), or,
    if it has an unmerged write-ahead log, a copy of both in ``tmp`` with the log merged (an
    immutable open would not see the log). Raises sqlite3.Error."""
    merged = has_unmerged_log(file)
    if merged:
        copy = tmp / file.name
        shutil.copyfile(file, copy)
        shutil.copyfile(file.with_name(file.name + '-wal'), tmp / (file.name + '-wal'))
        merge_wal(copy)
        file = copy
    conn = sqlite3.connect(f'file:{file.resolve()}?immutable=1', uri=True)
    try:
        conn.execute('SELECT 1 FROM messages LIMIT 1').fetchall()
        topics_columns(conn)
    except sqlite3.Error:
        conn.close()
        raise
    return conn, merged


def topics_columns(conn: sqlite3.Connection) -> set[str]:
    columns = {row[1] for row in conn.execute('PRAGMA table_info(topics)')}
    if not columns:
        raise sqlite3.DatabaseError('no topics table: not a rosbag2 sqlite3 file')
    return columns


def file_topics(conn: sqlite3.Connection) -> list[SqliteTopic]:
    """The rows of the ``topics`` table, whichever of its columns this schema has."""
    columns = topics_columns(conn)
    optional = ['serialization_format', 'offered_qos_profiles', 'type_description_hash']
    select = ', '.join(c if c in columns else "''" for c in optional)
    rows = conn.execute(f'SELECT id, name, type, {select} FROM topics ORDER BY id').fetchall()
    return [SqliteTopic(int(i), str(name), str(msgtype), str(fmt or ''), str(qos or ''), str(digest or ''))
            for i, name, msgtype, fmt, qos, digest in rows]


def file_definitions(conn: sqlite3.Connection) -> list[tuple[str, str, bytes]]:
    """(type, encoding, definition) of the ``message_definitions`` table (Iron and later); []
    for older schemas."""
    if not conn.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='message_definitions'").fetchall():
        return []
    rows = conn.execute('SELECT topic_type, encoding, encoded_message_definition FROM message_definitions').fetchall()
    return [(str(name), str(encoding), (text or '').encode()) for name, encoding, text in rows]


def orphan_count(conn: sqlite3.Connection) -> int:
    """Messages whose topic id the ``topics`` table lacks (a damaged or hand-edited file)."""
    return conn.execute('SELECT COUNT(*) FROM messages WHERE topic_id NOT IN (SELECT id FROM topics)').fetchone()[0]


def messages(conns: Sequence[sqlite3.Connection], wanted: Sequence[set]) -> Iterator[tuple[int, int, int, bytes]]:
    """``(file index, topic id, timestamp, data)`` of the messages on topic ids ``wanted[i]`` of
    each file, in timestamp order across files (ties: file order, then insertion order)."""
    def one(index, conn, ids):
        if not ids:
            return
        marks = ', '.join('?' * len(ids))
        cursor = conn.execute(f'SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN ({marks}) '
                              'ORDER BY timestamp, id', sorted(ids))
        for topic_id, timestamp, data in cursor:
            yield int(timestamp), index, int(topic_id), data
    streams = [one(i, conn, ids) for i, (conn, ids) in enumerate(zip(conns, wanted))]
    for timestamp, index, topic_id, data in heapq.merge(*streams, key=lambda r: (r[0], r[1])):
        yield index, topic_id, timestamp, data


def sqlite_tally(file: Path, writable: bool = False) -> BagTally:
    """Topics (with the file's own QoS and hashes), counts and time span of a rosbag2 sqlite3
    file. ``writable``: opened read-write, so a file in WAL mode leaves no ``-shm``/``-wal`` files
    once closed (a read-only open would); else immutable. Raises sqlite3.Error."""
    uri = f'file:{file.resolve()}?{"mode=rw" if writable else "immutable=1"}'
    conn = sqlite3.connect(uri, uri=True)
    try:
        topics = file_topics(conn)
        counts = dict(conn.execute('SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id').fetchall())
        first, last = conn.execute('SELECT MIN(timestamp), MAX(timestamp) FROM messages').fetchone()
    finally:
        conn.close()
    tally = BagTally(first_ns=first, last_ns=last)
    for t in topics:
        entry = tally.topics.get(t.name)
        if entry is None:
            tally.topics[t.name] = TopicTally(t.name, t.msgtype, t.type_hash, counts.get(t.id, 0),
                                              t.serialization_format or 'cdr', t.offered_qos_profiles)
        else:   # a topic named in two rows: one topic of the bag
            entry.count += counts.get(t.id, 0)
    tally.orphans = sum(n for topic_id, n in counts.items() if topic_id not in {t.id for t in topics})
    return tally
