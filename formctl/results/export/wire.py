"""Binary records of many messages at once: a `Column` holds one message per row, assembled
from numpy arrays, so a whole variant's ticks are encoded with a few array operations instead
of a Python call per message.

A `Column` of T rows is bytes ``data`` (T, W) uint8 with ``mask`` (T, W) bool: row k's message
is ``data[k][mask[k]]``, so a field left out of one row (a proto3 zero, a robot whose pose is not
known) is a masked run of bytes, and `flatten` gives all the rows back to back. Two encodings
are built from it: protocol buffers (`double`, `varint`, `message`, `string`, the proto3 rules
prost follows: a scalar equal to 0 is left out, a set sub-message always written, fields in the
order given) and fixed-width little-endian fields (`fixed`) for MCAP record headers.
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
class Column:
    """T messages: bytes (T, W) uint8, present (T, W) bool (row k is data[k][mask[k]])."""

    data: Array
    mask: Array

    @property
    def rows(self) -> int:
        return int(self.data.shape[0])

    def lengths(self) -> Array:
        """(T,) int64 byte lengths of the rows."""
        return self.mask.sum(axis=1, dtype=np.int64)

    def where(self, present: Array) -> Column:
        """The rows where ``present`` (T,) bool, empty elsewhere."""
        return Column(self.data, self.mask & np.asarray(present, bool)[:, None])


def const(b: bytes, rows: int) -> Column:
    """The same bytes in every one of ``rows`` rows."""
    data = np.broadcast_to(np.frombuffer(b, np.uint8), (rows, len(b)))
    return Column(data, np.ones(data.shape, bool))


def cat(*cols: Column) -> Column:
    """The rows of each column one after the other (the fields of a message, in order)."""
    return Column(
        np.concatenate([c.data for c in cols], axis=1),
        np.concatenate([c.mask for c in cols], axis=1),
    )


def fixed(values: Any, dtype: str, rows: int) -> Column:
    """A fixed-width little-endian number per row (``dtype`` such as ``"<u8"``; a scalar is
    repeated)."""
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(values).astype(dtype), (rows,)))
    data = a.view(np.uint8).reshape(rows, a.dtype.itemsize)
    return Column(data, np.ones(data.shape, bool))


def blobs(items: list[bytes]) -> Column:
    """Bytes of any length, one per row."""
    lengths = np.fromiter((len(b) for b in items), np.int64, len(items))
    width = int(lengths.max()) if len(items) else 0
    mask = np.arange(width)[None, :] < lengths[:, None]
    data = np.zeros(mask.shape, np.uint8)
    data[mask] = np.frombuffer(b"".join(items), np.uint8)
    return Column(data, mask)


def _varint(values: Array) -> Column:
    v = np.asarray(values, np.uint64)
    shifts = np.arange(VARINT_BYTES, dtype=np.uint64) * np.uint64(7)
    groups = (v[:, None] >> shifts[None, :]) & np.uint64(0x7F)
    count = 1 + (v[:, None] >= (np.uint64(1) << shifts[None, 1:])).sum(axis=1)
    mask = np.arange(VARINT_BYTES)[None, :] < count[:, None]
    more = np.arange(VARINT_BYTES)[None, :] < (count - 1)[:, None]
    data = (groups | np.where(more, np.uint64(0x80), np.uint64(0))).astype(np.uint8)
    return Column(data, mask)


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
    body = _varint(v)
    return cat(const(key(field, 0), len(v)), body).where(v != 0)


def double(field: int, values: Any, rows: int) -> Column:
    """A double field, (T,) or a scalar, left out where ±0."""
    x = np.ascontiguousarray(np.broadcast_to(np.asarray(values, "<f8"), (rows,)))
    body = Column(x.view(np.uint8).reshape(rows, 8), np.ones((rows, 8), bool))
    return cat(const(key(field, 1), rows), body).where(x != 0)


def string(field: int, s: str, rows: int) -> Column:
    """A string field, the same in every row (left out when empty)."""
    b = s.encode()
    return const(key(field, 2) + varint_bytes(len(b)) + b, rows).where(np.full(rows, bool(b)))


def message(field: int, *fields: Column) -> Column:
    """A sub-message field holding ``fields`` in order (written even when empty)."""
    body = cat(*fields)
    return cat(const(key(field, 2), body.rows), _varint(body.lengths()), body)


def flatten(col: Column) -> tuple[bytes, Array]:
    """All rows back to back, and their (T,) byte lengths."""
    return col.data[col.mask].tobytes(), col.lengths()
