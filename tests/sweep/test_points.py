"""formctl.sweep.points: points.csv streamed from the ledger is the table built in memory, byte
for byte, and the merge holds only the batches it has reached."""

from __future__ import annotations

import pytest

from formctl.results.store import ResultFolder
from formctl.results.table import csv_bytes
from formctl.sweep import points as sweep_points
from formctl.sweep.rows import RowStore, add_shared
from formctl.sweep.run import LEDGER, ledger_entries, run_sweep


def in_memory(folder, spec, units=None) -> bytes:
    """points.csv as the row store builds it from every row of the ledger (every column kept)."""
    store = RowStore()
    for entry in ledger_entries(ResultFolder(folder)):
        store.add(entry["batch"], entry["rows"], spec.params)
    add_shared(store, spec, units)
    return csv_bytes(store.columns(spec.params))


@pytest.mark.parametrize(
    ("tokens", "kw"),
    [
        (["mu=0.0005,0.01,0.05,0.2", "scale=0.5,1"], {"seeds": 2, "batch_size": 3}),  # shared
        (["mu=0.001,0.05", "controller.differentiator.kind=lowpass,difference"], {}),  # text
        (["seed=1,2,3"], {"batch_size": 2}),  # the seed column twice
        (["robots.0.axle=0.05,0.053", "mu=0.002,0.05"], {"baseline": False, "batch_size": 1}),
    ],
)
def test_points_from_the_ledger_are_the_in_memory_table(
    base, tmp_path, spec_of, monkeypatch, tokens, kw
):
    """Slices of 5 rows, so that every table here spans several slices and batches."""
    monkeypatch.setattr(sweep_points, "CHUNK_ROWS", 5)
    spec = spec_of(base, *tokens, **kw)
    folder = run_sweep(spec, tmp_path, plots=False).folder
    written = (folder / "points.csv").read_bytes()
    assert written == in_memory(folder, spec)
    assert written.count(b"\n") == 1 + sum(t.rows for t in spec.tasks) + len(spec.shared)


def test_the_ledger_in_any_order_gives_the_same_points(base, tmp_path, spec_of):
    """Worker threads finish batches out of order; a batch may be recorded twice (the last
    entry counts): the merge gives the same table."""
    spec = spec_of(base, "mu=0.0005,0.002,0.01,0.05,0.1,0.2", seeds=2, batch_size=2)
    folder = run_sweep(spec, tmp_path, plots=False).folder
    first = (folder / "points.csv").read_bytes()
    lines = (folder / LEDGER).read_bytes().splitlines(keepends=True)
    (folder / LEDGER).write_bytes(b"".join([*reversed(lines), lines[0]]))
    store = RowStore()
    for entry in ledger_entries(ResultFolder(folder)):
        store.add(entry["batch"], entry["rows"], spec.params)
    add_shared(store, spec, None)
    rewritten = tmp_path / "again"
    rewritten.mkdir()
    out = ResultFolder(rewritten)
    (rewritten / LEDGER).write_bytes((folder / LEDGER).read_bytes())
    sweep_points.write_points(out, "points.csv", LEDGER, spec, store, spec.tasks, None)
    assert (rewritten / "points.csv").read_bytes() == first


def test_the_merge_holds_only_the_batches_it_has_reached(base, tmp_path, spec_of, monkeypatch):
    """20 points in batches of 2: a 1-D grid is one shape group, so the merge reads one batch,
    and only reads the next when it reaches its first point."""
    spec = spec_of(base, "mu=logspace(-3,0,20)", batch_size=2, baseline=False)
    folder = run_sweep(spec, tmp_path, plots=False).folder
    open_now, most = [0], [0]
    read = sweep_points._batch_rows

    def counted(path, offset):
        open_now[0] += 1
        most[0] = max(most[0], open_now[0])
        yield from read(path, offset)
        open_now[0] -= 1

    monkeypatch.setattr(sweep_points, "_batch_rows", counted)
    rows = list(sweep_points.merged_rows(ResultFolder(folder), LEDGER, spec, spec.tasks, None))
    assert [r["point"] for r in rows] == list(range(20))
    assert len(spec.tasks) == 10 and most[0] == 1


def test_an_interrupted_sweep_writes_the_finished_units_only(base, tmp_path, spec_of):
    """The ledger of a sweep stopped after two batches: its points.csv holds those units and
    the shared copies of finished units whose owner finished."""
    spec = spec_of(base, "mu=0.0005,0.01,0.05,0.2", seeds=2, batch_size=3)
    folder = run_sweep(spec, tmp_path, plots=False).folder
    lines = (folder / LEDGER).read_bytes().splitlines(keepends=True)
    (folder / LEDGER).write_bytes(b"".join(lines[:2]))
    entries = list(ledger_entries(ResultFolder(folder)))
    units = {(p, s) for e in entries for p, s in e["units"]}
    store = RowStore()
    for entry in entries:
        store.add(entry["batch"], entry["rows"], spec.params)
    add_shared(store, spec, units)
    sweep_points.write_points(
        ResultFolder(folder), "partial.csv", LEDGER, spec, store, spec.tasks, units
    )
    assert (folder / "partial.csv").read_bytes() == in_memory(folder, spec, units)
    assert (folder / "partial.csv").read_bytes().count(b"\n") - 1 == len(store) < 16
