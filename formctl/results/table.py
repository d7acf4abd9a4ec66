"""CSV of a table held as columns, without pandas, byte for byte as pandas writes it.

A `Columns` table maps a column name to a 1-D array or list, all of one length. `csv_text`
writes it exactly as ``pandas.DataFrame(columns).to_csv(index=False, float_format="%.9g")``
does (tests/results/test_table.py holds the two byte-identical on the run's own tables and on
edge cases), so that the files formctl wrote before this writer and after it are the same
bytes, and readers (the report, pandas, a spreadsheet) see one format:

* float cells: ``"%.9g" % value`` (9 significant digits: a float64 state to about 1e-9
  relative; ``-0`` for negative zero, ``inf``/``-inf``), NaN → empty cell;
* integer cells: the decimal integer; booleans ``True``/``False``; None → empty cell;
* text cells, and every cell of a mixed column: ``str`` of it, quoted only when it holds a
  comma, a quote or a line break (quotes doubled; a row of one empty cell is ``""``, as the
  csv module writes it);
* ``\\n`` line ends, a header row of the names.

Why: pandas' `to_csv` formats each float through a Python call, about 1.6 s for a column3 run's
7.5 MB time series, and importing pandas costs a few tenths of a second more; this writer
formats a whole column with one ``%`` over a tuple (about ten times faster) and needs numpy only.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

#: A table as columns: name → 1-D array (or list) of cells, all of one length.
Columns = Mapping[str, Any]

_SPECIAL = (",", '"', "\n", "\r")


def _text(cell: str) -> str:
    if any(ch in cell for ch in _SPECIAL):
        return '"' + cell.replace('"', '""') + '"'
    return cell


def _floats(values: np.ndarray) -> list[str]:
    """``%.9g`` of every value, NaN as an empty cell."""
    n = len(values)
    if n == 0:
        return []
    cells = (("%.9g\n" * n) % tuple(values.tolist()))[:-1].split("\n")
    nan = np.isnan(values)
    if nan.any():
        for i in np.flatnonzero(nan).tolist():
            cells[i] = ""
    return cells


def _objects(values: Sequence[Any]) -> list[str]:
    cells = []
    for v in values:
        if v is None or (isinstance(v, float | np.floating) and v != v):
            cells.append("")
        else:  # pandas writes the cells of a mixed (object) column with str()
            cells.append(_text(str(v)))
    return cells


def column_cells(values: Any) -> list[str]:
    """The CSV cells of one column (rules in the module docstring)."""
    arr = np.asarray(values)
    if arr.dtype.kind == "f":
        return _floats(arr.astype(np.float64, copy=False))
    if arr.dtype.kind in "iu":
        return [str(v) for v in arr.tolist()]
    if arr.dtype.kind == "b":
        return ["True" if v else "False" for v in arr.tolist()]
    return _objects(list(values))


def csv_text(columns: Columns) -> str:
    """The table as CSV text (header first), as pandas' ``to_csv`` with ``%.9g`` writes it,
    cell by cell in Python (the reference `csv_bytes` is tested against)."""
    names = list(columns)
    cells = [column_cells(columns[n]) for n in names]
    lengths = {len(c) for c in cells}
    if len(lengths) > 1:
        raise ValueError(f"columns of unequal length: {sorted(lengths)}")
    header = ",".join(_text(str(n)) for n in names)
    if len(names) == 1:  # the csv module quotes a row of one empty cell
        header = header or '""'
        rows = [c or '""' for c in cells[0]]
    else:
        rows = [",".join(r) for r in zip(*cells, strict=True)]
    return header + "\n" + "".join(r + "\n" for r in rows)


def csv_bytes(columns: Columns) -> bytes:
    """`csv_text` encoded as UTF-8, the rows written by compiled code
    (`formctl.results.cells.write_rows`): floats and integers formatted there, text columns
    (and booleans, mixed columns) as a small dictionary of their Python-formatted cells."""
    return b"".join(csv_chunks(columns, rows=None))


#: Rows `csv_chunks` formats at a time: its buffers hold about 2 kB a row (a sweep's ~30 columns
#: as text, digits and exponents), so a slice costs ~130 MB whatever the table's length.
CHUNK_ROWS = 65536


def csv_chunks(columns: Columns, rows: int | None = CHUNK_ROWS) -> Iterator[bytes]:
    """`csv_bytes` in pieces: the header with the first ``rows`` rows, then ``rows`` rows at a
    time (None: all at once). The pieces joined are `csv_bytes`'s bytes (every cell is formatted
    on its own), and the memory of formatting stays that of one piece: a 10⁶-row points.csv
    is written without its whole text ever being held."""
    names = list(columns)
    arrays = [np.asarray(columns[n]) for n in names]
    lengths = {len(a) for a in arrays}
    if len(lengths) > 1:
        raise ValueError(f"columns of unequal length: {sorted(lengths)}")
    n = lengths.pop() if lengths else 0
    if len(names) < 2 or n == 0:
        yield csv_text(columns).encode()
        return
    step = n if rows is None else max(rows, 1)
    raw = [columns[name] for name in names]  # text cells as given (a list stays a list)
    yield csv_header(names)
    for a in range(0, n, step):
        yield csv_rows([arr[a : a + step] for arr in arrays], [r[a : a + step] for r in raw])


def csv_header(names: Sequence[Any]) -> bytes:
    """The header row of a table with these column names."""
    return (",".join(_text(str(name)) for name in names) + "\n").encode()


def csv_rows(arrays: list[np.ndarray], raw: list[Any]) -> bytes:
    """The rows of equal-length columns (at least two), without the header: ``arrays`` the
    columns as numpy arrays, ``raw`` as they were given (what a text column's cells are made
    of)."""
    from formctl.results import cells as fast  # numba: only when a table is written

    n = len(arrays[0])
    kinds = np.zeros(len(arrays), np.int64)
    slots = np.zeros(len(arrays), np.int64)
    floats: list[np.ndarray] = []
    ints: list[np.ndarray] = []
    codes: list[np.ndarray] = []
    words: list[bytes] = []
    index: dict[str, int] = {}
    width = 0
    for c, arr in enumerate(arrays):
        if arr.dtype.kind == "f":
            kinds[c], slots[c] = 0, len(floats)
            floats.append(arr.astype(np.float64, copy=False))
            width += fast.FLOAT_WIDTH + 1
        elif arr.dtype.kind in "iu" and arr.dtype.itemsize <= 8 and arr.dtype != np.uint64:
            kinds[c], slots[c] = 1, len(ints)
            ints.append(arr.astype(np.int64, copy=False))
            width += fast.INT_WIDTH + 1
        else:
            kinds[c], slots[c] = 2, len(codes)
            code, width_c = _encode(raw[c], index, words)
            codes.append(code)
            width += width_c + 1
    F = np.array(floats) if floats else np.zeros((0, n))
    digits, exps = fast.float_digits(F, fast.pow10())
    extra: list[bytes] = []
    for k, i in zip(*np.nonzero(digits < 0), strict=True):
        digits[k, i] = -1 - len(extra)
        extra.append(("%.9g" % F[k, i]).encode())  # noqa: UP031  (pandas' own formatting)
    buf = np.empty(n * width + 16, np.uint8)
    end = fast.write_rows(
        kinds,
        slots,
        F,
        digits,
        exps,
        np.array(ints) if ints else np.zeros((0, n), np.int64),
        np.array(codes) if codes else np.zeros((0, n), np.int64),
        *_packed(words),
        *_packed(extra),
        buf,
    )
    return buf[:end].tobytes()


def compile_writer() -> None:
    """Compile (or load) the writer's kernels by writing a small table."""
    csv_bytes({"x": np.array([0.5, np.nan]), "i": np.array([1, 2]), "s": ["a", "b"]})


