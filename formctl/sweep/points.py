"""``points.csv`` streamed from the ledger: a sweep of 10⁶ points writes its table without
holding its rows.

Every row a sweep simulated is in ``ledger.jsonl`` (one line per finished batch,
`formctl.sweep.run`); the rows of shared runs are copies of their owners' (`formctl.sweep.plan`).
`write_points` reads the ledger once more and merges its batches into the table's order —
point, seed, variant (`formctl.sweep.rows.VARIANT_ORDER`) — with the shared copies, formatting
`CHUNK_ROWS` rows at a time (as `formctl.results.table.csv_chunks` does). Only the batches the
merge has reached are in memory: a batch's first row is known from the plan (its first unit),
so a batch is read when the merge gets there. Batches of one shape group follow each other in
point order, so that is one batch per group at a time.

The columns and their types are those `formctl.sweep.rows.RowStore.columns` gives the same
rows — it keeps, for every column, the kinds of cells it has seen, even of the columns whose
values it does not keep — so the bytes are those of the table built in memory
(tests/sweep/test_points.py holds them equal).
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import json
import re
from collections.abc import Iterable, Iterator, Sequence, Set
from typing import Any

import numpy as np

from formctl.results.store import ResultFolder
from formctl.results.table import csv_header, csv_rows
from formctl.sweep.exec import Task
from formctl.sweep.rows import VARIANT_ORDER, RowStore, cell, column_of
from formctl.sweep.spec import SweepSpec

#: Rows formatted at a time: they are held as the ledger's dicts (≈ 2 kB each) until then.
CHUNK_ROWS = 4096

#: (point, seed, variant rank): the order of points.csv.
Key = tuple[int, int, int]

_RANK = {v: i for i, v in enumerate(VARIANT_ORDER)}
_BATCH = re.compile(rb'\{"batch": (\d+),')


def _key(point: Any, seed: Any, variant: str) -> Key:
    return (int(point), int(seed), _RANK.get(variant, len(_RANK)))


def _row_key(row: dict[str, Any]) -> Key:
    return _key(row["point"], row["seed"], row["variant"])


def ledger_offsets(folder: ResultFolder, ledger: str) -> dict[int, int]:
    """Byte offset of each batch's last complete line in the ledger (a batch recorded twice
    counts once, its last entry, as `formctl.sweep.run.read_ledger`), from the line's start
    alone (``{"batch": i, …``, as `ResultFolder.append_line` writes it)."""
    offsets: dict[int, int] = {}
    path = folder.path / ledger
    if not path.exists():
        return offsets
    at = 0
    with open(path, "rb") as f:
        for line in f:
            if not line.endswith(b"\n"):
                break
            m = _BATCH.match(line)
            if m is not None:
                offsets[int(m.group(1))] = at
            else:
                with contextlib.suppress(ValueError, KeyError, TypeError):
                    offsets[int(json.loads(line)["batch"])] = at
            at += len(line)
    return offsets


def _batch_rows(path: Any, offset: int) -> Iterator[dict[str, Any]]:
    with open(path, "rb") as f:
        f.seek(offset)
        rows = json.loads(f.readline())["rows"]
    rows.sort(key=_row_key)
    yield from rows


def merged_rows(
    folder: ResultFolder,
    ledger: str,
    spec: SweepSpec,
    tasks: Sequence[Task],
    units: Set[tuple[int, int]] | None,
) -> Iterator[dict[str, Any]]:
    """Every row of points.csv in its order: the ledger's rows and the shared runs' copies of
    their owners (for finished units only: ``units`` the (point, seed) pairs of the finished
    batches, None for all), without reading more than the batches the merge has reached."""
    offsets = ledger_offsets(folder, ledger)
    first = {t.index: min((p, s) for p, s, _ in t.units) for t in tasks if t.units}
    pending = sorted(
        ((first.get(i, (-1, -1)), i) for i in offsets), key=lambda item: item[0], reverse=True
    )
    shared = getattr(spec, "shared", {}) or {}
    wanted = set(shared.values())
    owners: dict[tuple[int, int, str], dict[str, Any]] = {}

    # The plan lists the shared runs in grid order; sorted only if that ever changes.
    listed: Iterable[tuple[int, int, str]] = shared
    if any(_key(*a) > _key(*b) for a, b in itertools.pairwise(shared)):
        listed = sorted(shared, key=lambda run: _key(*run))
    copies = (run for run in listed if units is None or run[:2] in units)
    heap: list[tuple[Key, int, dict[str, Any], Iterator[dict[str, Any]] | None]] = []
    seq = 0

    def push(rows: Iterator[dict[str, Any]]) -> None:
        nonlocal seq
        row = next(rows, None)
        if row is not None:
            heapq.heappush(heap, (_row_key(row), seq, row, rows))
            seq += 1

    def next_copy() -> None:
        nonlocal seq
        run = next(copies, None)
        if run is not None:
            heapq.heappush(heap, (_key(*run), seq, {"_shared": run}, None))
            seq += 1

    next_copy()
    path = folder.path / ledger
    while heap or pending:
        while pending and (not heap or (*pending[-1][0], -1) <= heap[0][0]):
            _, i = pending.pop()
            push(_batch_rows(path, offsets[i]))
        if not heap:
            continue
        _, _, row, rest = heapq.heappop(heap)
        if rest is None:  # a shared run: its owner's row, with its own point, seed and values
            p, s, name = row["_shared"]
            next_copy()
            owner = owners.get(shared[(p, s, name)])
            if owner is None:  # the owner's batch did not finish
                continue
            copy = dict(owner)
            copy.update({"point": p, "seed": s, "variant": name})
            copy.update(spec.assignment(p))
            yield copy
            continue
        push(rest)
        run = (int(row["point"]), int(row["seed"]), str(row["variant"]))
        if run in wanted:
            owners[run] = row
        yield row


def write_points(
    folder: ResultFolder,
    name: str,
    ledger: str,
    spec: SweepSpec,
    store: RowStore,
    tasks: Sequence[Task],
    units: Set[tuple[int, int]] | None,
) -> None:
    """points.csv of a (grid) sweep from its ledger, with the columns and cell types of
    ``store`` (which has seen every row, `RowStore.kinds`); written atomically."""
    lead = ["point", "seed", "variant", *spec.params]
    names = lead + [c for c in store.names() if c not in lead]
    kinds = {c: store.kinds(c) for c in dict.fromkeys(names)}
    params = set(spec.params)
    if not len(store):
        folder.write_csv(name, {c: np.empty(0, object) for c in lead})
        return

    def write(f: Any) -> None:
        f.write(csv_header(names))
        batch: list[dict[str, Any]] = []
        for row in merged_rows(folder, ledger, spec, tasks, units):
            batch.append(row)
            if len(batch) == CHUNK_ROWS:
                f.write(_slice(batch))
                batch = []
        if batch:
            f.write(_slice(batch))

    def _slice(rows: list[dict[str, Any]]) -> bytes:
        cols = {}
        for c in kinds:
            values = [r.get(c) for r in rows]
            if c in params:
                values = [cell(v) for v in values]
            cols[c] = column_of(values, kinds[c])
        arrays = [cols[c] for c in names]
        return csv_rows(arrays, arrays)

    folder.write_stream(name, write)
