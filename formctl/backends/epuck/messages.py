"""Tracker pose messages: the JSON a tracker sends, parsed without ever raising anything but
`MessageError`, whatever the bytes.

``{"t": 1718000000.123, "id": 3, "x": 0.412, "y": -0.075, "theta": 1.571}`` or the batch form
``{"t": …, "robots": [{"id": …, "x": …, "y": …, "theta": …}, …]}``; metres, radians, ``t`` in
seconds (Unix time for a live tracker). An optional ``"src"`` names what measured the poses:
``"camera"`` (`formctl track`), ``"emulator"`` (`formctl emulate --tracker`, the emulated
robots' true poses); `parse_tagged` returns it when it is one of `SOURCES`. A signed message
(`formctl.backends.epuck.auth`) also carries ``"seq"``, an integer; `parse_pose` returns both.

Bounds: a message longer than `MAX_MESSAGE` bytes is refused before parsing, which bounds the
memory and time one message can take (nesting depth included: at most MAX_MESSAGE / 2 levels,
which the JSON parser turns into a RecursionError at worst); a message or robot entry with more
than `MAX_KEYS` keys, or a batch of more than `MAX_ENTRIES` entries, is malformed. An entry
whose id the receiver does not know is counted and skipped before its numbers are read.
"""

from __future__ import annotations

import json
import math
from collections.abc import Container
from typing import Any, NamedTuple

from formctl.backends.epuck.auth import split_signed

MAX_MESSAGE = 16384
"""Largest accepted datagram or line [bytes]; longer ones are counted as oversized."""


MAX_KEYS = 32
"""Most keys a message or robot entry may hold (more: malformed)."""
MAX_ENTRIES = 512
"""Most robot entries a batch message may hold (more: malformed)."""
MAX_SEQ = 2**63 - 1
"""Largest ``seq`` a signed message may carry."""


class MessageError(ValueError):
    """A pose message that cannot be used; the only exception `parse_message` raises."""


def _number(obj: dict[str, Any], key: str) -> float:
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MessageError(f"{key} is not a finite number")
    return float(value)


Record = tuple[int, float | None, float, float, float]

SOURCES = ("camera", "emulator")
"""The ``src`` tags a message may carry that formctl tells apart (any other is ignored)."""


class Message(NamedTuple):
    """A parsed message: records of the known ids, ``src`` (any string, None when absent),
    ``seq`` (None when absent) and the number of entries skipped for an unknown id."""

    records: list[Record]
    src: str | None
    seq: int | None
    unknown: int


def parse_message(data: bytes) -> list[Record]:
    """One message → [(id, t or None, x, y, theta)]; `MessageError` (a ValueError) when
    malformed, whatever the bytes (not JSON, not UTF-8, nested too deep, numbers too large).

    Single form ``{"t", "id", "x", "y", "theta"}`` or batch ``{"t", "robots": [{…}, …]}`` (an
    entry's own ``t`` overrides the batch's). ``t`` is optional; ids are integers.
    """
    return parse_pose(data).records


def parse_tagged(data: bytes) -> tuple[list[Record], str | None]:
    """`parse_message` and the message's ``src`` when it is one of `SOURCES` (else None)."""
    m = parse_pose(data)
    return m.records, m.src if m.src in SOURCES else None


def parse_pose(data: bytes, known: Container[int] | None = None) -> Message:
    """The `Message` in ``data`` (in the signed form, its payload: the MAC is not checked
    here); entries whose id is not in ``known`` (None: any id) are counted, not read.
    `MessageError` when malformed, whatever the bytes."""
    signed = split_signed(data)
    if signed is not None:
        data = signed[1]
    try:
        return _parse(data, known)
    except MessageError:
        raise
    except (ValueError, KeyError, TypeError, RecursionError, OverflowError) as exc:
        raise MessageError(f"{type(exc).__name__}: {exc}"[:200]) from None


def _parse(data: bytes, known: Container[int] | None) -> Message:
    obj = json.loads(data)
    if not isinstance(obj, dict) or len(obj) > MAX_KEYS:
        raise MessageError(f"not a JSON object of at most {MAX_KEYS} keys")
    t_batch = _number(obj, "t") if "t" in obj else None
    entries = obj.get("robots", [obj])
    if not isinstance(entries, list) or not entries:
        raise MessageError("robots must be a non-empty list")
    if len(entries) > MAX_ENTRIES:
        raise MessageError(f"more than {MAX_ENTRIES} robot entries")
    out = []
    unknown = 0
    for e in entries:
        if not isinstance(e, dict) or len(e) > MAX_KEYS:
            raise MessageError(f"a robot entry is not an object of at most {MAX_KEYS} keys")
        rid = e["id"]
        if isinstance(rid, bool) or not isinstance(rid, int):
            raise MessageError("id is not an integer")
        if known is not None and rid not in known:
            unknown += 1
            continue
        t = _number(e, "t") if "t" in e else t_batch
        out.append((rid, t, _number(e, "x"), _number(e, "y"), _number(e, "theta")))
    src = obj.get("src")
    if src is not None and not isinstance(src, str):
        raise MessageError("src is not a string")
    seq = obj.get("seq")
    if seq is not None and (
        isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ
    ):
        raise MessageError(f"seq is not an integer in [0, {MAX_SEQ}]")
    return Message(out, src, seq, unknown)
