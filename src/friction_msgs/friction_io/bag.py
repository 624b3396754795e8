"""rosbag2 reading and writing with rosbags, friction_msgs types registered.

MCAP files are read through the tolerant record walk of :mod:`friction_io.mcap_scan` (cut files,
bad chunks; README "Power cuts"), sqlite3 bags through rosbags.

Topic names and types the whole system uses are defined here once (``TOPICS``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Mapping

from .cli import UserError
from .convert import stamp_to_ns, to_rosbags

MSG_PACKAGE = 'friction_msgs'
MSG_NAMES = (
    'ChassisSignals', 'RoadSurfaceMeasurement', 'RoadTruth', 'TyreFrictionMeasurement',
    'RoadClassification', 'ParticleSet', 'FrictionEstimate',
)

# Default topic -> message type of the system (README "Topics").
TOPICS = {
    '/vehicle/chassis': 'friction_msgs/msg/ChassisSignals',
    '/road/surface': 'friction_msgs/msg/RoadSurfaceMeasurement',
    '/ground_truth/road': 'friction_msgs/msg/RoadTruth',
    '/friction/tyre': 'friction_msgs/msg/TyreFrictionMeasurement',
    '/road/classification': 'friction_msgs/msg/RoadClassification',
    '/road/classification_smoothed': 'friction_msgs/msg/RoadClassification',
    '/road/classification_retrospective': 'friction_msgs/msg/RoadClassification',
    '/road/particles': 'friction_msgs/msg/ParticleSet',
    '/friction/estimate': 'friction_msgs/msg/FrictionEstimate',
}


def _msg_dir() -> Path:
    """Directory holding the installed friction_msgs .msg files (ament index), or the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(MSG_PACKAGE)) / 'msg'
        if path.is_dir():
            return path
    except Exception:  # noqa: BLE001 - not installed: fall back to the source tree
        pass
    path = Path(__file__).resolve().parent.parent / 'msg'
    if path.is_dir():
        return path
    raise UserError('cannot find the friction_msgs message definitions; is the workspace sourced?')


_TYPESTORE = None


