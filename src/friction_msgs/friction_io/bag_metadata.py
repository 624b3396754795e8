"""rosbag2 ``metadata.yaml`` (version 9, as rosbags and ``ros2 bag`` write it), written atomically.

A bag's metadata is rewritten while it is recorded and rebuilt by ``reindex``; it is always
replaced in one step (temporary file, fsync, rename), so a power cut leaves the old or the new
file, never half of one.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml


@dataclass
class TopicTally:
    """One topic of a bag: type, definition hash, how much was written, serialisation and the
    QoS it was recorded with (as the storage holds them, so that metadata.yaml agrees with it)."""
    name: str
    msgtype: str
    type_hash: str = ''
    count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: str = ''


@dataclass
class BagTally:
    """Counts and time span of the messages of one bag file, kept while writing or scanning."""
    topics: dict = field(default_factory=dict)   # name -> TopicTally
    first_ns: int | None = None
    last_ns: int | None = None
    orphans: int = 0    # messages of no topic the file names (sqlite3: a topic id not in its table)

    def add(self, topic: str, log_time_ns: int) -> None:
        self.topics[topic].count += 1
        if self.first_ns is None or log_time_ns < self.first_ns:
            self.first_ns = log_time_ns
        if self.last_ns is None or log_time_ns > self.last_ns:
            self.last_ns = log_time_ns

    @property
    def count(self) -> int:
        return sum(t.count for t in self.topics.values())


def merged_tally(tallies) -> BagTally:
    """One tally of several files' (a split recording): counts per topic summed, the whole span."""
    whole = BagTally()
    for tally in tallies:
        for t in tally.topics.values():
            whole.topics.setdefault(t.name, TopicTally(t.name, t.msgtype, t.type_hash, 0, t.serialization_format,
                                                       t.offered_qos_profiles)).count += t.count
        whole.orphans += tally.orphans
        if tally.first_ns is not None:
            whole.first_ns = tally.first_ns if whole.first_ns is None else min(whole.first_ns, tally.first_ns)
            whole.last_ns = tally.last_ns if whole.last_ns is None else max(whole.last_ns, tally.last_ns)
    return whole


def type_hash(msgtype: str) -> str:
    """RIHS01 hash of a type our typestore knows ('' otherwise), as rosbags records it."""
    from .bag import typestore
    try:
        return typestore().hash_rihs01(msgtype)
    except Exception:  # noqa: BLE001 - a foreign type without a definition here
        return ''


def write_metadata(bag_dir: Path, storage: str, file_name: str, tally: BagTally) -> None:
    """``metadata.yaml`` of a bag of one file."""
    write_metadata_files(bag_dir, storage, [(file_name, tally)])


def write_metadata_files(bag_dir: Path, storage: str, parts) -> None:
    """``metadata.yaml`` of a bag of one or more files (a split recording): ``parts`` is a list of
    (file name, :class:`BagTally`) in recording order."""
    whole = merged_tally([tally for _, tally in parts])
    topics = whole.topics
    start = whole.first_ns or 0
    duration = 0 if whole.first_ns is None else whole.last_ns - whole.first_ns

    def span(tally):
        return ({'nanoseconds_since_epoch': tally.first_ns or 0},
                {'nanoseconds': 0 if tally.first_ns is None else tally.last_ns - tally.first_ns})

    info = {
        'version': 9,
        'storage_identifier': storage,
        'relative_file_paths': [name for name, _ in parts],
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': whole.count,
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype, 'serialization_format': t.serialization_format,
                                'offered_qos_profiles': t.offered_qos_profiles or [],
                                'type_description_hash': t.type_hash},
             'message_count': t.count}
            for t in topics.values()],
        'compression_format': '',
        'compression_mode': '',
        'files': [{'path': name, 'starting_time': span(tally)[0], 'duration': span(tally)[1],
                   'message_count': tally.count} for name, tally in parts],
        'custom_data': None,
        'ros_distro': 'jazzy',
    }
    atomic_write(Path(bag_dir) / 'metadata.yaml',
                 yaml.safe_dump({'rosbag2_bagfile_information': info}, sort_keys=True).encode())


def read_metadata(path: Path) -> dict:
    """The bag's ``metadata.yaml`` (its rosbag2_bagfile_information), {} if none or unreadable:
    MCAP is read from its files, so metadata only adds what the files cannot say."""
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        return info if isinstance(info, dict) else {}
    except Exception:  # noqa: BLE001 - missing, half-written or foreign: the files are read anyway
        return {}


def missing_files(path: Path) -> list[str]:
    """Names of the files the bag directory's ``metadata.yaml`` lists that are not there (a split
    bag copied in part); [] without a readable metadata.yaml."""
    names = read_metadata(path).get('relative_file_paths') if path.is_dir() else None
    if not isinstance(names, list):
        return []
    return [Path(str(n)).name for n in names if not (path / Path(str(n)).name).exists()]


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + '.tmp')
    with open(tmp, 'wb') as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
