"""Pose messages of an MCAP file, read in one pass within the bounds of `limits`.

The top-level records come from `mcap.stream_reader.StreamReader` over a `BoundedFile` with
``emit_chunks`` (so it never decompresses), and a record longer than `MAX_RECORD_BYTES` is
refused before it is read. Each chunk is decompressed here (`bounded.inflate`: the declared
uncompressed size checked first, the output cut at that size) and its records parsed here too:
a chunk may hold only schema, channel and message records, each inside the chunk, a message at
most `MAX_MESSAGE_BYTES`. The file is read in order, not through its index, so no offset the
file claims is trusted. Only what the poses need is kept: the schemas of pose types (and of
command types where the commands are read; at most `MAX_MESSAGE_BYTES` each) and the channels
without their metadata.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from io import BytesIO
from pathlib import Path
from typing import Any

from formctl.errors import InputError
from formctl.experiments.recording.bounded import BoundedFile, Budget, inflate
from formctl.experiments.recording.limits import MAX_MESSAGE_BYTES, MAX_RECORD_BYTES
from formctl.experiments.recording.samples import Attr, Samples, ros2_types

#: A record's opcode and length: the nine bytes before its body.
_HEAD = struct.Struct("<BQ")
#: A message record's fields before its data: channel id, sequence, log and publish time [ns].
_MESSAGE = struct.Struct("<HIQQ")


def _records(data: bytes, where: str) -> Iterator[Any]:
    """The schema, channel and message records of one decompressed chunk. Messages, nearly
    every record, are unpacked here (the fields `mcap.records.Message.read` reads, at a fifth
    of its cost); schemas and channels by mcap."""
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Channel, Message, Schema

    pos, n = 0, len(data)
    view = memoryview(data)
    head, fields = _HEAD.unpack_from, _MESSAGE.unpack_from
    while pos < n:
        if n - pos < 9:
            raise InputError(f"{where}: a record header cut short at byte {pos}")
        opcode, length = head(data, pos)
        if length > n - pos - 9:
            raise InputError(f"{where}: a record of {length:,} bytes overruns its chunk")
        if opcode == Opcode.MESSAGE:
            if length > MAX_MESSAGE_BYTES or length < 22:
                raise InputError(f"{where}: a message of {length:,} bytes (limit 22…1 MiB)")
            channel_id, sequence, log_time, publish_time = fields(data, pos + 9)
            yield Message(
                channel_id=channel_id, sequence=sequence, log_time=log_time,
                publish_time=publish_time, data=data[pos + 31 : pos + 9 + length],
            )  # fmt: skip
            pos += 9 + length
            continue
        body = ReadDataStream(BytesIO(view[pos + 9 : pos + 9 + length]))
        if opcode == Opcode.SCHEMA:
            yield Schema.read(body)
        elif opcode == Opcode.CHANNEL:
            yield Channel.read(body)
        else:
            raise InputError(f"{where}: a chunk holds a record of opcode {opcode:#04x}")
        pos += 9 + length


def mcap_records(path: Path) -> Iterator[Any]:
    """Every schema, channel and message record of the file, chunks opened, in file order."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    where = str(path)
    with open(path, "rb") as raw:
        f = BoundedFile(raw, where)
        budget = Budget(where, f.size)
        reader = StreamReader(
            f,  # type: ignore[arg-type]  # it reads through .read alone
            emit_chunks=True,
            record_size_limit=min(MAX_RECORD_BYTES, f.size),
        )
        for k, record in enumerate(reader.records):
            if isinstance(record, Chunk):
                what = f"chunk {k}"
                data = inflate(
                    record.data, record.compression, record.uncompressed_size, budget, what
                )
                yield from _records(data, f"{where}: {what}")
            else:
                yield record


def _protobuf_decoders(path: Path) -> Any:
    """mcap's protobuf decoder factory (the ``mcap-protobuf-support`` package, interop extra)."""
    try:
        from mcap_protobuf.decoder import DecoderFactory
    except ImportError:
        raise InputError(
            f"{path}: protobuf messages need mcap-protobuf-support: pip install 'formctl[interop]'"
        ) from None
    return DecoderFactory()


