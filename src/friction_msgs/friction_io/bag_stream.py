"""A rosbag2 writer for recording: readable at every moment up to its last flush.

``flush()`` ends the MCAP chunk in progress (the ``mcap`` package's writer), fsyncs the file and
rewrites ``metadata.yaml`` with what is on disk; for sqlite3 storage it commits. A recorder that
calls it on a clock loses at most that interval to a power cut. Closing writes the MCAP summary
and footer, so a cleanly stopped recording is an ordinary indexed bag (rosbags, ``ros2 bag``).
The chunks are uncompressed, as the tools' bags are: less CPU while recording, and a file cut
inside a chunk still yields that chunk's complete messages.
"""
from __future__ import annotations

import os
from pathlib import Path

from .bag_metadata import BagTally, TopicTally, fsync_dir, type_hash, write_metadata
from .cli import UserError

CHUNK_BYTES = 64 * 1024


class FlushingBagWriter:
    """``write_raw(topic, cdr, log_time_ns, msgtype)``, ``flush()``; a context manager."""

    def __init__(self, path: str | os.PathLike, storage: str = 'mcap', chunk_bytes: int = CHUNK_BYTES):
        self.path = Path(path)
        if self.path.exists():
            raise UserError(f'output {self.path} exists; remove it or choose another name')
        if storage not in ('mcap', 'sqlite3'):
            raise UserError(f'unknown storage {storage!r}; choose mcap or sqlite3')
        if not self.path.parent.exists():
            raise UserError(f'output directory {self.path.parent} does not exist')
        self.storage = storage
        self.chunk_bytes = chunk_bytes
        self.file_name = f'{self.path.name}.{"mcap" if storage == "mcap" else "db3"}'
        self.tally = BagTally()
        self._channels: dict[str, int] = {}   # topic -> mcap channel id / rosbags connection
        self._schemas: dict[str, int] = {}
        self._handle = self._mcap = self._rosbags = None

    @property
    def counts(self) -> dict[str, int]:
        return {name: t.count for name, t in self.tally.topics.items()}

    def __enter__(self):
        self.path.mkdir()
        if self.storage == 'mcap':
            from mcap.writer import CompressionType, Writer
            self._handle = open(self.path / self.file_name, 'wb')
            self._mcap = Writer(self._handle, chunk_size=self.chunk_bytes, compression=CompressionType.NONE)
            self._mcap.start(profile='ros2', library='friction_fusion record')
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer
            self.path.rmdir()   # rosbags creates the directory itself
            self._rosbags = Writer(self.path, version=9, storage_plugin=StoragePlugin.SQLITE3)
            self._rosbags.open()
        self.flush()
        fsync_dir(self.path.parent)
        return self

    def __exit__(self, exc_type, exc, tb):
        # Whatever stopped the recording, what was received is kept and the bag closed.
        self.close()
        return False

    def close(self) -> None:
        if self._mcap is not None:
            self._mcap.finish()
            self._handle.flush()
            os.fsync(self._handle.fileno())
            self._handle.close()
            self._mcap = None
            write_metadata(self.path, self.storage, self.file_name, self.tally)
        elif self._rosbags is not None:
            self._rosbags.close()   # commits and writes its own metadata.yaml
            self._rosbags = None

    def _channel(self, topic: str, msgtype: str):
        channel = self._channels.get(topic)
        if channel is not None:
            return channel
        from .bag import typestore
        self.tally.topics[topic] = TopicTally(topic, msgtype, type_hash(msgtype))
        if self._mcap is not None:
            schema = self._schemas.get(msgtype)
            if schema is None:
                try:
                    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
                except Exception:  # noqa: BLE001 - no definition known: record without a schema
                    text = ''
                schema = self._mcap.register_schema(msgtype, 'ros2msg', text.encode())
                self._schemas[msgtype] = schema
            channel = self._mcap.register_channel(topic, 'cdr', schema, {'offered_qos_profiles': '[]'})
        else:
            channel = self._rosbags.add_connection(topic, msgtype, typestore=typestore())
        self._channels[topic] = channel
        return channel

    def write_raw(self, topic: str, raw: bytes, log_time_ns: int, msgtype: str) -> None:
        channel = self._channel(topic, msgtype)
        log_time_ns = int(log_time_ns)
        if self._mcap is not None:
            self._mcap.add_message(channel, log_time_ns, bytes(raw), log_time_ns)
        else:
            self._rosbags.write(channel, log_time_ns, bytes(raw))
        self.tally.add(topic, log_time_ns)

    def flush(self) -> None:
        """Make everything written so far durable and described by metadata.yaml."""
        if self._mcap is not None:
            self._mcap.flush()
            os.fsync(self._handle.fileno())
        else:
            # rosbags' sqlite3 writer keeps one transaction open until close; commit it here
            # (sqlite's default synchronous=FULL syncs the database on commit).
            self._rosbags.storage.conn.commit()
        write_metadata(self.path, self.storage, self.file_name, self.tally)