def typestore():
    """The ROS 2 Jazzy typestore with every friction_msgs type registered (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore, get_types_from_msg
        store = get_typestore(Stores.ROS2_JAZZY)
        types = {}
        directory = _msg_dir()
        for name in MSG_NAMES:
            text = (directory / f'{name}.msg').read_text()
            types.update(get_types_from_msg(text, f'{MSG_PACKAGE}/msg/{name}'))
        store.register(types)
        _TYPESTORE = store
    return _TYPESTORE


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    log_time_ns: int      # bag (receive) time
    stamp_ns: int | None  # header stamp, None for messages without a header
    msg: object           # decoded rosbags message
    rawdata: bytes


def check_input_bag(path: str | os.PathLike) -> Path:
    path = Path(path)
    if not path.exists():
        raise UserError(f'bag not found: {path}')
    return path


@dataclass
class BagReport:
    """What reading a bag found beyond its messages (filled in by :func:`read_bag`)."""
    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    cuts: list = field(default_factory=list)          # (file, byte offset, reason) of cut files
    bad_chunks: list = field(default_factory=list)    # (file, byte offset, reason) skipped

    @property
    def truncated(self) -> bool:
        return bool(self.cuts)


@dataclass
class _Connection:
    topic: str
    msgtype: str


_WARNED: set = set()


def _warn_once(key, line: str) -> None:
    """One warning line per cut or bad chunk per process (a tool may read a bag twice)."""
    import sys
    if key not in _WARNED:
        _WARNED.add(key)
        print(f'warning: {line}', file=sys.stderr, flush=True)


def mcap_files(path: Path) -> list[Path]:
    """The MCAP files of a bag (a directory or one .mcap file); empty for other storage.

    metadata.yaml is not needed: a recorder killed before writing it, or one that wrote it mid-way
    (stale counts), still leaves readable MCAP files, so the directory's files are used.
    """
    if path.is_file():
        return [path] if path.suffix == '.mcap' else []
    return sorted(p for p in path.glob('*.mcap') if p.is_file())


def read_bag(path: str | os.PathLike, topics: Iterable[str] | None = None,
             required: Iterable[str] = (), report: BagReport | None = None,
             decode: bool = True) -> Iterator[BagMessage]:
    """Yield the messages of ``topics`` (all when None) in bag-time order, decoded (with
    ``decode=False``: ``msg`` and ``stamp_ns`` None, for tools that only count).

    Raises :class:`UserError` (one clear line) for a missing or unreadable bag, or one lacking a
    ``required`` topic. Reads every storage rosbags reads (mcap, sqlite3) and uses the message
    definitions stored in the bag, so bags written by other tools work. An MCAP file cut by a
    power loss is read up to its last complete record, and a chunk that fails its CRC is skipped;
    each is said in one warning line on stderr, and recorded in ``report``.
    """
    path = check_input_bag(path)
    report = report if report is not None else BagReport()
    files = mcap_files(path)
    if files:
        yield from _read_mcap(path, files, topics, required, report, decode)
    else:
        yield from _read_rosbags(path, topics, required, report, decode)


def _check_connections(path, connections, topics, required):
    present = {c.topic for c in connections}
    missing = [t for t in required if t not in present]
    if missing:
        raise UserError(f'bag {path} lacks topic(s) {", ".join(missing)} '
                        f'(it has: {", ".join(sorted(present)) or "none"})')
    wanted = None if topics is None else set(topics)
    conns = [c for c in connections if wanted is None or c.topic in wanted]
    for conn in conns:
        expected = TOPICS.get(conn.topic)
        if expected is not None and conn.msgtype != expected:
            raise UserError(f'bag {path}: topic {conn.topic} has type {conn.msgtype}, '
                            f'expected {expected}')
    return conns


def _decoded(path, conn, log_time, raw, deserialize, report) -> BagMessage:
    msg = stamp = None
    if deserialize is not None:
        try:
            msg = deserialize(raw, conn.msgtype)
        except Exception as exc:  # noqa: BLE001
            raise UserError(f'bag {path}: cannot decode a {conn.msgtype} message on '
                            f'{conn.topic}: {exc}') from None
        header = getattr(msg, 'header', None)
        stamp = stamp_to_ns(header.stamp) if header is not None else None
    report.messages += 1
    report.first_ns = log_time if report.first_ns is None else min(report.first_ns, log_time)
    report.last_ns = log_time if report.last_ns is None else max(report.last_ns, log_time)
    return BagMessage(conn.topic, conn.msgtype, int(log_time), stamp, msg, bytes(raw))


def _read_mcap(path, files, topics, required, report, decode):
    from . import mcap_scan
    scans = []
    for file in files:
        try:
            scans.append(mcap_scan.scan(file))
        except Exception as exc:  # noqa: BLE001 - unreadable file, not an MCAP
            raise UserError(f'cannot open bag {path}: {exc}') from None
    connections = {}   # (file index, channel id) -> _Connection
    for index, file_scan in enumerate(scans):
        for channel in file_scan.channels.values():
            schema = file_scan.schemas.get(channel.schema_id)
            if schema is None:
                continue
            connections[index, channel.id] = _Connection(channel.topic, schema.name)
    conns = _check_connections(path, list(connections.values()), topics, required)
    store = _bag_typestore(path, scans)
    wanted = [{cid for (i, cid), c in connections.items() if i == index and c in conns}
              for index in range(len(scans))]

    def on_bad_chunk(file_scan, offset, reason):
        report.bad_chunks.append((str(file_scan.path), offset, reason))
        _warn_once((str(file_scan.path), offset),
                   f'bag {path}: chunk at byte {offset} of {file_scan.path.name} skipped ({reason})')

    for index, channel_id, log_time, raw in mcap_scan.messages(scans, wanted, on_bad_chunk):
        yield _decoded(path, connections[index, channel_id], log_time, raw,
                       store.deserialize_cdr if decode else None, report)
    for file_scan in scans:
        if file_scan.cut_at is not None:
            report.cuts.append((str(file_scan.path), file_scan.cut_at, file_scan.cut_reason))
            where = file_scan.path.name if len(scans) > 1 else ''
            up_to = ('nothing' if report.last_ns is None else
                     f'{(report.last_ns - report.first_ns) * 1e-9:.3f} s (log time {report.last_ns} ns)')
            _warn_once((str(file_scan.path), file_scan.cut_at),
                       f'bag {path}{" file " + where if where else ""} is cut at byte {file_scan.cut_at}: '
                       f'{report.messages} messages read, up to {up_to}')


# Typestores built from bags' own definitions, by those definitions: a fleet's bags, written by
# the same recorder, share one. Building a store makes a class per message type, which a long-
# lived process (a batch worker) would otherwise pile up, one set per bag it reads.
_BAG_STORES: dict = {}
_BAG_STORES_MAX = 16


def _bag_typestore(path, scans):
    """A typestore with the bag's own definitions (as rosbags' AnyReader builds it), else ours."""
    key = tuple(sorted({(schema.name, schema.encoding, bytes(schema.data))
                        for file_scan in scans for schema in file_scan.schemas.values()}))
    store = _BAG_STORES.get(key)
    if store is None:
        store = _build_bag_typestore(path, key)
        if len(_BAG_STORES) >= _BAG_STORES_MAX:
            _BAG_STORES.pop(next(iter(_BAG_STORES)))
        _BAG_STORES[key] = store
    return store


def _build_bag_typestore(path, schemas):
    """A typestore of ``schemas`` ((name, encoding, definition) each), ours if there are none."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg
    types = {}
    try:
        for name, encoding, data in schemas:
            text = data.decode()
            if encoding == 'ros2msg':
                types.update(get_types_from_msg(text, name))
            elif encoding in ('ros2idl', 'omgidl'):
                sep = '=' * 80 + '\n'
                parts = text.split(sep)[1:] if text.startswith(f'{sep}IDL: ') else [text]
                for part in parts:
                    types.update(get_types_from_idl(part.split('\n', 1)[1] if part.startswith('IDL: ')
                                                    else part))
    except Exception as exc:  # noqa: BLE001 - a definition rosbags cannot parse
        raise UserError(f'bag {path}: unreadable message definition: {exc}') from None
    if not types:
        return typestore()
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


