"""rosbag2 sqlite3 files: their topics and counts, a write-ahead log a recording left unmerged,
and a view of an unclosed recording that rosbags can open (docs/bags.md, "Power cuts").

``ros2 bag record`` writes ``metadata.yaml`` only when it stops, and in WAL mode its last
transactions may sit in ``FILE.db3-wal``; rosbags opens a file immutable, so it would read
neither. :func:`unclosed_view` gives it a directory that holds both, leaving the bag untouched.
"""
from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

from .bag_metadata import BagTally, TopicTally, missing_files, write_metadata_files
from .cli import UserError, one_line


def sqlite_tally(file: Path, immutable: bool = False) -> BagTally:
    """Topics, counts and time span of a rosbag2 sqlite3 file, of every schema rosbag2 has written
    (Foxy's topics table without QoS or definition hash, up to Jazzy's). Raises sqlite3.Error."""
    uri = f'file:{file}?{"immutable=1" if immutable else "mode=ro"}'
    conn = sqlite3.connect(uri, uri=True)
    try:
        columns = {row[1] for row in conn.execute('PRAGMA table_info(topics)')}
        digest = 'type_description_hash' if 'type_description_hash' in columns else "''"
        topics = conn.execute(f'SELECT id, name, type, {digest} FROM topics ORDER BY id').fetchall()
        counts = dict(conn.execute('SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id').fetchall())
        first, last = conn.execute('SELECT MIN(timestamp), MAX(timestamp) FROM messages').fetchone()
    finally:
        conn.close()
    tally = BagTally(first_ns=first, last_ns=last)
    for topic_id, name, msgtype, digest in topics:
        tally.topics[name] = TopicTally(name, msgtype, digest or '', counts.get(topic_id, 0))
    return tally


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


def unclosed_view(path: Path, tmp: Path):
    """``(directory for rosbags, problem)``: ``path`` itself for a closed sqlite3 bag; for one whose
    recording was not closed (a power cut, a killed ``ros2 bag record``): no ``metadata.yaml``, a
    write-ahead log never merged (which rosbags, opening the file immutable, would ignore), or a
    bare ``.db3`` file, a view of it in ``tmp``: each file linked, or copied with its log merged,
    and a ``metadata.yaml`` built from the files if it has none. ``problem`` says what was found."""
    if path.is_file():
        if path.suffix != '.db3':
            return path, ''
        files, metadata = [path], None
    else:
        files = sorted(p for p in path.glob('*.db3') if p.is_file())
        metadata = path / 'metadata.yaml' if (path / 'metadata.yaml').exists() else None
    logs = [f for f in files if has_unmerged_log(f)]
    missing = missing_files(path) if metadata is not None else []
    if not files or (metadata is not None and not logs and not missing):
        return path, ''
    for file in files:
        if file in logs:
            shutil.copyfile(file, tmp / file.name)
            shutil.copyfile(file.with_name(file.name + '-wal'), tmp / (file.name + '-wal'))
            try:
                merge_wal(tmp / file.name)
            except sqlite3.Error as exc:
                raise UserError(f'cannot open bag {path}: the write-ahead log of {file.name} '
                                f'does not merge: {one_line(exc)}') from None
        else:
            (tmp / file.name).symlink_to(file.resolve())
    problems = []
    if metadata is not None and not missing:
        shutil.copyfile(metadata, tmp / 'metadata.yaml')
    else:
        try:
            write_metadata_files(tmp, 'sqlite3', [(f.name, sqlite_tally(tmp / f.name, immutable=True))
                                                   for f in files])
        except sqlite3.Error as exc:
            raise UserError(f'cannot open bag {path}: {one_line(exc)}') from None
        problems.append(f'metadata.yaml names {", ".join(missing)}, not there' if missing else
                        'no metadata.yaml' if path.is_dir() else 'a bare .db3 file')
    if logs:
        problems.append(f'the write-ahead log of {", ".join(f.name for f in logs)} not merged')
    return tmp, ', '.join(problems)
