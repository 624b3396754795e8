"""Tolerant MCAP reading: every complete record of a file, whether it was closed cleanly or cut.

A recorder killed by a power cut leaves an MCAP file without its summary and footer, often
ending inside a record. The file is walked record by record from the start (never through the
summary, which a cut file lacks), so whatever was written completely is found. Chunks are
decoded by the ``mcap`` package, which checks each chunk's CRC; a chunk that fails is reported
and skipped, the rest is read. A cut inside an uncompressed chunk keeps the complete message
records before the cut (their CRC cannot be checked: it covers the whole chunk).

``scan(path)`` gives the file's layout (schemas, channels, chunks, where it is cut);
``messages(scans, channel_ids)`` yields the messages of one or more files in log-time order,
ties in file order (as rosbags orders them).
"""
from __future__ import annotations

import heapq
import io
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

MAGIC = b'\x89MCAP0\r\n'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_LAST = 0x0F          # highest opcode of the MCAP specification (DataEnd)
_RECORD = struct.Struct('<BQ')           # opcode, body length
_CHUNK_HEAD = struct.Struct('<QQQI')     # message start/end time, uncompressed size, CRC
_MESSAGE_HEAD = struct.Struct('<HIQQ')   # channel id, sequence, log time, publish time


@dataclass
class ChunkRef:
    offset: int                 # file offset of the chunk record
    start_ns: int
    end_ns: int
    compression: str
    uncompressed_size: int
    crc: int
    data: memoryview            # the chunk's (compressed) records
    data_offset: int            # file offset of ``data``
    partial: bool = False       # cut inside this chunk: only its complete records are kept


@dataclass
class McapScan:
    path: Path
    size: int
    complete: bool = False               # footer and end magic found
    cut_at: int | None = None            # cut files: byte offset where the complete records end
    cut_reason: str = ''
    schemas: dict = field(default_factory=dict)    # id -> mcap.records.Schema
    channels: dict = field(default_factory=dict)   # id -> mcap.records.Channel
    chunks: list = field(default_factory=list)     # ChunkRef, file order
    loose: list = field(default_factory=list)      # (log_time, offset, 0, channel_id, data) outside chunks
    bad_chunks: dict = field(default_factory=dict)  # offset -> reason (CRC, decompression, layout)


class NotMcap(ValueError):
    """The file does not start with the MCAP magic."""


