"""Pose messages of ROS bags, within the bounds of `limits`.

* **ROS 1 ``.bag``**: before `rosbags` opens it, `check_bag1` walks every record of the file in
  order: each header and data length within the file (`MAX_RECORD_BYTES`), each chunk's declared
  uncompressed size within `MAX_CHUNK_BYTES` and its data decompressed, to at most that size
  (`bounded.inflate`: bz2, lz4), against the recording's budget; the index the reader follows
  (the bag header's ``index_pos``, every chunk info's ``chunk_pos``) must point at a record so
  checked. `rosbags` then decompresses only chunks known to fit (a second decompression: the
  price of keeping its reader and its ROS 1 message definitions).
* **rosbag2 folder**: ``metadata.yaml`` at most `MAX_METADATA_BYTES`, without YAML aliases (a
  billion-laughs file expands where a reader flattens it); an ``mcap`` storage is read
  by `formctl.experiments.recording.mcap_read` file by file; an ``sqlite3`` storage has its
  largest message checked in SQL (``length(data)``, no blob loaded) before `rosbags` reads it.
  A compressed bag (``compression_mode``) is refused: `rosbags` would decompress it unbounded.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path, PurePath

import yaml

from formctl.errors import InputError
from formctl.experiments.recording.bounded import BoundedFile, Budget, inflate
from formctl.experiments.recording.limits import (
    MAX_MESSAGE_BYTES,
    MAX_METADATA_BYTES,
    MAX_RECORD_BYTES,
)
from formctl.experiments.recording.mcap_read import from_mcap
from formctl.experiments.recording.samples import Samples, ros2_types
from formctl.scenario.reader import SAFE_LOADER

BAG1_MAGIC = b"#ROSBAG V2.0\n"
_CHUNK = 0x05
#: record op → the header field by which the reader seeks (bag header, chunk info)
_POINTERS = {0x03: "index_pos", 0x06: "chunk_pos"}


def _u32(f: BoundedFile) -> int:
    return int.from_bytes(f.read(4), "little") if f.size - f.tell() >= 4 else -1


def _fields(header: bytes, where: str) -> dict[str, bytes]:
    out, pos = {}, 0
    while pos < len(header):
        n = int.from_bytes(header[pos : pos + 4], "little")
        field = header[pos + 4 : pos + 4 + n]
        if n > len(header) - pos - 4 or b"=" not in field:
            raise InputError(f"{where}: a record header field overruns its header")
        name, _, value = field.partition(b"=")
        out[name.decode("latin-1")] = value
        pos += 4 + n
    return out


def check_bag1(path: Path) -> None:
    """Walk a ROS 1 bag's records (module docstring); an `InputError` at the first that is out
    of bounds."""
    where = str(path)
    with open(path, "rb") as raw:
        f = BoundedFile(raw, where)
        if f.size < len(BAG1_MAGIC) or f.read(len(BAG1_MAGIC)) != BAG1_MAGIC:
            raise InputError(f"{where}: not a ROS 1 bag (no '#ROSBAG V2.0' line)")
        budget = Budget(where, f.size)
        starts: set[int] = set()
        pointers: list[tuple[str, int]] = []
        while f.tell() < f.size:
            start = f.tell()
            starts.add(start)
            n = _u32(f)
            if not 0 <= n <= min(MAX_RECORD_BYTES, f.size - f.tell()):
                raise InputError(f"{where}: at byte {start}: a record header of {n:,} bytes")
            fields = _fields(f.read(n), f"{where}: at byte {start}")
            m = _u32(f)
            if not 0 <= m <= min(MAX_RECORD_BYTES, f.size - f.tell()):
                raise InputError(f"{where}: at byte {start}: a record of {m:,} data bytes")
            op = fields.get("op", b"")[:1]
            if op == bytes([_CHUNK]):
                size = int.from_bytes(fields.get("size", b"")[:4], "little")
                compression = fields.get("compression", b"none").decode("latin-1")
                inflate(f.read(m), compression, size, budget, f"chunk at byte {start}")
            else:
                name = _POINTERS.get(op[0]) if op else None
                if name:
                    pos = int.from_bytes(fields.get(name, b""), "little")
                    if not len(BAG1_MAGIC) <= pos <= f.size:
                        hint = " (an unindexed bag: rosbag reindex)" if pos == 0 else ""
                        raise InputError(
                            f"{where}: at byte {start}: {name} {pos} is outside the file{hint}"
                        )
                    pointers.append((name, pos))
                f.seek(m, 1)
        for name, pos in pointers:
            if pos not in starts and not (name == "index_pos" and pos == f.size):
                raise InputError(f"{where}: {name} {pos} points at no record")


def _rosbag2_storage(path: Path) -> tuple[str, list[Path]]:
    meta = path / "metadata.yaml"
    if not meta.is_file():
        raise InputError(f"{path}: not a rosbag2 folder (no metadata.yaml)")
    if meta.stat().st_size > MAX_METADATA_BYTES:
        raise InputError(f"{meta}: larger than {MAX_METADATA_BYTES:,} bytes")
    text = meta.read_text(encoding="utf-8", errors="replace")
    if "*" in text and any(isinstance(e, yaml.AliasEvent) for e in yaml.parse(text, SAFE_LOADER)):
        raise InputError(f"{meta}: uses YAML aliases, which rosbag2 never writes")
    doc = yaml.load(text, Loader=SAFE_LOADER)
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise InputError(f"{meta}: no rosbag2_bagfile_information")
    mode = str(info.get("compression_mode") or "").lower()
    if mode not in ("", "none"):
        how = str(info.get("compression_format"))[:20]
        raise InputError(
            f"{meta}: a compressed bag ({how!r}, {mode[:20]!r} mode) is not "
            "read; convert it uncompressed (ros2 bag convert) or export it as MCAP"
        )
    files = [path / PurePath(str(x)).name for x in info.get("relative_file_paths") or []]
    return str(info.get("storage_identifier", "")), files


def _check_sqlite(db: Path) -> None:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        (largest,) = con.execute("SELECT max(length(data)) FROM messages").fetchone()
    finally:
        con.close()
    if largest is not None and largest > MAX_MESSAGE_BYTES:
        raise InputError(f"{db}: a message of {largest:,} bytes (limit {MAX_MESSAGE_BYTES:,})")


def from_bag(path: Path, samples: Samples) -> None:
    """The poses (and commands, where ``samples`` collects them) of a rosbag2 folder or a ROS 1
    ``.bag`` into ``samples``."""
    if path.is_dir():
        storage, files = _rosbag2_storage(path)
        if storage == "mcap":
            for file in files:
                from_mcap(file, samples)
            return
        for file in files:
            if file.is_file():
                _check_sqlite(file)
    else:
        check_bag1(path)
    _with_rosbags(path, samples)


def _with_rosbags(path: Path, samples: Samples) -> None:
    from rosbags.highlevel import AnyReader

    with AnyReader([path], default_typestore=ros2_types()) as reader:
        conns = [c for c in reader.connections if samples.wanted(c.msgtype)]
        for conn, log_ns, raw in reader.messages(connections=conns):
            if len(raw) > MAX_MESSAGE_BYTES:
                raise InputError(f"{path}: {conn.topic}: a message of {len(raw):,} bytes")
            samples.take(conn.topic, conn.msgtype, reader.deserialize(raw, conn.msgtype), log_ns)
