"""rosbag2 reading and writing with rosbags, friction_msgs types registered.

MCAP files are read through the tolerant record walk of :mod:`friction_io.mcap_scan` (cut files,
bad chunks; docs/bags.md, "Power cuts"), sqlite3 files from their own tables (:mod:`friction_io.sqlite_bags`:
every schema rosbag2 has written, WAL or not, closed or not).

Topic names and types the whole system uses are defined here once (``TOPICS``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Mapping

from .bag_metadata import missing_files, read_metadata
from .cli import UserError, one_line
from . import sqlite_bags
from .convert import stamp_to_ns, to_rosbags

MSG_PACKAGE = 'friction_msgs'
MSG_NAMES = (
    'ChassisSignals', 'RoadSurfaceMeasurement', 'RoadTruth', 'TyreFrictionMeasurement',
    'RoadClassification', 'ParticleSet', 'FrictionEstimate', 'RoadTypeEvidence',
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
    '/friction/road_type_evidence': 'friction_msgs/msg/RoadTypeEvidence',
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
_OUR_FIELDDEFS = None


def our_fielddefs() -> dict:
    """The field definitions of the friction_msgs types (what ``typestore().fielddefs`` holds for
    them), parsed once without building the ROS 2 Jazzy typestore: reading a bag of ours needs
    only these to check its definitions, and that store takes longer to build than the rest of
    the start-up of a tool that reads."""
    global _OUR_FIELDDEFS
    if _OUR_FIELDDEFS is None:
        if _TYPESTORE is not None:
            _OUR_FIELDDEFS = {name: _TYPESTORE.fielddefs[name] for name in _our_type_names()}
        else:
            from rosbags.typesys import get_types_from_msg
            types = {}
            directory = _msg_dir()
            for name in MSG_NAMES:
                types.update(get_types_from_msg((directory / f'{name}.msg').read_text(),
                                                f'{MSG_PACKAGE}/msg/{name}'))
            _OUR_FIELDDEFS = types
    return _OUR_FIELDDEFS


def _our_type_names() -> list:
    return [f'{MSG_PACKAGE}/msg/{name}' for name in MSG_NAMES]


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
    malformed: dict = field(default_factory=dict)     # topic -> [count, first log time, reason]
    unclosed: str = ''                                # sqlite3 recording not closed: what was found
    missing_files: list = field(default_factory=list)  # named by metadata.yaml, not there
    _attempts: dict = field(default_factory=dict)     # topic -> messages decoded or tried

    @property
    def truncated(self) -> bool:
        return bool(self.cuts)


@dataclass
class _Connection:
    topic: str
    msgtype: str
    encoding: str = 'cdr'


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
             decode: bool = True, fields: bool = False) -> Iterator[BagMessage]:
    """Yield the messages of ``topics`` (all when None) in bag-time order, decoded (with
    ``decode=False``: ``msg`` and ``stamp_ns`` None, for tools that only count; with
    ``fields``: ``msg`` is the dict :func:`~friction_io.convert.message_to_fields` gives).

    Raises :class:`UserError` (one clear line) for a missing or unreadable bag, one lacking a
    ``required`` topic, one whose topic has another type or an older definition of ours. Reads
    every storage rosbags reads (mcap, sqlite3 of every rosbag2 version) and uses the message
    definitions stored in the bag, so bags written by other tools work. Said in one warning line
    on stderr each, and recorded in ``report``: an MCAP file cut by a power loss is read up to
    its last complete record, a chunk that fails its CRC is skipped, files metadata.yaml names
    but that are missing are left out, a sqlite3 recording that was not closed (no metadata.yaml,
    a write-ahead log not merged, a bare .db3) is read with every committed message, sqlite3
    messages that name no topic are counted, and messages that do not decode are skipped and
    counted (unless more than 1 % of a topic's, and 10: then it is an error).
    """
    path = check_input_bag(path)
    report = report if report is not None else BagReport()
    files, databases = mcap_files(path), sqlite_bags.sqlite_files(path)
    if files:
        yield from _read_mcap(path, files, topics, required, report, decode, fields)
    elif databases:
        yield from _read_sqlite(path, databases, topics, required, report, decode, fields=fields)
    elif path.is_dir() and _file_compressed(path):
        yield from _read_file_compressed(path, topics, required, report, decode, fields)
    elif path.is_dir() and (path / 'metadata.yaml').exists():
        named = missing_files(path)
        raise UserError(f'cannot open bag {path}: it holds no bag file (.mcap, .db3); '
                        + (f'metadata.yaml names {", ".join(named)}, not there' if named else
                           'its metadata.yaml names none' if read_metadata(path) else
                           'its metadata.yaml is not rosbag2 metadata'))
    elif path.is_dir():
        raise UserError(f'bag {path} holds no bag file (.mcap, .db3) and no metadata.yaml')
    else:
        raise UserError(f'cannot open bag {path}: not a .mcap or .db3 file, nor a bag directory')


def _file_compressed(path: Path) -> bool:
    return str(read_metadata(path).get('compression_mode') or '').lower() == 'file'


def _read_file_compressed(path, topics, required, report, decode, fields=False):
    """A bag recorded with ``--compression-mode file`` (each file zstd compressed whole): its
    files decompressed into a temporary directory, then read as any bag."""
    import tempfile
    import zstandard
    info = read_metadata(path)
    if info.get('compression_format') != 'zstd':
        raise UserError(f'bag {path}: compression format {info.get("compression_format")!r} '
                        'is not supported (zstd is)')
    with tempfile.TemporaryDirectory(prefix='friction_bag_') as tmp:
        names = [Path(str(n)).name for n in info.get('relative_file_paths') or []]
        for name in names:
            if not (path / name).exists():
                continue
            target = Path(tmp) / (name[:-len('.zstd')] if name.endswith('.zstd') else name)
            try:
                with open(path / name, 'rb') as source, open(target, 'wb') as out:
                    zstandard.ZstdDecompressor().copy_stream(source, out)
            except zstandard.ZstdError as exc:
                raise UserError(f'cannot open bag {path}: {name} does not decompress: {one_line(exc)}') from None
        _missing_files(path, report)
        files, databases = mcap_files(Path(tmp)), sqlite_bags.sqlite_files(Path(tmp))
        if files:
            yield from _read_mcap(path, files, topics, required, report, decode, fields)
        elif databases:
            yield from _read_sqlite(path, databases, topics, required, report, decode, closed=True, fields=fields)
        else:
            raise UserError(f'bag {path} holds no bag file its metadata.yaml names')


def _check_connections(path, connections, topics, required, check_types=True, note=''):
    present = {c.topic for c in connections}
    missing = [t for t in required if t not in present]
    if missing:
        raise UserError(f'bag {path} lacks topic(s) {", ".join(missing)} '
                        f'(it has: {", ".join(sorted(present)) or "none"}{note})')
    wanted = None if topics is None else set(topics)
    conns = [c for c in connections if wanted is None or c.topic in wanted]
    for conn in conns if check_types else ():
        expected = TOPICS.get(conn.topic)
        if expected is not None and conn.msgtype != expected:
            raise UserError(f'bag {path}: topic {conn.topic} has type {conn.msgtype}, '
                            f'expected {expected}')
    return conns


def _check_definitions(path, store, conns) -> None:
    """A bag recorded with another version of our messages decodes with its own definitions; the
    tools then need every field of ours. One missing is said here, not as an AttributeError later.
    A type the bag defines without one (recorded before message definitions were stored, a
    package not installed here) cannot be decoded: one line too. Other packages' types (another
    ROS distribution's rcl_interfaces) decode with the bag's own definitions, whatever they hold."""
    ours = our_fielddefs()
    for conn in conns:
        if conn.msgtype not in store.fielddefs:
            raise UserError(f'bag {path}: topic {conn.topic} has type {conn.msgtype}, which neither the '
                            'bag nor this installation defines; it cannot be decoded')
        if conn.msgtype not in ours or not conn.msgtype.startswith(f'{MSG_PACKAGE}/'):
            continue
        theirs = {name for name, _ in store.fielddefs[conn.msgtype][1]}
        lacking = [name for name, _ in ours[conn.msgtype][1] if name not in theirs]
        if lacking:
            raise UserError(f'bag {path}: its definition of {conn.msgtype} (topic {conn.topic}) lacks '
                            f'field(s) {", ".join(lacking)} of this friction_msgs; it was recorded '
                            'with another version of the messages')


# A topic whose messages fail to decode more often than this (and at least _MALFORMED_MIN times)
# is not damaged here and there: its definition is not the one the bag was written with.
_MALFORMED_SHARE = 0.01
_MALFORMED_MIN = 10


def _decoded(path, conn, log_time, raw, deserialize, report) -> BagMessage | None:
    """The message, or None for one that does not decode (counted in ``report.malformed``)."""
    msg = stamp = None
    if deserialize is not None:
        tried = report._attempts[conn.topic] = report._attempts.get(conn.topic, 0) + 1
        try:
            msg = deserialize(raw, conn.msgtype)
            if isinstance(msg, dict):          # fields (read_bag's ``fields``)
                stamp = msg.get('stamp_ns')
            else:
                header = getattr(msg, 'header', None)
                stamp = stamp_to_ns(header.stamp) if header is not None else None
        except Exception as exc:  # noqa: BLE001 - cut short, garbage: rosbags raises several types
            entry = report.malformed.setdefault(conn.topic, [0, int(log_time), f'{type(exc).__name__}: {one_line(exc)}'])
            entry[0] += 1
            if entry[0] >= _MALFORMED_MIN and entry[0] > _MALFORMED_SHARE * tried:
                raise UserError(f'bag {path}: {entry[0]} of {tried} {conn.msgtype} messages on {conn.topic} '
                                f'do not decode ({entry[2]})') from None
            return None
    report.messages += 1
    report.first_ns = log_time if report.first_ns is None else min(report.first_ns, log_time)
    report.last_ns = log_time if report.last_ns is None else max(report.last_ns, log_time)
    return BagMessage(conn.topic, conn.msgtype, int(log_time), stamp, msg, bytes(raw))


def _warn_malformed(path, report) -> None:
    for topic, (count, first, reason) in sorted(report.malformed.items()):
        _warn_once((str(path), 'malformed', topic),
                   f'bag {path}: {count} of {report._attempts[topic]} messages on {topic} do not decode, '
                   f'skipped (the first at log time {first} ns: {reason})')


def _message_compression(path: Path):
    """A decompressor for bags recorded with ``--compression-mode message`` (each message zstd
    compressed inside the MCAP file), None for the others."""
    info = read_metadata(path) if path.is_dir() else {}
    mode = str(info.get('compression_mode') or '').lower()
    if mode != 'message':
        return None
    if info.get('compression_format') != 'zstd':
        raise UserError(f'bag {path}: compression format {info.get("compression_format")!r} '
                        'is not supported (zstd is)')
    import zstandard
    decompressor = zstandard.ZstdDecompressor()

    def decompress(raw):
        try:
            return decompressor.decompress(bytes(raw))
        except zstandard.ZstdError:
            return b''   # does not decode: counted as malformed
    return decompress


def _missing_files(path: Path, report) -> None:
    """Files ``metadata.yaml`` names that are not there (a split bag copied in part): the bag is
    read without them, and that is said once."""
    missing = missing_files(path)
    if missing:
        report.missing_files = missing
        _warn_once((str(path), 'missing'), f'bag {path}: metadata.yaml names {", ".join(missing)}, '
                   f'not there; read without {"it" if len(missing) == 1 else "them"}')


def _read_mcap(path, files, topics, required, report, decode, fields=False):
    from . import mcap_scan
    _missing_files(path, report)
    scans = []
    for file in files:
        try:
            scans.append(mcap_scan.scan(file))
        except Exception as exc:  # noqa: BLE001 - unreadable file, not an MCAP
            raise UserError(f'cannot open bag {path}: {one_line(exc)}') from None
    connections = {}   # (file index, channel id) -> _Connection
    for index, file_scan in enumerate(scans):
        for channel in file_scan.channels.values():
            schema = file_scan.schemas.get(channel.schema_id)
            msgtype = schema.name if schema is not None else TOPICS.get(channel.topic)
            if msgtype is None:
                continue   # no schema: nothing says what its messages are
            connections[index, channel.id] = _Connection(channel.topic, msgtype, channel.message_encoding)
    cuts = [f'{file_scan.path.name} is empty (0 bytes)' if file_scan.size == 0 else
            f'{file_scan.path.name} ({file_scan.size} bytes) is cut at byte {file_scan.cut_at}'
            for file_scan in scans if file_scan.cut_at is not None]
    conns = _check_connections(path, list(connections.values()), topics, required, decode,
                               ''.join(f'; {cut}' for cut in cuts))
    if decode:
        for conn in conns:
            if conn.encoding != 'cdr':
                raise UserError(f'bag {path}: topic {conn.topic} is encoded as {conn.encoding!r}, not CDR')
    store = None
    if decode:
        store = _bag_typestore(path, [(schema.name, schema.encoding, bytes(schema.data)) for file_scan in scans
                                      for schema in file_scan.schemas.values()], {c.msgtype for c in conns})
        _check_definitions(path, store, conns)
    compressed = _message_compression(path)
    wanted = [{cid for (i, cid), c in connections.items() if i == index and c in conns}
              for index in range(len(scans))]

    def on_bad_chunk(file_scan, offset, reason):
        report.bad_chunks.append((str(file_scan.path), offset, reason))
        _warn_once((str(file_scan.path), offset),
                   f'bag {path}: chunk at byte {offset} of {file_scan.path.name} skipped ({reason})')

    deserialize = None if not decode else _field_decoder(store, conns) if fields else store.deserialize_cdr
    for index, channel_id, log_time, raw in mcap_scan.messages(scans, wanted, on_bad_chunk):
        if compressed is not None:
            raw = compressed(raw)
        message = _decoded(path, connections[index, channel_id], log_time, raw, deserialize, report)
        if message is not None:
            yield message
    _warn_malformed(path, report)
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


def _bag_typestore(path, definitions, needed=frozenset()):
    """A typestore with the bag's own ``definitions`` ((type, encoding, text) each: MCAP schemas,
    sqlite3's message_definitions table), as rosbags' AnyReader builds it, ours (and ROS 2
    Jazzy's) for the types the bag defines with an empty definition or not at all.

    A definition that does not parse (another tool's topic, a broken recorder) matters only if
    one of the ``needed`` types is defined by it: then it is one error line.
    """
    key = tuple(sorted(set(definitions)))
    built = _BAG_STORES.get(key)
    if built is None:
        built = _build_bag_typestore(path, key)
        if len(_BAG_STORES) >= _BAG_STORES_MAX:
            _BAG_STORES.pop(next(iter(_BAG_STORES)))
        _BAG_STORES[key] = built
    store, failed = built
    unreadable = sorted(set(needed) & set(failed))
    if unreadable:
        raise UserError(f'bag {path}: unreadable message definition of {unreadable[0]}: {failed[unreadable[0]]}')
    return store


def _type_refs(ftype):
    """Message type names a rosbags field type refers to."""
    from rosbags.interfaces import Nodetype
    kind, detail = ftype
    if kind == Nodetype.NAME:
        return [detail]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _type_refs(detail[0])
    return []


def _build_bag_typestore(path, schemas):
    """``(store, failed)``: a typestore of ``schemas`` ((name, encoding, definition) each)
    completed from ours, and the schemas that did not parse (name -> reason)."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_idl, get_types_from_msg
    types, failed = {}, {}
    for name, encoding, data in schemas:
        try:
            text = data.decode()
            if not text.strip():
                continue   # no definition recorded: ours (rosbags does the same)
            if encoding == 'ros2msg':
                found = get_types_from_msg(text, name)
            elif encoding in ('ros2idl', 'omgidl'):
                found = {}
                sep = '=' * 80 + '\n'
                parts = text.split(sep)[1:] if text.startswith(f'{sep}IDL: ') else [text]
                for part in parts:
                    found.update(get_types_from_idl(part.split('\n', 1)[1] if part.startswith('IDL: ')
                                                    else part))
            else:
                continue   # protobuf, json schema...: not a ROS 2 message, never decoded here
        except Exception as exc:  # noqa: BLE001 - a definition rosbags cannot parse
            failed[name] = f'{type(exc).__name__}: {one_line(exc)}'
            continue
        types.update(found)
    if not types:
        return typestore(), failed
    ours = None              # ROS 2 Jazzy's and ours, built only for a type the bag leaves undefined
    pending = [ref for fields in types.values() for _, ftype in fields[1] for ref in _type_refs(ftype)]
    pending += [name for name, _, _ in schemas if name not in failed]
    while pending:
        name = pending.pop()
        if name in types:
            continue
        if ours is None:
            ours = typestore().fielddefs
        if name in ours:
            types[name] = ours[name]
            pending += [ref for _, ftype in ours[name][1] for ref in _type_refs(ftype)]
    store = get_typestore(Stores.EMPTY)
    try:
        store.register(types)
    except Exception as exc:  # noqa: BLE001
        raise UserError(f'bag {path}: unreadable message definitions: {one_line(exc)}') from None
    return store, failed


def _field_decoder(store, conns):
    """``deserialize(raw, msgtype) -> fields``: straight from the bytes by friction_io.cdr's plan
    for a type the bag defines as this friction_msgs does (the CDR layout is then ours; no message
    object is built), through ``store`` and message_to_fields for the others."""
    from .cdr import decoder
    from .convert import message_class, message_to_fields
    ours = our_fielddefs()
    direct = {}
    for conn in conns:
        name = conn.msgtype
        if name.startswith(f'{MSG_PACKAGE}/') and store.fielddefs.get(name) == ours.get(name):
            direct[name] = decoder(message_class(name))

    def deserialize(raw, msgtype):
        decode = direct.get(msgtype)
        return decode(raw) if decode is not None else message_to_fields(store.deserialize_cdr(raw, msgtype))
    return deserialize



def _read_sqlite(path, databases, topics, required, report, decode, closed=False, fields=False):
    """The messages of sqlite3 files ``databases`` of bag ``path`` (``closed``: no recording left
    unfinished, as a decompressed copy of a closed bag)."""
    import sqlite3
    import tempfile
    with tempfile.TemporaryDirectory(prefix='friction_bag_') as tmp:
        opened, merged, tables, orphans = [], [], [], 0
        try:
            for file in databases:
                try:
                    conn, was_merged = sqlite_bags.open_for_reading(file, Path(tmp))
                    opened.append(conn)
                    tables.append((sqlite_bags.file_topics(conn), sqlite_bags.file_definitions(conn)))
                    orphans += sqlite_bags.orphan_count(conn)
                except sqlite3.Error as exc:
                    raise UserError(f'cannot open bag {path}: {file.name}: {one_line(exc)}') from None
                if was_merged:
                    merged.append(file.name)
            _missing_files(path, report)
            _warn_unclosed(path, report, merged, closed)
            if orphans:
                _warn_once((str(path), 'orphans'), f'bag {path}: {orphans} messages name a topic id that '
                           'no topics table holds; skipped')
            declared = _declared_formats(path)
            connections = {(index, t.id): _Connection(t.name, t.msgtype,
                                                      declared.get(t.name) or t.serialization_format or 'cdr')
                           for index, (file_topics, _) in enumerate(tables) for t in file_topics}
            conns = _check_connections(path, list(connections.values()), topics, required, decode)
            store = None
            if decode:
                for conn in conns:
                    if conn.encoding != 'cdr':
                        raise UserError(f'bag {path}: topic {conn.topic} is serialized as {conn.encoding!r}, '
                                        'not CDR')
                store = _bag_typestore(path, [d for _, definitions in tables for d in definitions],
                                       {c.msgtype for c in conns})
                _check_definitions(path, store, conns)
            compressed = _message_compression(path)
            wanted = [{tid for (i, tid), c in connections.items() if i == index and c in conns}
                      for index in range(len(opened))]
            tried = 0
            deserialize = None if not decode else _field_decoder(store, conns) if fields else store.deserialize_cdr
            try:
                for index, topic_id, log_time, raw in sqlite_bags.messages(opened, wanted):
                    tried += 1
                    if compressed is not None:
                        raw = compressed(raw)
                    message = _decoded(path, connections[index, topic_id], log_time, raw, deserialize, report)
                    if message is not None:
                        yield message
                held = sum(c.execute('SELECT COUNT(*) FROM messages').fetchone()[0] for c in opened)
            except sqlite3.Error as exc:
                raise UserError(f'bag {path} is corrupt: {one_line(exc)}') from None
            _warn_malformed(path, report)
            if topics is None and tried + orphans != held:
                # the tables changed under the reader (a recording still going on): said, not hidden
                _warn_once((str(path), 'held'), f'bag {path}: its files hold {held} messages, '
                           f'{tried + orphans} were found while reading')
        finally:
            for conn in opened:
                conn.close()


def _declared_formats(path) -> dict:
    """topic -> serialization format metadata.yaml declares, where it is not CDR: a recorder
    writing another middleware's format may leave 'cdr' in the file's table."""
    info = read_metadata(path) if path.is_dir() else {}
    out = {}
    for entry in info.get('topics_with_message_count') or []:
        try:
            topic = entry['topic_metadata']
            if topic.get('serialization_format', 'cdr') != 'cdr':
                out[str(topic['name'])] = str(topic['serialization_format'])
        except (TypeError, KeyError):
            continue   # a half-written or foreign entry: the table says enough
    return out


def _warn_unclosed(path, report, merged, closed) -> None:
    """One line for a sqlite3 recording that was not closed: no metadata.yaml, a bare .db3 file,
    a write-ahead log not merged. The bag itself is left as it is."""
    problems = []
    if not closed and path.is_dir() and not (path / 'metadata.yaml').exists():
        problems.append('no metadata.yaml')
    elif not closed and path.is_file():
        problems.append('a bare .db3 file')
    if merged:
        problems.append(f'the write-ahead log of {", ".join(merged)} not merged')
    if problems:
        report.unclosed = ', '.join(problems)
        _warn_once((str(path), 'unclosed'), f'bag {path}: {report.unclosed}: read from its files, every '
                   'committed message (friction_fusion reindex completes the bag)')


def bag_message_count(path: str | os.PathLike, topics: Iterable[str] | None = None) -> int:
    """Number of messages on ``topics`` (for progress bars)."""
    from rosbags.highlevel import AnyReader
    wanted = None if topics is None else set(topics)
    databases = sqlite_bags.sqlite_files(Path(path))
    if databases and not mcap_files(Path(path)):
        try:
            return sum(t.count for file in databases for t in sqlite_bags.sqlite_tally(file).topics.values()
                       if wanted is None or t.name in wanted)
        except Exception:  # noqa: BLE001 - counting is only for display
            return 0
    try:
        with AnyReader([Path(path)], default_typestore=typestore()) as reader:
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
