"""The result rows of a sweep held as typed columns: memory per row, not per dict.

A sweep's rows (one per point × seed × variant, `formctl.sweep.exec.run_task`) arrive batch by
batch as dicts. Kept as dicts until ``points.csv`` they cost about 5 kB each (a 10⁶-point sweep:
5 GB); `RowStore` turns each batch into one numpy array per column as it arrives (8 bytes a
number, one shared reference a text cell) and drops the dicts, so only the columns grow
(≈ 0.3 kB a row with the ~30 metrics of `LoopResult.summary`).

`RowStore.columns` gives ``points.csv``'s table — sorted by point, seed and variant, columns
``point, seed, variant``, the swept fields, then the metrics in first-appearance order — with
each column of the dtype pandas infers for the same rows as records (``pd.DataFrame(rows)``):

* integers only → int64; numbers with None or a missing cell → float64 (NaN);
* booleans only → bool; anything else (text, booleans with None, mixed kinds) → object;

so that `formctl.results.table.csv_bytes` writes the bytes pandas' ``to_csv`` wrote before
(tests/sweep/test_rows.py holds the two equal).
"""

from __future__ import annotations

from collections.abc import Hashable, Iterator, Mapping, Sequence, Set
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from formctl.sweep.spec import SweepSpec

VARIANT_ORDER = ("adaptive", "integral", "baseline")
#: The rows of every point's own law (every variant but the baseline): the primary variant of a
#: sweep over ``controller.law``.
PRIMARY = "law"
_LEAD = ("point", "seed", "variant")
#: the data of a column whose cells a `RowStore` does not keep
_NOT_KEPT = np.empty(0)

#: cell kinds: bool, int, float, none (None or a missing cell), other (text, lists, …)
_B, _I, _F, _N, _O = "b", "i", "f", "n", "o"


def _kind(v: Any) -> str:
    t = type(v)
    if t is float:
        return _F
    if t is bool:
        return _B
    if t is int:
        return _I if -(2**63) <= v < 2**63 else _O
    if v is None:
        return _N
    return _O


def cell(value: Any) -> Any:
    """A CSV cell for a swept value: scalars as they are, lists and mappings as JSON-ish text."""
    return value if isinstance(value, int | float | str | bool) or value is None else str(value)


def table_kind(kinds: Set[str]) -> str:
    """The type of a points.csv column whose cells are of these kinds, as pandas infers it:
    ``i`` int64 (integers only), ``f`` float64 (numbers, with None or missing cells as NaN),
    ``b`` bool, ``o`` object (text, booleans with None, mixed kinds: each cell as it is)."""
    if kinds <= {_I}:
        return "i"
    if kinds <= {_I, _F, _N} and kinds != {_N}:
        return "f"
    if kinds <= {_B}:
        return "b"
    return "o"


def column_of(values: Sequence[Any], kinds: Set[str]) -> np.ndarray:
    """Cells as a column of the `table_kind` of ``kinds`` (a slice of points.csv,
    `formctl.sweep.points`)."""
    kind = table_kind(kinds)
    if kind == "i":
        return np.array(values, np.int64)
    if kind == "f":
        return np.array([np.nan if v is None else v for v in values], np.float64)
    if kind == "b":
        return np.array(values, bool)
    out = np.empty(len(values), object)
    out[:] = list(values)
    return out


_KINDS: dict[frozenset[str], frozenset[str]] = {}


def _interned(kinds: Set[str]) -> frozenset[str]:
    """One shared set object per combination of kinds (a chunk's columns would each hold one)."""
    key = frozenset(kinds)
    return _KINDS.setdefault(key, key)


class _Column:
    """One column of one chunk: its cell kinds and its cells as compactly as they allow (in a
    float64 chunk holding ints too, ``ints`` marks them, for an object column's ``str``)."""

    __slots__ = ("kinds", "data", "ints")

    def __init__(self, data: np.ndarray, kinds: Set[str], ints: np.ndarray | None = None):
        self.data, self.kinds, self.ints = data, _interned(kinds), ints

    @classmethod
    def of(cls, values: Sequence[Any]) -> _Column:
        kinds = _interned({_kind(v) for v in values})
        ints = None
        data: Any
        if kinds <= {_I}:
            data = np.array(values, np.int64)
        elif kinds <= {_I, _F, _N}:
            data = np.array([np.nan if v is None else v for v in values], np.float64)
            if _I in kinds:
                ints = np.array([type(v) is int for v in values], bool)
        elif kinds <= {_B}:
            data = np.array(values, bool)
        else:
            data = np.empty(len(values), object)
            data[:] = list(values)
        return cls(data, kinds, ints)

    def cells(self) -> np.ndarray:
        """The cells as the Python values the rows held (None for a missing number)."""
        if self.data.dtype == object:
            return self.data
        out = np.empty(len(self.data), object)
        if self.data.dtype.kind == "f":
            out[:] = [None if v != v else v for v in self.data.tolist()]
            if self.ints is not None:
                for i in np.flatnonzero(self.ints).tolist():
                    out[i] = int(self.data[i])
        else:
            out[:] = self.data.tolist()
        return out


