"""``friction_fusion reindex BAG``: make a cut or unfinished recording a complete rosbag2 again.

Like ``ros2 bag reindex``, it rebuilds ``metadata.yaml`` from the data; for MCAP it also rewrites
a file that lacks its end (cut by a power loss, or a recorder killed outright) or holds a chunk
that fails its CRC into a complete MCAP (summary, indexes, footer) holding every complete,
intact record, in log-time order. A complete, intact file is left as it is. The rewritten file
replaces the old one in one step. For sqlite3 (every schema rosbag2 has written, Foxy's to
Jazzy's) it merges a write-ahead log the recorder left unmerged (WAL mode, a power cut) into its
file, keeping every committed message, and leaves no -shm or -wal file beside it; metadata.yaml
takes each topic's serialization format, QoS and type hash from the file's own table. A split bag's files are each handled so, and
``metadata.yaml`` lists them all. Prints one JSON line: what was kept (messages per topic, time
span) and, per file, where it was cut, which chunks were dropped, whether a log was merged.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from friction_io import mcap_scan
from friction_io.bag import check_input_bag, mcap_files
from friction_io.bag_metadata import (BagTally, TopicTally, fsync_dir, merged_tally, type_hash,
                                      write_metadata_files)
from friction_io.sqlite_bags import merge_wal, sqlite_tally
from friction_io.cli import UserError, print_json_line, run_cli


def reindex_mcap(bag_dir: Path, file: Path) -> dict:
    try:
        scan = mcap_scan.scan(file)
    except Exception as exc:  # noqa: BLE001 - unreadable file, not an MCAP
        raise UserError(f'cannot read {file}: {exc}') from None
    wanted = set(scan.channels)
    tally = BagTally()
    for channel in scan.channels.values():
        schema = scan.schemas.get(channel.schema_id)
        msgtype = schema.name if schema is not None else ''
        # the channel's own QoS and hash, so that metadata.yaml agrees with the file (a reader
        # matching the two, as rosbags does, would otherwise drop the topic)
        metadata = channel.metadata or {}
        tally.topics[channel.topic] = TopicTally(
            channel.topic, msgtype, metadata.get('topic_type_hash') or _hash_of(msgtype), 0,
            channel.message_encoding or 'cdr', metadata.get('offered_qos_profiles', ''))
    # Every chunk is decoded (and its CRC checked) before deciding whether to rewrite.
    records = list(mcap_scan.messages([scan], [wanted], on_bad_chunk=lambda *_: None))
    rewrite = not scan.complete or bool(scan.bad_chunks)
    if rewrite:
        _rewrite(scan, file, records, tally)
    else:
        for _, channel_id, log_time, _ in records:
            tally.add(scan.channels[channel_id].topic, log_time)
    return {'file': file.name, 'bytes': scan.size, 'complete_before': scan.complete,
            'cut_at_byte': scan.cut_at, 'cut_reason': scan.cut_reason or None,
            'chunks_kept': len(scan.chunks) - len(scan.bad_chunks),
            'chunks_dropped': [{'byte': off, 'reason': why} for off, why in sorted(scan.bad_chunks.items())],
            'rewritten': rewrite, 'tally': tally}


def _hash_of(msgtype: str) -> str:
    return type_hash(msgtype) if msgtype else ''


def _rewrite(scan, file: Path, records, tally: BagTally) -> None:
    from mcap.writer import CompressionType, Writer
    tmp = file.with_name(file.name + '.reindex')
    with open(tmp, 'wb') as handle:
        writer = Writer(handle, compression=CompressionType.NONE)
        writer.start(profile='ros2', library='friction_fusion reindex')
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in scan.schemas.items()}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0),
                                                    c.metadata)
                       for cid, c in scan.channels.items()}
        for _, channel_id, log_time, data in records:
            writer.add_message(channel_ids[channel_id], log_time, data, log_time)
            tally.add(scan.channels[channel_id].topic, log_time)
        writer.finish()
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, file)
    fsync_dir(file.parent)


def reindex_sqlite(bag_dir: Path, file: Path) -> dict:
    import sqlite3
    try:
        merged = merge_wal(file)
        # read-write: a file in WAL mode then leaves no -shm/-wal files beside it once closed
        tally = sqlite_tally(file, writable=True)
    except sqlite3.Error as exc:
        raise UserError(f'cannot read {file}: {exc}') from None
    return {'file': file.name, 'bytes': file.stat().st_size, 'complete_before': not merged, 'cut_at_byte': None,
            'cut_reason': None, 'chunks_kept': None, 'chunks_dropped': [], 'rewritten': False,
            'wal_merged': merged, 'orphans': tally.orphans, 'tally': tally}


def reindex(bag: str | os.PathLike) -> dict:
    bag_dir = check_input_bag(bag)
    if not bag_dir.is_dir():
        raise UserError(f'{bag_dir} is not a bag directory')
    files = mcap_files(bag_dir)
    databases = sorted(p for p in bag_dir.glob('*.db3') if p.is_file())
    if bool(files) == bool(databases):
        raise UserError(f'{bag_dir} holds {len(files)} mcap and {len(databases)} sqlite3 files; '
                        'reindex needs a bag of mcap files or of sqlite3 files')
    results = ([reindex_mcap(bag_dir, file) for file in files] if files else
               [reindex_sqlite(bag_dir, file) for file in databases])
    # a split recording's files in recording order (not by name: _10 sorts before _2)
    results.sort(key=lambda r: (r['tally'].first_ns is None, r['tally'].first_ns or 0, r['file']))
    write_metadata_files(bag_dir, 'mcap' if files else 'sqlite3', [(r['file'], r['tally']) for r in results])
    whole = merged_tally([r.pop('tally') for r in results])
    span = 0.0 if whole.first_ns is None else (whole.last_ns - whole.first_ns) * 1e-9
    return {'bag': str(bag_dir), 'messages': whole.count, 'duration_s': round(span, 6),
            'last_log_time_ns': whole.last_ns,
            'topics': {name: t.count for name, t in whole.topics.items()}, 'files': results}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='friction_fusion reindex', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='rosbag2 directory (mcap or sqlite3 files, split bags too; '
                        'metadata.yaml may be missing)')
    args = parser.parse_args(argv)
    summary = reindex(args.bag)
    for file in summary['files']:
        if file['cut_at_byte'] is not None:
            print(f"reindex: {file['file']} was cut at byte {file['cut_at_byte']} of {file['bytes']} "
                  f"({file['cut_reason']}); the bag keeps {summary['messages']} messages, {summary['duration_s']:.3f} s",
                  file=sys.stderr)
        if file.get('orphans'):
            print(f"reindex: {file['file']}: {file['orphans']} messages name a topic id its topics table "
                  "lacks; metadata.yaml does not count them", file=sys.stderr)
        if file.get('wal_merged'):
            print(f"reindex: {file['file']}: merged the write-ahead log its recorder left "
                  f"(every committed message; the bag keeps {summary['messages']} messages)", file=sys.stderr)
    print_json_line(summary)
    return 0


def entry() -> None:
    sys.exit(run_cli(main, prog='friction_fusion reindex'))
