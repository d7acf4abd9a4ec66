"""Poses of a table: a ``.csv`` with columns ``t, robot, x, y`` (``psi``, ``variant``
optional; formctl's own ``timeseries.csv`` is one) or a ``.jsonl`` file of one object
``{"t", "robot", "x", "y", "psi"?, "variant"?}`` per line.

Within the bounds of `limits`: the file at most `MAX_TABLE_BYTES`, each line at most
`MAX_LINE_BYTES` (checked while reading, before a line is parsed), a JSON object at most
`MAX_KEYS` keys, and only the named columns are kept. An empty x or y (``null``, a blank cell,
NaN) is a pose that is missing, as a motion-capture export writes an occluded marker; an empty
``t`` or ``robot`` is an `InputError` naming the line.

Where the commands are read (`formctl identify`), the optional ``v`` [m/s] and ``omega``
[rad/s] of a row are the command sent to its robot at ``t`` (formctl's ``timeseries.csv`` has
them too): a row carries a pose, a command, or both; with both blank (or both absent, JSON
lines) it carries none, and one without the other or a value that is not a number is an
`InputError` naming the line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from formctl.errors import InputError
from formctl.experiments.recording.limits import (
    MAX_KEYS,
    MAX_LINE_BYTES,
    MAX_POSES,
    MAX_TABLE_BYTES,
)
from formctl.experiments.recording.samples import Samples

NEEDED = ("t", "robot", "x", "y")
COLUMNS = (*NEEDED, "psi", "variant")
#: The command of a row, where the commands are read.
COMMAND_COLUMNS = ("v", "omega")
#: Rows, and bytes of rows, of a CSV parsed at a time: its parse costs a few tens of MB
#: whatever the file's size and its lines' length.
CSV_ROWS = 100_000
CSV_CHUNK_BYTES = 2**20
#: Bytes of a table scanned at a time for its rows and lines.
SCAN_BYTES = 2**20


def _lines(path: Path) -> Iterator[tuple[int, bytes]]:
    """(line number, bytes) of each line, none longer than `MAX_LINE_BYTES`."""
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise InputError(f"{path}: {size:,} bytes, more than the limit {MAX_TABLE_BYTES:,}")
    with open(path, "rb") as f:
        for k, line in enumerate(iter(lambda: f.readline(MAX_LINE_BYTES + 1), b""), 1):
            if len(line) > MAX_LINE_BYTES:
                raise InputError(f"{path}: line {k}: longer than {MAX_LINE_BYTES:,} bytes")
            yield k, line


def _pick(names: list[str], variant: str | None, path: Path) -> str:
    pick = variant or names[0]
    if pick not in names:
        raise InputError(f"{path}: no variant {pick!r} (has {', '.join(names[:8])})")
    return pick


def _count(path: Path, header: int) -> tuple[int, int]:
    """(rows, longest line [bytes]) of a table: its lines after ``header`` lines, every line
    within `MAX_LINE_BYTES`, at most `MAX_POSES` rows; scanned in blocks of 1 MiB."""
    size = path.stat().st_size
    if size > MAX_TABLE_BYTES:
        raise InputError(f"{path}: {size:,} bytes, more than the limit {MAX_TABLE_BYTES:,}")
    lines = longest = 0
    start = 0  # the file offset where the current line began
    with open(path, "rb") as f:
        for block_at in range(0, size, SCAN_BYTES):
            block = f.read(SCAN_BYTES)
            ends = np.flatnonzero(np.frombuffer(block, np.uint8) == 10) + block_at
            lengths = np.diff(ends, prepend=start - 1)  # each with its newline, as readline
            if len(ends) and lengths.max() > MAX_LINE_BYTES:
                line = lines + 1 + int(np.argmax(lengths > MAX_LINE_BYTES))
                raise InputError(f"{path}: line {line}: longer than {MAX_LINE_BYTES:,} bytes")
            if len(ends):
                longest = max(longest, int(lengths.max()))
                lines += len(ends)
                start = int(ends[-1]) + 1
            if block_at + len(block) - start > MAX_LINE_BYTES:
                raise InputError(f"{path}: line {lines + 1}: longer than {MAX_LINE_BYTES:,} bytes")
            if lines > MAX_POSES + header:
                raise InputError(f"{path}: more than {MAX_POSES:,} rows (the limit of poses)")
    lines += size > start  # a last line without its newline
    return max(lines - header, 0), max(longest, size - start, 1)


def from_csv(path: Path, samples: Samples, variant: str | None) -> None:
    """The poses of a CSV table into ``samples``, read at most `CSV_CHUNK_BYTES` at a time."""
    _, longest = _count(path, 1)  # every line within bounds before pandas reads one
    import pandas as pd

    rows = max(1, min(CSV_ROWS, CSV_CHUNK_BYTES // longest))
    try:
        chunks = pd.read_csv(
            path, dtype={"robot": str, "variant": str}, skip_blank_lines=False, index_col=False,
            chunksize=rows,
        )  # fmt: skip
        pick: str | None = variant
        seen: list[str] = []
        for df in _strict(chunks, path):
            missing = [c for c in NEEDED if c not in df.columns]
            if missing:
                raise InputError(
                    f"{path}: missing column(s) {', '.join(missing)} (need t, robot, x, y)"
                )
            pick = _csv_chunk(df, path, samples, pick, seen)
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: empty (need a header t, robot, x, y)") from None
    if variant is not None and seen and variant not in seen:
        _pick(seen, variant, path)
    samples.variant = pick if seen else None


def _strict(chunks: Any, path: Path) -> Iterator[Any]:
    """The chunks of a `pandas.read_csv` reader; a row with more fields than the header, which
    pandas would cut with a warning, is an error."""
    import warnings

    import pandas as pd

    with warnings.catch_warnings():
        warnings.simplefilter("error", pd.errors.ParserWarning)
        try:
            yield from chunks
        except pd.errors.ParserWarning:
            raise InputError(f"{path}: a row has more fields than the header") from None


def _csv_chunk(df: Any, path: Path, samples: Samples, pick: str | None, seen: list[str]) -> Any:
    """The poses of rows of a CSV (a DataFrame whose index is the row number from 0) into
    ``samples``; returns the variant read (the first seen unless ``pick`` names one)."""
    import pandas as pd

    names = COLUMNS + (COMMAND_COLUMNS if samples.commands is not None else ())
    df = df[[c for c in names if c in df.columns]]
    df = df.assign(line=df.index.to_numpy() + 2)
    df = df.dropna(how="all", subset=[c for c in names if c in df.columns])
    if "variant" in df.columns:
        for name in dict.fromkeys(df["variant"].dropna()):
            if name not in seen and len(seen) < 100:
                seen.append(str(name))
        pick = pick or (seen[0] if seen else None)
        df = df[df["variant"] == pick]
    if df["robot"].isna().any():
        line = int(df["line"][df["robot"].isna()].iloc[0])
        raise InputError(f"{path}: line {line}: robot is empty")
    t = pd.to_numeric(df["t"], errors="coerce").to_numpy(float)
    xs = [pd.to_numeric(df[c], errors="coerce").to_numpy(float) for c in ("x", "y")]
    psi = (
        pd.to_numeric(df["psi"], errors="coerce").to_numpy(float)
        if "psi" in df.columns
        else np.zeros(len(df))
    )
    robot = df["robot"].str.strip().to_numpy(object)
    lines = df["line"].to_numpy()
    for r in dict.fromkeys(robot):
        sel = robot == r
        samples.extend(str(r), t[sel], xs[0][sel], xs[1][sel], psi[sel], lines[sel])
    if samples.commands is not None:
        _csv_commands(df, path, samples, robot, t)
    return pick


def _csv_commands(df: Any, path: Path, samples: Samples, robot: Any, t: Any) -> None:
    """The commands (``v``, ``omega``) of rows of a CSV into ``samples.commands``."""
    import pandas as pd

    have = [c for c in COMMAND_COLUMNS if c in df.columns]
    if len(have) == 1:
        other = "omega" if have[0] == "v" else "v"
        raise InputError(f"{path}: a column {have[0]} but none {other} (a command is both)")
    if not have or samples.commands is None:
        return
    lines = df["line"].to_numpy()
    given = [df[c].notna().to_numpy() for c in COMMAND_COLUMNS]
    u = [pd.to_numeric(df[c], errors="coerce").to_numpy(float) for c in COMMAND_COLUMNS]
    bad = (given[0] != given[1]) | (given[0] & ~(np.isfinite(u[0]) & np.isfinite(u[1])))
    if bad.any():
        line = int(lines[int(np.argmax(bad))])
        raise InputError(f"{path}: line {line}: v, omega: a command is two numbers, or both blank")
    for r in dict.fromkeys(robot[given[0]]):
        sel = given[0] & (robot == r)
        samples.commands.extend(str(r), t[sel], u[0][sel], u[1][sel], lines[sel])


def _number(obj: dict[str, Any], key: str, k: int, path: Path, absent: float | None) -> float:
    """A number of line k: null → NaN; ``absent`` when the key is missing (None: required)."""
    if key not in obj:
        if absent is None:
            raise InputError(f"{path}: line {k}: no {key!r}")
        return absent
    v = obj[key]
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InputError(f"{path}: line {k}: {key}: expected a number or null, got {v!r:.40}")
    return float(v)


def from_jsonl(path: Path, samples: Samples, variant: str | None) -> None:
    """The poses of a JSON lines file into ``samples``."""
    _count(path, 0)
    pick: str | None = variant
    seen: list[str] = []
    for k, line in _lines(path):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except RecursionError:
            raise InputError(f"{path}: line {k}: nested too deep") from None
        except ValueError as exc:
            raise InputError(f"{path}: line {k}: not JSON: {exc}") from None
        if not isinstance(obj, dict):
            raise InputError(f"{path}: line {k}: expected a JSON object")
        if len(obj) > MAX_KEYS:
            raise InputError(f"{path}: line {k}: more than {MAX_KEYS} keys")
        if "variant" in obj:
            name = str(obj["variant"])
            if name not in seen and len(seen) < 100:
                seen.append(name)
            pick = pick or name
            if name != pick:
                continue
        robot = obj.get("robot")
        if isinstance(robot, bool) or not isinstance(robot, int | str) or robot == "":
            got = f"{robot!r:.40}"
            raise InputError(f"{path}: line {k}: robot: expected an integer or a name, got {got}")
        t = _number(obj, "t", k, path, None)  # NaN (null) is refused by `Samples.add`
        x, y = (_number(obj, c, k, path, None) for c in ("x", "y"))
        psi = _number(obj, "psi", k, path, 0.0)
        samples.add(str(robot), t, x, y, psi, f"line {k}")
        if samples.commands is not None and ("v" in obj or "omega" in obj):
            v, omega = (_number(obj, c, k, path, None) for c in COMMAND_COLUMNS)
            samples.commands.add(str(robot), t, v, omega, f"line {k}")
    if variant is not None and seen and variant not in seen:
        _pick(seen, variant, path)
    samples.variant = pick if seen else None