class Table(Mapping[str, np.ndarray]):
    """Columns in order, for `formctl.results.table.csv_bytes`; a name may repeat with the same
    cells (a sweep of ``seed`` has the seed column twice, as pandas wrote it)."""

    def __init__(self, pairs: list[tuple[str, np.ndarray]]):
        self._pairs = pairs
        self._by = dict(pairs)

    def __iter__(self) -> Iterator[str]:
        return (name for name, _ in self._pairs)

    def __len__(self) -> int:
        return len(self._pairs)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._by[name]


class RowStore:
    """Rows added batch by batch (`add`, a batch re-added replaces its earlier rows), read back
    as the columns of ``points.csv`` (`columns`) or a few columns of one variant (`frame`)."""

    def __init__(self, keep: Set[str] | None = None) -> None:
        self._chunks: dict[Hashable, tuple[int, dict[str, _Column]]] = {}
        #: the columns whose cells are kept (None: all); of the others only their kinds, which
        #: decide how points.csv writes them (`formctl.sweep.points`, which reads the cells
        #: back from the ledger)
        self.keep = None if keep is None else frozenset(keep)

    def names(self) -> list[str]:
        """Every column's name, kept or not, in order of first appearance."""
        return list(self._names)

    def kinds(self, name: str) -> Set[str]:
        """The kinds of the cells of column ``name`` over every row (`_N` where it is missing)."""
        return self._kinds(name)

    @property
    def _names(self) -> dict[str, None]:
        """Every column's name, in order of first appearance over the chunks."""
        names: dict[str, None] = {}
        for _, cols in self._chunks.values():
            names.update(dict.fromkeys(cols))
        return names

    def __len__(self) -> int:
        return sum(n for n, _ in self._chunks.values())

    def rows_of(self, key: Hashable) -> int:
        """How many rows the chunk ``key`` holds (0 if none)."""
        chunk = self._chunks.get(key)
        return 0 if chunk is None else chunk[0]

    def add(self, key: Hashable, rows: Sequence[dict[str, Any]], params: Sequence[str]) -> None:
        """Keep ``rows`` (dicts with the same or similar keys) as one chunk under ``key`` (the
        batch index); swept values (``params``) go through `cell`."""
        if not rows:
            self._chunks.pop(key, None)
            return
        names: dict[str, None] = {}
        for r in rows:
            names.update(dict.fromkeys(r))
        cols = {}
        for name in names:
            if name in params:
                values = [cell(r.get(name)) for r in rows]
            else:
                values = [r.get(name) for r in rows]
            if self.keep is not None and name not in self.keep and name not in _LEAD:
                col = _Column(_NOT_KEPT, {_kind(v) for v in values})
            else:
                col = _Column.of(values)
            if any(name not in r for r in rows):
                col.kinds = _interned(col.kinds | {_N})
            cols[name] = col
        self._chunks[key] = (len(rows), cols)

    def _kinds(self, name: str) -> Set[str]:
        kinds: set[str] = set()
        for _, cols in self._chunks.values():
            col = cols.get(name)
            kinds |= {_N} if col is None else col.kinds
        return kinds

    def _column(self, name: str) -> np.ndarray:
        """One column over every chunk, of the dtype pandas would give it (module docstring)."""
        parts: list[tuple[int, _Column | None]] = []
        kinds: set[str] = set()
        for n, cols in self._chunks.values():
            col = cols.get(name)
            if col is not None and col.data is _NOT_KEPT:
                raise ValueError(f"column {name!r}: its cells are not kept (RowStore.keep)")
            if col is None:
                kinds.add(_N)
                parts.append((n, None))
            else:
                kinds |= col.kinds
                parts.append((n, col))
        kind = table_kind(kinds)
        if not parts:  # no batch finished (a sweep stopped during its first)
            return np.empty(0, np.float64 if kind == "f" else object)
        if kind in "ib":
            return np.concatenate([c.data for _, c in parts if c is not None])
        if kind == "f":
            return np.concatenate(
                [np.full(n, np.nan) if c is None else c.data.astype(np.float64) for n, c in parts]
            )
        out = []
        for n, c in parts:
            if c is None:
                out.append(np.full(n, None, object))
            else:
                out.append(c.cells())
        return np.concatenate(out) if out else np.empty(0, object)

    def _order(self, point: np.ndarray, seed: np.ndarray, variant: np.ndarray) -> np.ndarray:
        rank = {v: i for i, v in enumerate(VARIANT_ORDER)}
        v = np.array([rank.get(x, len(rank)) for x in variant.tolist()], np.int64)
        return np.lexsort((v, seed.astype(np.int64), point.astype(np.int64)))

    def columns(self, params: Sequence[str]) -> Table:
        """``points.csv`` as columns: sorted by (point, seed, variant order), lead columns first
        (every column kept; a sweep writes its points.csv from the ledger instead,
        `formctl.sweep.points`, and tests hold the two equal)."""
        lead = ["point", "seed", "variant", *params]
        if not self._chunks:
            return Table([(name, np.empty(0, object)) for name in lead])
        names = lead + [c for c in self._names if c not in lead]
        point, seed, variant = (self._column(c) for c in ("point", "seed", "variant"))
        order = self._order(point, seed, variant)
        out: dict[str, np.ndarray] = {}
        for name in dict.fromkeys(names):
            col = {"point": point, "seed": seed, "variant": variant}.get(name)
            out[name] = (self._column(name) if col is None else col)[order]
        return Table([(name, out[name]) for name in names])

    def frame(self, variant: str, names: Sequence[str]) -> pd.DataFrame:
        """The rows of ``variant`` sorted as in ``points.csv``, with the columns ``names`` that
        exist (``point`` first) — what the per-point aggregates read."""
        import pandas as pd

        return pd.DataFrame(self.arrays(variant, names))

    def arrays(self, variant: str, names: Sequence[str]) -> dict[str, np.ndarray]:
        """`frame`'s columns as numpy arrays (of the dtypes pandas would give them)."""
        point, seed, var = (self._column(c) for c in ("point", "seed", "variant"))
        order = self._order(point, seed, var)
        mine = order[(var[order] != "baseline") if variant == PRIMARY else (var[order] == variant)]
        cols = {"point": point[mine], "variant": var[mine]}
        present = self._names
        for name in names:
            if name in present and name not in cols:
                cols[name] = self._column(name)[mine]
        return cols

    def variants(self) -> set[str]:
        return {v for _, cols in self._chunks.values() for v in cols["variant"].data.tolist()}