def _bad_protobuf() -> tuple[type[BaseException], ...]:
    """What decoding a protobuf schema or message of a foreign file raises."""
    from google.protobuf.message import Error
    from mcap.exceptions import McapError

    return (Error, McapError, TypeError, ValueError)


def from_mcap(path: Path, samples: Samples) -> None:
    """The poses of an MCAP file with ROS 2 (cdr), protobuf or JSON messages into ``samples``.

    Protobuf messages (formctl's own export, `formctl export -f mcap`, and any Foxglove
    ``PoseInFrame`` recording) are decoded by `mcap_protobuf` from the descriptor set their
    schema carries."""
    from mcap.records import Channel, Message, Schema

    store: Any = None  # the message types, loaded at the first CDR message
    protobuf: Any = None  # mcap_protobuf's decoder factory, made at the first protobuf message
    decoders: dict[int, Any] = {}  # schema id -> decoder of its protobuf messages
    # kept: the schemas of pose types (with their data, at most a message's size) and each
    # channel without its metadata; ids are 16 bits, so at most 65,536 of each
    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    # channel id -> (channel, its schema, the schema's name) where its messages are read, else
    # None; what the records so far define (a schema or channel record met again resets it)
    reading: dict[int, tuple[Any, Any, str] | None] = {}
    for record in mcap_records(path):
        if isinstance(record, Schema):
            if len(record.data) > MAX_MESSAGE_BYTES:
                raise InputError(
                    f"{path}: schema {record.name[:80]!r} of {len(record.data):,} bytes"
                )
            schemas[record.id] = record if samples.wanted(record.name) else None
            reading.clear()
            continue
        if isinstance(record, Channel):
            channels[record.id] = Channel(
                id=record.id, schema_id=record.schema_id, topic=record.topic,
                message_encoding=record.message_encoding, metadata={},
            )  # fmt: skip
            reading.pop(record.id, None)
            continue
        if not isinstance(record, Message):
            continue
        if record.channel_id not in reading:
            channel = channels.get(record.channel_id)
            if channel is None:
                raise InputError(f"{path}: a message on channel {record.channel_id}, never defined")
            schema = schemas.get(channel.schema_id)
            name = schema.name if schema is not None else ""
            reading[record.channel_id] = (channel, schema, name) if samples.wanted(name) else None
        read = reading[record.channel_id]
        if read is None:
            continue
        channel, schema, name = read
        if channel.message_encoding == "cdr":
            store = store or ros2_types()
            msg = store.deserialize_cdr(record.data, name)
        elif channel.message_encoding == "json":
            msg = Attr(json.loads(record.data))
        elif channel.message_encoding == "protobuf" and schema is not None:
            if schema.id not in decoders:
                protobuf = protobuf or _protobuf_decoders(path)
                try:
                    decoders[schema.id] = protobuf.decoder_for("protobuf", schema)
                except _bad_protobuf() as e:  # a descriptor set that does not parse
                    raise InputError(
                        f"{path}: {channel.topic}: schema {name}: not a protobuf descriptor "
                        f"set ({type(e).__name__})"
                    ) from None
            decode = decoders[schema.id]
            if decode is None:
                raise InputError(
                    f"{path}: {channel.topic}: schema {name} ({schema.encoding}) is not a "
                    "protobuf descriptor set"
                )
            try:
                msg = decode(record.data)
            except _bad_protobuf() as e:  # bytes that are not a message of the schema
                raise InputError(
                    f"{path}: {channel.topic}: a message that is not a {name} ({type(e).__name__})"
                ) from None
        else:
            raise InputError(
                f"{path}: {channel.topic}: {channel.message_encoding} messages are not read; "
                "give ROS 2 (cdr), protobuf or JSON messages, or a rosbag2"
            )
        samples.take(channel.topic, name, msg, record.log_time)