def _encode(values: Any, index: dict[str, int], words: list[bytes]) -> tuple[np.ndarray, int]:
    """Codes of a text (or bool, or mixed) column into ``words`` (cells' bytes, shared by the
    table's text columns through ``index``), and its widest cell [bytes]."""
    code = np.empty(len(values), np.int64)
    seen: dict[Any, int] = {}
    for i, v in enumerate(values.tolist() if hasattr(values, "tolist") else values):
        key = (type(v), v)  # True and 1 are equal keys, but not equal cells
        w = seen.get(key)
        if w is None:
            (cell,) = column_cells(np.array([v], dtype=object) if not isinstance(v, bool) else [v])
            w = index.get(cell)
            if w is None:
                w = index[cell] = len(words)
                words.append(cell.encode())
            seen[key] = w
        code[i] = w
    return code, max((len(words[w]) for w in set(seen.values())), default=0)


def _packed(cells: list[bytes]) -> tuple[np.ndarray, np.ndarray]:
    """Cells' bytes concatenated (uint8) and their start offsets (int64, one more than cells).
    The bytes are a writable array whatever the cells (a bytearray's buffer, not a bytes'
    read-only one): `write_rows` then has one type signature, the one `compile_writer` compiles,
    instead of a compile of its own for each mix of text cells and odd floats."""
    starts = np.zeros(len(cells) + 1, np.int64)
    starts[1:] = np.cumsum([len(c) for c in cells]) if cells else []
    data = np.frombuffer(bytearray(b"".join(cells)), np.uint8)
    return (data if len(data) else np.zeros(1, np.uint8)), starts