def _read_rosbags(path, topics, required, report, decode):
    from rosbags.highlevel import AnyReader
    try:
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises several types for unreadable bags
        hint = '' if (path / 'metadata.yaml').exists() or path.is_file() else \
            ' (no metadata.yaml: friction_fusion reindex rebuilds it)'
        raise UserError(f'cannot open bag {path}: {exc}{hint}') from None
    try:
        conns = _check_connections(path, reader.connections, topics, required)
        if not conns:
            return
        try:
            for conn, log_time, raw in reader.messages(connections=conns):
                yield _decoded(path, conn, int(log_time), raw, reader.deserialize if decode else None, report)
        except UserError:
            raise
        except Exception as exc:  # noqa: BLE001 - corrupt storage
            raise UserError(f'bag {path} is corrupt: {exc}') from None
    finally:
        reader.close()


def bag_message_count(path: str | os.PathLike, topics: Iterable[str] | None = None) -> int:
    """Number of messages on ``topics`` (for progress bars)."""
    from rosbags.highlevel import AnyReader
    try:
        with AnyReader([Path(path)], default_typestore=typestore()) as reader:
            wanted = None if topics is None else set(topics)
            return sum(c.msgcount for c in reader.connections if wanted is None or c.topic in wanted)
    except Exception:  # noqa: BLE001 - counting is only for display
        return 0


class BagWriter:
    """Write a rosbag2 (mcap by default, as ``ros2 bag record`` on Jazzy) with rosbags.

    ``write(topic, fields, stamp_ns)`` takes the same dict of fields the nodes publish; the log
    time of each message is its header stamp unless given.
    """

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap',
                 topic_types: Mapping[str, str] | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer
        self.path = Path(path)
        if self.path.exists():
            raise UserError(f'output {self.path} exists; remove it or choose another name')
        plugins = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
        if storage not in plugins:
            raise UserError(f'unknown storage {storage!r}; choose mcap or sqlite3')
        if not self.path.parent.exists():
            raise UserError(f'output directory {self.path.parent} does not exist')
        self._store = typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=plugins[storage])
        self._topic_types = dict(TOPICS)
        if topic_types:
            self._topic_types.update(topic_types)
        self._connections = {}
        self.counts: dict[str, int] = {}

    def __enter__(self):
        self._writer.open()
        return self

    def __exit__(self, exc_type, exc, tb):
        self._writer.close()
        if exc_type is not None:
            # A run that failed (bad input found midway, Ctrl-C) leaves no half-written bag that
            # could be mistaken for a complete one.
            import shutil
            shutil.rmtree(self.path, ignore_errors=True)
        return False

    def _connection(self, topic: str, msgtype: str | None = None):
        conn = self._connections.get(topic)
        if conn is None:
            msgtype = msgtype or self._topic_types.get(topic)
            if msgtype is None:
                raise KeyError(f'no message type known for topic {topic}')
            conn = self._writer.add_connection(topic, msgtype, typestore=self._store)
            self._connections[topic] = conn
        return conn

    def write(self, topic: str, fields: Mapping, stamp_ns: int, log_time_ns: int | None = None,
              msgtype: str | None = None) -> None:
        conn = self._connection(topic, msgtype)
        msg = to_rosbags(self._store, conn.msgtype, fields, stamp_ns)
        self.write_message(topic, msg, log_time_ns if log_time_ns is not None else stamp_ns, conn.msgtype)

    def write_message(self, topic: str, msg, log_time_ns: int, msgtype: str | None = None) -> None:
        conn = self._connection(topic, msgtype)
        raw = self._store.serialize_cdr(msg, conn.msgtype)
        self.write_raw(topic, raw, log_time_ns, conn.msgtype)

    def write_raw(self, topic: str, raw: bytes, log_time_ns: int, msgtype: str | None = None) -> None:
        conn = self._connection(topic, msgtype)
        self._writer.write(conn, int(log_time_ns), bytes(raw))
        self.counts[topic] = self.counts.get(topic, 0) + 1
