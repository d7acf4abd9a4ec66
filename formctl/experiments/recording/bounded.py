"""Bounded reading and decompression, shared by the MCAP and ROS 1 bag readers.

`BoundedFile` refuses a read longer than what is left of the file (CPython allocates the
requested size first: ``f.read(2**40)`` on a 49 KB file is a MemoryError); `inflate`
decompresses one chunk to at most its declared size, checked against `MAX_CHUNK_BYTES` first,
and charges it to a `Budget` of the whole recording (`limits.decompressed_budget`).
"""

from __future__ import annotations

import bz2
import os
from typing import BinaryIO

from formctl.errors import InputError
from formctl.experiments.recording.limits import MAX_CHUNK_BYTES, decompressed_budget


class BoundedFile:
    """A binary file whose ``read(n)`` never asks for more than the bytes left in it. It keeps
    its own position (the file is read through it alone, from where it stood when given):
    mcap's stream reader reads a record field by field, half a million reads for a minute of
    poses, and asking the file each time took a fifth of the reading."""

    def __init__(self, f: BinaryIO, where: str):
        self.f = f
        self.where = where
        self.size = os.fstat(f.fileno()).st_size
        self.pos = f.tell()

    def read(self, n: int = -1) -> bytes:
        left = self.size - self.pos
        if n is None or n < 0:
            n = left
        if n > left:
            raise InputError(
                f"{self.where}: at byte {self.pos}: a record declares {n:,} bytes, "
                f"the file has {left:,} left (truncated or damaged)"
            )
        data = self.f.read(n)
        self.pos += len(data)
        return data

    def tell(self) -> int:
        return self.pos

    def seek(self, pos: int, whence: int = 0) -> int:
        self.pos = self.f.seek(pos, whence)
        return self.pos


class Budget:
    """The bytes a recording may still decompress to."""

    def __init__(self, where: str, compressed_bytes: int):
        self.where = where
        self.total = self.left = decompressed_budget(compressed_bytes)

    def take(self, n: int) -> None:
        if n > self.left:
            raise InputError(
                f"{self.where}: decompresses to more than {self.total:,} bytes "
                f"(the readers' limit for a file of this size; a compression bomb?)"
            )
        self.left -= n


def inflate(data: bytes, compression: str, size: int, budget: Budget, what: str) -> bytes:
    """``data`` decompressed (``compression``: "", "none", "zstd", "lz4", "bz2"), which must be
    exactly ``size`` bytes, at most `MAX_CHUNK_BYTES`; never more than size + 1 bytes are
    produced."""
    where = f"{budget.where}: {what}"
    if size < 0 or size > MAX_CHUNK_BYTES:
        raise InputError(
            f"{where}: declares {size:,} uncompressed bytes, more than the limit "
            f"{MAX_CHUNK_BYTES:,}"
        )
    budget.take(size)
    if compression in ("", "none"):
        out = data
    elif compression == "zstd":
        import zstandard

        with zstandard.ZstdDecompressor().stream_reader(data) as r:
            parts, got = [], 0
            while got <= size:
                part = r.read(size + 1 - got)
                if not part:
                    break
                parts.append(part)
                got += len(part)
            out = b"".join(parts)
    elif compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=size + 1)
    elif compression == "bz2":
        out = bz2.BZ2Decompressor().decompress(data, max_length=size + 1)
    else:
        raise InputError(f"{where}: compression {compression!r} is not read (zstd, lz4, bz2)")
    if len(out) != size:
        more = "more" if len(out) > size else f"{len(out):,}"
        raise InputError(f"{where}: declares {size:,} bytes but decompresses to {more} bytes")
    return out
