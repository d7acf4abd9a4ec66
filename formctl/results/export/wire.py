"""Binary records of many messages at once: a `Column` holds one message per row, assembled
from numpy arrays, so a whole variant's ticks are encoded with a few array operations instead
of a Python call per message.

A `Column` of T rows is a sequence of parts, each bytes (T, W) uint8 with the bytes of a row
that are there ((T, W) bool, None: all) and the rows that have the part at all ((T,) bool,
None: all): row k's message is its parts' present bytes one after the other, so a field left
out of one row (a proto3 zero, a robot whose pose is not known) is a masked run of bytes.
`flatten` joins all rows back to back in one copy; lengths are kept per part, so nesting a
message in another copies nothing. Two encodings are built from it: protocol buffers
(`double`, `varint`, `message`, `string`, the proto3 rules prost follows: a scalar equal to 0 is
left out, a set sub-message always written, fields in the order given) and fixed-width
little-endian fields (`fixed`) for MCAP record headers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[Any]
#: the widest varint: 64 bits in 7-bit groups [bytes]
VARINT_BYTES = 10


@dataclass(frozen=True)
class Part:
    """Bytes (T, W) uint8; mask (T, W) bool or None (all there); rows (T,) bool or None (all)."""

    data: Array
    mask: Array | None
    rows: Array | None

    def full_mask(self) -> Array:
        """(T, W) bool: the bytes of each row that are written."""
        m = np.ones(self.data.shape, bool) if self.mask is None else self.mask
        return m if self.rows is None else m & self.rows[:, None]


@dataclass(frozen=True)
class Column:
    """T messages: parts written one after the other, lengths (T,) int64 [bytes]."""

    parts: tuple[Part, ...]
    lengths: Array

    @property
    def rows(self) -> int:
        return len(self.lengths)

    def where(self, present: Array) -> Column:
        """The rows where ``present`` (T,) bool, empty elsewhere."""
        p = np.asarray(present, bool)
        parts = tuple(Part(q.data, q.mask, p if q.rows is None else q.rows & p) for q in self.parts)
        return Column(parts, np.where(p, self.lengths, 0))


def _part(data: Array, mask: Array | None = None) -> Column:
    lengths = np.full(data.shape[0], data.shape[1], np.int64) if mask is None else mask.sum(1)
    return Column((Part(data, mask, None),), lengths)


def const(b: bytes, rows: int) -> Column:
    """The same bytes in every one of ``rows`` rows."""
    return _part(np.broadcast_to(np.frombuffer(b, np.uint8), (rows, len(b))))


def cat(*cols: Column) -> Column:
    """The rows of each column one after the other (the fields of a message, in order)."""
    lengths = np.zeros(cols[0].rows, np.int64) if cols else np.zeros(0, np.int64)
    for c in cols:
        lengths = lengths + c.lengths
    return Column(tuple(p for c in cols for p in c.parts), lengths)


def fixed(values: Any, dtype: str, rows: int) -> Column:
    """A fixed-width little-endian number per row (``dtype`` such as ``"<u8"``; a scalar is
    repeated)."""
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(values).astype(dtype), (rows,)))
    return _part(a.view(np.uint8).reshape(rows, a.dtype.itemsize))


def blobs(items: list[bytes]) -> Column:
    """Bytes of any length, one per row."""
    lengths = np.fromiter((len(b) for b in items), np.int64, len(items))
    width = int(lengths.max()) if len(items) else 0
    mask = np.arange(width)[None, :] < lengths[:, None]
    data = np.zeros(mask.shape, np.uint8)
    data[mask] = np.frombuffer(b"".join(items), np.uint8)
    return Column((Part(data, mask, None),), lengths)


def _varint(values: Array) -> Column:
    v = np.asarray(values, np.uint64)
    top = int(v.max()) if len(v) else 0
    width = max(1, (top.bit_length() + 6) // 7)
    shifts = np.arange(width, dtype=np.uint64) * np.uint64(7)
    groups = (v[:, None] >> shifts[None, :]) & np.uint64(0x7F)
    count = 1 + (v[:, None] >= (np.uint64(1) << shifts[None, 1:])).sum(axis=1)
    mask = np.arange(width)[None, :] < count[:, None]
    more = np.arange(width)[None, :] < (count - 1)[:, None]
    data = (groups | np.where(more, np.uint64(0x80), np.uint64(0))).astype(np.uint8)
    return Column((Part(data, mask, None),), count.astype(np.int64))


def varint_bytes(n: int) -> bytes:
    """One varint (n ≥ 0)."""
    out = bytearray()
    while True:
        out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out)


def key(field: int, wire: int) -> bytes:
    """A protobuf field key (field < 16: one byte)."""
    return bytes([field << 3 | wire])


def varint(field: int, values: Array) -> Column:
    """A varint field (int64/uint32 …, values ≥ 0) (T,), left out where 0."""
    v = np.asarray(values, np.int64)
    return cat(const(key(field, 0), len(v)), _varint(v)).where(v != 0)


def double(field: int, values: Any, rows: int) -> Column:
    """A double field, (T,) or a scalar, left out where ±0."""
    x = np.ascontiguousarray(np.broadcast_to(np.asarray(values, "<f8"), (rows,)))
    body = _part(x.view(np.uint8).reshape(rows, 8))
    return cat(const(key(field, 1), rows), body).where(x != 0)


def string(field: int, s: str, rows: int) -> Column:
    """A string field, the same in every row (left out when empty)."""
    b = s.encode()
    return const(key(field, 2) + varint_bytes(len(b)) + b, rows).where(np.full(rows, bool(b)))


def message(field: int, *fields: Column) -> Column:
    """A sub-message field holding ``fields`` in order (written even when empty)."""
    body = cat(*fields)
    return cat(const(key(field, 2), body.rows), _varint(body.lengths), body)


def flatten(col: Column) -> tuple[bytes, Array]:
    """All rows back to back, and their (T,) byte lengths."""
    if not col.parts:
        return b"", col.lengths
    data = np.concatenate([p.data for p in col.parts], axis=1)
    mask = np.concatenate([p.full_mask() for p in col.parts], axis=1)
    return data[mask].tobytes(), col.lengths
