"""An MCAP file written from blocks of message records: the layout of ``mcap.writer.Writer(f,
compression=ZSTD)`` with its defaults (1 MiB chunks, every index, statistics, summary offsets,
CRCs of chunks and summary), taking thousands of messages in one call.

``Writer.add_message`` costs about 6 µs of Python per message (a ``Message`` record built,
statistics, a chunk index entry, seven small writes): 0.8 s for a 60 s column3 run's 132,001
messages, measured with their payloads ready. Here a block of messages arrives as one bytes
object of Message records already assembled (`formctl.results.export.wire`) and a chunk is one
slice of it: the same messages take 0.16 s, most of it zstd. The non-message records are
mcap's own (`mcap.records`, written by its ``RecordBuilder``).

What it copies from ``Writer`` and what breaks it: the schema and channel records opening the
first chunk, a chunk closed after the first message that takes it past `CHUNK_SIZE` bytes,
message indexes per chunk in the order of each channel's first message there, statistics counts
in the order of each channel's first message, the summary groups schemas, channels, statistics,
chunk indexes, attachment and metadata indexes (empty), summary offsets. A version of ``mcap``
writing another layout makes ``formctl export`` differ from it (not from itself);
``tests/results/test_export_bytes.py`` writes one run through ``Writer.add_message`` too and
holds the two to the same bytes.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO, Any

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC
from numpy.typing import NDArray

Array = NDArray[Any]
#: ``mcap.writer.Writer``'s default chunk size [bytes]
CHUNK_SIZE = 1024 * 1024
#: a Message record before its data: opcode, length, channel, sequence, log and publish time
MESSAGE_HEADER = struct.Struct("<BQHIQQ")


class ChunkedMcap:
    """An MCAP file being written to ``f``: `schema` and `channel` first, then blocks of
    messages (`add`), then `finish`."""

    def __init__(self, f: IO[bytes], profile: str, library: str):
        self._f = f
        self._offset = f.tell()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._prefix = RecordBuilder()  # schema and channel records: the first chunk's start
        self._chunk_indexes: list[ChunkIndex] = []
        self._pending = bytearray()
        self._pending_meta = np.zeros((0, 3), np.int64)  # channel, log time, record size
        self._first_chunk = True
        self._counts: dict[int, int] = {}
        self._message_count, self._start, self._end = 0, 0, 0
        b = RecordBuilder()
        Header(profile, library).write(b)
        self._write(MCAP0_MAGIC + b.end())

    def _write(self, data: bytes) -> None:
        self._f.write(data)
        self._offset += len(data)

    def schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; its id (1, 2, …)."""
        s = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(s)
        s.write(self._prefix)
        return s.id

    def channel(self, topic: str, encoding: str, schema_id: int) -> int:
        """Register a channel; its id (1, 2, …)."""
        c = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=encoding,
            schema_id=schema_id,
            metadata={},
        )
        self._channels.append(c)
        c.write(self._prefix)
        return c.id

    def add(self, records: bytes, channel: Array, log_time: Array, sizes: Array) -> None:
        """Messages in file order: ``records`` their Message records back to back
        (`MESSAGE_HEADER` then the data), channel (M,) ids, log_time (M,) [ns], sizes (M,)
        [bytes] of the records."""
        if not len(channel):
            return
        meta = np.column_stack([channel, log_time, sizes]).astype(np.int64)
        self._pending += records
        self._pending_meta = np.concatenate([self._pending_meta, meta])
        ids, first, n = np.unique(meta[:, 0], return_index=True, return_counts=True)
        for k in np.argsort(first, kind="stable").tolist():
            ch = int(ids[k])
            self._counts[ch] = self._counts.get(ch, 0) + int(n[k])
        if self._message_count == 0:
            self._start = int(meta[0, 1])
        self._start = min(self._start, int(meta[:, 1].min()))
        self._end = max(self._end, int(meta[:, 1].max()))
        self._message_count += len(meta)
        while len(self._pending_meta):
            ends = np.cumsum(self._pending_meta[:, 2])
            room = CHUNK_SIZE - (self._prefix.count if self._first_chunk else 0)
            last = int(np.searchsorted(ends, room, side="right"))
            if last >= len(ends):
                break
            self._chunk(last + 1)

    def _chunk(self, m: int) -> None:
        """Close a chunk of the first m pending messages."""
        meta, self._pending_meta = self._pending_meta[:m], self._pending_meta[m:]
        size = int(meta[:, 2].sum())
        body = bytes(self._pending[:size])
        del self._pending[:size]
        head = self._prefix.end() if self._first_chunk else b""
        self._first_chunk = False
        data = head + body
        compressed = zstandard.compress(data)
        chunk = Chunk(
            compression="zstd",
            data=compressed,
            message_start_time=int(meta[:, 1].min()),
            message_end_time=int(meta[:, 1].max()),
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        b = RecordBuilder()
        chunk.write(b)
        record = b.end()
        start = self._offset
        self._write(record)
        offsets = len(head) + np.cumsum(meta[:, 2]) - meta[:, 2]
        index = ChunkIndex(
            message_start_time=chunk.message_start_time,
            message_end_time=chunk.message_end_time,
            chunk_start_offset=start,
            chunk_length=len(record),
            message_index_offsets={},
            message_index_length=0,
            compression=chunk.compression,
            compressed_size=len(compressed),
            uncompressed_size=len(data),
        )
        ids, first = np.unique(meta[:, 0], return_index=True)
        parts, at = [], self._offset
        for ch in ids[np.argsort(first)].tolist():
            sel = meta[:, 0] == ch
            pairs = np.column_stack([meta[sel, 1], offsets[sel]]).astype("<u8").tobytes()
            index.message_index_offsets[ch] = at
            part = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + len(pairs), ch, len(pairs))
            parts += [part, pairs]
            at += len(part) + len(pairs)
        indexes = b"".join(parts)
        index.message_index_length = len(indexes)
        self._write(indexes)
        self._chunk_indexes.append(index)

    def finish(self) -> None:
        """Close the last chunk, write the summary and the footer."""
        if len(self._pending_meta):
            self._chunk(len(self._pending_meta))
        b = RecordBuilder()
        DataEnd(0).write(b)
        self._write(b.end())
        summary_start = self._offset
        s = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: list[Any]) -> None:
            begin = s.count
            for r in records:
                r.write(s)
            offsets.append(SummaryOffset(opcode, summary_start + begin, s.count - begin))

        stats = Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=0,
            chunk_count=len(self._chunk_indexes),
            message_start_time=self._start,
            message_end_time=self._end,
            channel_message_counts=self._counts,
        )
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, [])
        offset_start = summary_start + s.count
        for o in offsets:
            o.write(s)
        summary = s.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        b = RecordBuilder()
        Footer(
            summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc
        ).write(b)
        self._write(summary + b.end() + MCAP0_MAGIC)
