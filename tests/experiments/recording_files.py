"""Recordings built byte by byte for the reader tests: valid ones (ROS 2 PoseStamped in an
MCAP, a ROS 1 bag, a rosbag2 folder) and hostile ones (compression bombs, lying sizes).

MCAP records follow the MCAP specification (magic, header, chunk, data end, footer, magic); a
ROS 1 bag follows the rosbag V2.0 format (records of a header of ``name=value`` fields and a
data block). The pose recordings hold robots moving at 0.1 m/s along x, one pose per 10 ms.
"""

from __future__ import annotations

import bz2
import functools
import math
import struct
from pathlib import Path
from typing import Any

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Chunk, DataEnd, Footer, Header

MCAP_MAGIC = b"\x89MCAP0\r\n"
POSE = "geometry_msgs/msg/PoseStamped"


def compress(data: bytes, how: str) -> bytes:
    if how == "zstd":
        return zstandard.ZstdCompressor(level=19).compress(data)
    if how == "lz4":
        return lz4.frame.compress(data)
    if how == "bz2":
        return bz2.compress(data, 9)
    assert how in ("", "none")
    return data


@functools.cache
def zeros_compressed(n: int, how: str) -> bytes:
    """n zero bytes compressed, built in 1 MiB pieces (the test never holds n bytes)."""
    piece = bytes(2**20)
    if how == "zstd":
        c = zstandard.ZstdCompressor(level=3).compressobj()
        return b"".join(c.compress(piece) for _ in range(n // len(piece))) + c.flush()
    if how == "lz4":
        c4 = lz4.frame.LZ4FrameCompressor()
        parts = [c4.begin()] + [c4.compress(piece) for _ in range(n // len(piece))]
        return b"".join(parts) + c4.flush()
    cb = bz2.BZ2Compressor(9)
    return b"".join(cb.compress(piece) for _ in range(n // len(piece))) + cb.flush()


def mcap_file(path: Path, chunks: list[tuple[bytes, str, int]], pad: bytes = b"") -> Path:
    """An MCAP file of chunks (compressed data, compression, declared uncompressed size),
    after the records ``pad``."""
    b = RecordBuilder()
    b.write(MCAP_MAGIC)
    Header(profile="ros2", library="test").write(b)
    b.write(pad)
    for data, how, size in chunks:
        Chunk(compression=how, data=data, message_start_time=0, message_end_time=0,
              uncompressed_crc=0, uncompressed_size=size).write(b)  # fmt: skip
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    b.write(MCAP_MAGIC)
    path.write_bytes(b.end())
    return path


@functools.cache
def schema_chunk(n: int, size: int, first_id: int = 1) -> bytes:
    """The records of a chunk: n schemas (not of a pose type) of ``size`` zero bytes each."""
    from mcap.records import Schema

    b = RecordBuilder()
    for k in range(n):
        Schema(id=first_id + k, name="bulk", encoding="x", data=bytes(size)).write(b)
    return b.end()


def attachment(size: int) -> bytes:
    """A top-level attachment record of ``size`` zero bytes (a file that is large on disk)."""
    from mcap.records import Attachment

    b = RecordBuilder()
    Attachment(create_time=0, log_time=0, name="pad", media_type="x", data=bytes(size)).write(b)
    return b.end()


@functools.cache
def _store() -> Any:
    """The ROS 2 type store, built once (about 30 ms each: one per message would be most of
    a recording's writing time)."""
    from formctl.experiments.recording.samples import ros2_types

    return ros2_types()


def pose_cdr(t: float, x: float, y: float, psi: float) -> bytes:
    """A ROS 2 PoseStamped, CDR-serialised."""
    store = _store()
    ts = store.types
    sec = int(t)
    msg = ts["geometry_msgs/msg/PoseStamped"](
        header=ts["std_msgs/msg/Header"](
            stamp=ts["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
            frame_id="world",
        ),
        pose=ts["geometry_msgs/msg/Pose"](
            position=ts["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=ts["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2)
            ),
        ),
    )
    return bytes(store.serialize_cdr(msg, POSE))


def track(robot: int, k: int, t0: float = 100.0) -> tuple[float, float, float, float]:
    """Pose k of robot ``robot``: (t [s], x [m], y [m], ψ [rad]), 0.1 m/s along x."""
    t = t0 + 0.01 * k
    return t, 0.001 * k - 0.1 * robot, 0.0, 0.0


def pose_mcap(path: Path, robots: int = 3, ticks: int = 200, compression: str = "zstd") -> Path:
    """A valid MCAP of PoseStamped on /robot<i>/pose, written by the mcap library."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType[compression.upper()])
        w.start(profile="ros2", library="test")
        schema = w.register_schema(POSE, "ros2msg", b"")
        chans = [w.register_channel(f"/robot{i}/pose", "cdr", schema) for i in range(robots)]
        for k in range(ticks):
            for i, ch in enumerate(chans):
                t, x, y, psi = track(i, k)
                ns = int(round(t * 1e9))
                w.add_message(ch, log_time=ns, data=pose_cdr(t, x, y, psi), publish_time=ns)
        w.finish()
    return path


def pose_bag1(path: Path, robots: int = 3, ticks: int = 200, compression: str = "bz2") -> Path:
    """A valid ROS 1 bag of PoseStamped on /robot<i>/pose, written by rosbags."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    ts = store.types
    w = Writer(path)
    if compression != "none":
        w.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    with w:
        conns = [w.add_connection(f"/robot{i}/pose", POSE, typestore=store) for i in range(robots)]
        for k in range(ticks):
            for i, conn in enumerate(conns):
                t, x, y, psi = track(i, k)
                sec = int(t)
                msg = ts[POSE](
                    header=ts["std_msgs/msg/Header"](
                        seq=k,
                        stamp=ts["builtin_interfaces/msg/Time"](
                            sec=sec, nanosec=int(round((t - sec) * 1e9))
                        ),
                        frame_id="world",
                    ),
                    pose=ts["geometry_msgs/msg/Pose"](
                        position=ts["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                        orientation=ts["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                w.write(conn, int(round(t * 1e9)), store.serialize_ros1(msg, POSE))
    return path


def pose_rosbag2(path: Path, robots: int = 3, ticks: int = 200) -> Path:
    """A valid rosbag2 folder (sqlite3) of PoseStamped on /robot<i>/pose, written by rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _store()
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = [w.add_connection(f"/robot{i}/pose", POSE, typestore=store) for i in range(robots)]
        for k in range(ticks):
            for i, conn in enumerate(conns):
                t, x, y, psi = track(i, k)
                w.write(conn, int(round(t * 1e9)), pose_cdr(t, x, y, psi))
    return path


def _field(name: str, value: bytes) -> bytes:
    f = name.encode() + b"=" + value
    return struct.pack("<I", len(f)) + f


def bag1_record(fields: dict[str, bytes], data: bytes) -> bytes:
    header = b"".join(_field(k, v) for k, v in fields.items())
    return struct.pack("<I", len(header)) + header + struct.pack("<I", len(data)) + data


def bag1_file(path: Path, chunks: list[tuple[bytes, str, int]]) -> Path:
    """A ROS 1 bag of a bag header and chunks (compressed data, compression, declared size);
    its index position is the end of the file (no connection or chunk info records)."""
    body = b"".join(
        bag1_record({"op": b"\x05", "compression": how.encode(), "size": struct.pack("<I", n)}, d)
        for d, how, n in chunks
    )

    def head(index_pos: int) -> bytes:
        fields = {
            "op": b"\x03",
            "index_pos": struct.pack("<Q", index_pos),
            "conn_count": struct.pack("<I", 0),
            "chunk_count": struct.pack("<I", len(chunks)),
        }
        short = bag1_record(fields, b"")
        return bag1_record(fields, b" " * (4096 - len(short)))  # padded as rosbag pads it

    magic = b"#ROSBAG V2.0\n"
    path.write_bytes(magic + head(len(magic) + len(head(0)) + len(body)) + body)
    return path