def scan(path: str | Path) -> McapScan:
    """Walk ``path`` record by record; see the module docstring."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Schema
    path = Path(path)
    data = memoryview(path.read_bytes())
    result = McapScan(path, len(data))
    if bytes(data[:len(MAGIC)]) != MAGIC[:len(data)]:
        raise NotMcap(f'{path} is not an MCAP file')
    if len(data) < len(MAGIC):
        result.cut_at, result.cut_reason = 0, 'no complete start magic'
        return result

    def body_stream(start, end):
        return ReadDataStream(io.BytesIO(data[start:end]))

    pos = len(MAGIC)
    while True:
        if pos + _RECORD.size > len(data):
            result.cut_at, result.cut_reason = pos, 'ends between records'
            break
        opcode, length = _RECORD.unpack_from(data, pos)
        start, end = pos + _RECORD.size, pos + _RECORD.size + length
        if opcode == 0 or opcode > OP_LAST:
            result.cut_at, result.cut_reason = pos, f'unreadable record (opcode {opcode:#x})'
            break
        if end > len(data):
            result.cut_at, result.cut_reason = pos, 'ends inside a record'
            if opcode == OP_CHUNK:
                partial = _chunk_ref(data, pos, start, len(data), partial=True)
                if partial is not None:
                    result.chunks.append(partial)
                    result.cut_at = partial.data_offset + _complete_prefix(partial.data)
                    result.cut_reason = 'ends inside a chunk; its complete records are kept'
            break
        if opcode in (OP_SCHEMA, OP_CHANNEL):
            try:
                record = (Schema if opcode == OP_SCHEMA else Channel).read(body_stream(start, end))
            except Exception:  # noqa: BLE001 - damaged bytes: nothing after it can be trusted
                result.cut_at, result.cut_reason = pos, 'unreadable schema or channel record'
                break
            (result.schemas if opcode == OP_SCHEMA else result.channels)[record.id] = record
        elif opcode == OP_MESSAGE:
            channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, start)
            result.loose.append((log_time, pos, 0, channel_id, bytes(data[start + _MESSAGE_HEAD.size:end])))
        elif opcode == OP_CHUNK:
            chunk = _chunk_ref(data, pos, start, end)
            if chunk is None:
                result.bad_chunks[pos] = 'unreadable chunk header'
            else:
                result.chunks.append(chunk)
        elif opcode == OP_FOOTER:
            if bytes(data[end:end + len(MAGIC)]) == MAGIC:
                result.complete = True
            else:
                result.cut_at, result.cut_reason = end, 'no end magic after the footer'
            break
        pos = end
    if not result.complete or not result.channels:
        # A cut file has no summary: its schemas and channels are inside the chunks.
        for chunk in result.chunks:
            try:
                records = _chunk_records(chunk)
            except Exception as exc:  # noqa: BLE001 - CRC, decompression or layout
                result.bad_chunks[chunk.offset] = str(exc)
                continue
            for record in records:
                if isinstance(record, Schema):
                    result.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    result.channels.setdefault(record.id, record)
    return result


def _chunk_ref(data: memoryview, offset: int, start: int, end: int, partial: bool = False) -> ChunkRef | None:
    """The chunk record at ``offset`` (body ``start:end``); None if even its header is cut."""
    head = start + _CHUNK_HEAD.size
    if head + 4 > end:
        return None
    start_ns, end_ns, size, crc = _CHUNK_HEAD.unpack_from(data, start)
    (name_len,) = struct.unpack_from('<I', data, head)
    records_at = head + 4 + name_len + 8
    if records_at > end:
        return None
    compression = bytes(data[head + 4:head + 4 + name_len]).decode('utf-8', 'replace')
    (records_len,) = struct.unpack_from('<Q', data, records_at - 8)
    records_end = records_at + records_len
    if partial:
        if compression:
            return None   # a cut compressed stream cannot be decoded
        records_end = min(records_end, end)
    elif records_end > end:
        return None
    return ChunkRef(offset, start_ns, end_ns, compression, size, crc, data[records_at:records_end],
                    records_at, partial)


def _complete_prefix(raw: memoryview) -> int:
    """Length of the complete records at the start of uncompressed chunk content."""
    pos = 0
    while pos + _RECORD.size <= len(raw):
        _, length = _RECORD.unpack_from(raw, pos)
        if pos + _RECORD.size + length > len(raw):
            break
        pos += _RECORD.size + length
    return pos


def _chunk_records(chunk: ChunkRef) -> list:
    """Schema, Channel and Message records of a chunk, CRC checked by the mcap package."""
    from mcap.records import Chunk
    from mcap.stream_reader import breakup_chunk
    if chunk.partial:
        prefix = chunk.data[:_complete_prefix(chunk.data)]
        record = Chunk(compression='', data=bytes(prefix), message_start_time=chunk.start_ns,
                       message_end_time=chunk.end_ns, uncompressed_crc=0, uncompressed_size=len(prefix))
    else:
        record = Chunk(compression=chunk.compression, data=bytes(chunk.data),
                       message_start_time=chunk.start_ns, message_end_time=chunk.end_ns,
                       uncompressed_crc=chunk.crc, uncompressed_size=chunk.uncompressed_size)
    return breakup_chunk(record, validate_crc=True)


def _chunk_messages(chunk: ChunkRef, wanted: set, index: int) -> list:
    """(log time, file index, chunk offset, record number, channel id, data) of the chunk's
    Message records on ``wanted`` channels, in file order: the chunk decompressed and its CRC
    checked by the mcap package, its records walked here (the package builds a record object
    and reads each field through a stream, which costs more than the rest of reading a bag)."""
    from mcap.records import Chunk
    from mcap.stream_reader import get_chunk_data_stream
    if chunk.partial:
        data = bytes(chunk.data[:_complete_prefix(chunk.data)])
    else:
        record = Chunk(compression=chunk.compression, data=bytes(chunk.data),
                       message_start_time=chunk.start_ns, message_end_time=chunk.end_ns,
                       uncompressed_crc=chunk.crc, uncompressed_size=chunk.uncompressed_size)
        stream, _ = get_chunk_data_stream(record, validate_crc=True)
        data = stream.read(-1)
    found, pos, number, size = [], 0, 0, len(data)
    record_head, message_head = _RECORD, _MESSAGE_HEAD
    while pos < size:
        if pos + record_head.size > size:
            raise ValueError(f'chunk record at byte {pos} is cut')
        opcode, length = record_head.unpack_from(data, pos)
        start = pos + record_head.size
        pos = start + length
        if pos > size:
            raise ValueError(f'chunk record at byte {start - record_head.size} overruns the chunk')
        if opcode == OP_MESSAGE:
            if length < message_head.size:
                raise ValueError(f'message record at byte {start - record_head.size} is too short')
            channel_id, _, log_time, _ = message_head.unpack_from(data, start)
            if channel_id in wanted:
                found.append((log_time, index, chunk.offset, number, channel_id,
                              data[start + message_head.size:pos]))
        number += 1
    return found


def messages(scans: Sequence[McapScan], channel_ids: Sequence[set],
             on_bad_chunk: Callable[[McapScan, int, str], None]) -> Iterator[tuple[int, int, int, bytes]]:
    """Yield ``(file index, channel id, log time, data)`` of the wanted channels, log-time order.

    ``channel_ids[i]`` are the channels wanted from ``scans[i]``. Chunks are decoded only when
    the merge reaches their start time; a chunk that fails its CRC (or does not decode) is passed
    to ``on_bad_chunk`` once and skipped.
    """
    sequential = _sequential_chunks(scans, channel_ids)
    if sequential is not None:
        merged = _one_after_another(scans[0], channel_ids[0], sequential, on_bad_chunk)
    else:
        sources = []
        for index, (file_scan, wanted) in enumerate(zip(scans, channel_ids)):
            loose = sorted((m for m in file_scan.loose if m[3] in wanted), key=lambda m: m[0])
            sources.append(((t, index, off, i, cid, d) for t, off, i, cid, d in loose))
            for chunk in file_scan.chunks:
                sources.append(_chunk_source(file_scan, index, chunk, wanted, on_bad_chunk))
        merged = heapq.merge(*sources)
    for log_time, index, _, seq, channel_id, data in merged:
        if seq >= 0:   # seq -1: a chunk's start-time marker
            yield index, channel_id, log_time, data


def _sequential_chunks(scans: Sequence[McapScan], channel_ids: Sequence[set]) -> list | None:
    """The chunks of a lone file without wanted messages outside chunks, in time order, when each
    chunk's time range ends before the next one's begins, or where the next one begins if it
    follows in the file (as a recorder writes them: the merge takes equal log times in file
    order); else None."""
    if len(scans) != 1 or any(m[3] in channel_ids[0] for m in scans[0].loose):
        return None
    chunks = sorted(scans[0].chunks, key=lambda c: (c.start_ns, c.offset))
    if any((a.end_ns, a.offset) >= (b.start_ns, b.offset) for a, b in zip(chunks, chunks[1:])):
        return None
    return chunks


def _one_after_another(file_scan, wanted, chunks, on_bad_chunk):
    """The merge of :func:`messages` over ``chunks`` (:func:`_sequential_chunks`) without its heap:
    while every chunk's messages lie within its time range, the merge yields one chunk's after
    the other's, each decoded once the one before is done; from a chunk that strays outside its
    range on, the merge of it and the chunks after it (what the merge holds at that point)."""
    for k, chunk in enumerate(chunks):
        source = _chunk_source(file_scan, 0, chunk, wanted, on_bad_chunk)
        next(source)                                  # its start-time marker
        found = list(source)
        if found and not chunk.start_ns <= found[0][0] <= found[-1][0] <= chunk.end_ns:
            rest = [_chunk_source(file_scan, 0, c, wanted, on_bad_chunk) for c in chunks[k + 1:]]
            yield from heapq.merge(iter(found), *rest)
            return
        yield from found


def _chunk_source(file_scan, index, chunk, wanted, on_bad_chunk):
    # The marker sorts before every message of the chunk, so the chunk is decoded only when the
    # merge gets there (one chunk in memory at a time for time-ordered files).
    yield (chunk.start_ns, index, chunk.offset, -1, 0, b'')
    if chunk.offset in file_scan.bad_chunks:
        on_bad_chunk(file_scan, chunk.offset, file_scan.bad_chunks[chunk.offset])
        return
    try:
        found = _chunk_messages(chunk, wanted, index)
    except Exception as exc:  # noqa: BLE001 - CRC, decompression or layout
        file_scan.bad_chunks[chunk.offset] = str(exc)
        on_bad_chunk(file_scan, chunk.offset, str(exc))
        return
    found.sort(key=lambda m: m[0])   # stable: ties stay in file order
    yield from found