def add_shared(store: RowStore, spec: SweepSpec, units: set[tuple[int, int]] | None) -> None:
    """Rows of the shared runs (`formctl.sweep.plan`) of finished units (``units``: the (point,
    seed) pairs of the finished batches, None for all) whose owner has a row: copies of the
    owner's row with their own point, seed, variant and swept values."""
    shared = getattr(spec, "shared", {}) or {}
    if not shared:
        return
    point, seed, variant = (store._column(c) for c in ("point", "seed", "variant"))
    index = {
        (p, s, v): k
        for k, (p, s, v) in enumerate(
            zip(point.tolist(), seed.tolist(), variant.tolist(), strict=True)
        )
    }
    copies: list[tuple[int, int, str, int]] = []
    for (p, s, name), owner in shared.items():
        k = index.get(owner)
        if k is None or (units is not None and (p, s) not in units):
            continue
        copies.append((p, s, name, k))
    if not copies:
        return
    take = np.array([k for *_, k in copies], np.int64)
    cols: dict[str, _Column] = {
        "point": _Column(np.array([c[0] for c in copies], np.int64), {_I}),
        "seed": _Column(np.array([c[1] for c in copies], np.int64), {_I}),
        "variant": _Column.of([c[2] for c in copies]),
    }
    for param in spec.params:  # a point's values, without a dict per copy
        cols[param] = _Column.of([cell(spec.assignment(c[0])[param]) for c in copies])
    for name in store._names:
        if name not in cols:
            kinds = store._kinds(name)
            if store.keep is not None and name not in store.keep:
                cols[name] = _Column(_NOT_KEPT, kinds)  # its cells are the owner's, in the ledger
                continue
            data = store._column(name)[take]
            ints = None
            if data.dtype.kind == "f" and _I in kinds:
                ints = np.zeros(len(data), bool)  # ints of a float64 column print as floats
            cols[name] = _Column(data, kinds, ints)
    store._chunks[("shared",)] = (len(copies), cols)
