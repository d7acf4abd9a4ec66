"""formctl.sweep.rows: a sweep's rows as typed columns write the bytes pandas wrote from dicts,
and hold a row in a fraction of the memory of a dict."""

from __future__ import annotations

import io
import tracemalloc

import numpy as np

from formctl.results.table import csv_bytes
from formctl.sweep.analysis import points_frame
from formctl.sweep.rows import RowStore


def _pandas_bytes(rows, spec) -> bytes:
    buf = io.StringIO()
    points_frame(rows, spec).to_csv(buf, index=False, float_format="%.9g")
    return buf.getvalue().encode()


def _store_bytes(batches, spec) -> bytes:
    store = RowStore()
    for k, rows in enumerate(batches):
        store.add(k, rows, spec.params)
    return csv_bytes(store.columns(spec.params))


class _Spec:
    def __init__(self, params):
        self.params = params


def _row(point, seed, variant, **cells):
    return {"point": point, "seed": seed, "variant": variant, **cells}


BATCHES = [
    # ints that become floats next to None, bools next to None (object), a missing cell,
    # mixed ints and floats, text and list values, a negative zero and an infinity-free float
    [
        _row(1, 0, "baseline", x=0.5, steady=10, ok=True, tag="a,b"),
        _row(1, 0, "adaptive", x=0.25, steady=None, ok=None, tag="plain"),
    ],
    [
        _row(0, 0, "adaptive", x=3, steady=12, ok=False, extra=-0.0),
        _row(0, 0, "other", x=[1, 1, 2], steady=2**40, ok=True, tag='q"x'),
        _row(0, 1, "adaptive", x=1e-320, steady=7, ok=True, tag=None),
    ],
]


def test_columns_write_the_bytes_pandas_wrote_from_the_dicts():
    spec = _Spec(["x"])
    rows = [r for b in BATCHES for r in b]
    assert _store_bytes(BATCHES, spec) == _pandas_bytes(rows, spec)


def test_a_batch_added_again_replaces_its_rows_and_empty_is_the_header():
    spec = _Spec(["x"])
    store = RowStore()
    store.add(0, BATCHES[0], ["x"])
    store.add(0, BATCHES[1], ["x"])
    assert len(store) == 3 and store.rows_of(0) == 3 and store.rows_of(1) == 0
    assert csv_bytes(store.columns(["x"])) == _pandas_bytes(BATCHES[1], spec)
    assert csv_bytes(RowStore().columns(["x"])) == _pandas_bytes([], spec)


def _metrics_row(p: int) -> dict:
    """A row as `run_task` makes it: ids, the swept value, 30 float metrics, flags, a count."""
    row = {"point": p, "seed": 0, "variant": "adaptive", "controller.mu": 1e-4 * (1 + p)}
    row.update({f"metric_{k}": float(p) / (k + 1) for k in range(30)})
    row.update({"pass": p % 2 == 0, "diverged": False, "steady_ticks": 100 + p})
    return row


def _held_by_adding(store: RowStore, n: int, batch: int = 128) -> int:
    """Bytes ``store`` holds after n rows added in batches, as a sweep adds them (tracemalloc)."""
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for k, start in enumerate(range(0, n, batch)):
            store.add(k, [_metrics_row(p) for p in range(start, min(start + batch, n))], ["mu"])
        return tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()


#: Bound on the memory one kept row costs [bytes]: 35 cells of at most 8 bytes (numbers, and
#: a shared reference per text cell) is 280 B; each batch's 35 column objects and array headers
#: (≈ 170 B each) add ≈ 50 B a row at 128-row batches; measured 357 B. A row kept as a dict (the
#: layout before `RowStore`: a 35-key dict, ≈ 1.3 kB, and 30 float objects of 24 B) costs
#: > 2 kB, so this fails if rows are held as dicts again.
ROW_BOUND = 500


def test_kept_rows_cost_a_few_hundred_bytes_each_not_a_dict():
    """2000 rows in batches of 128, as a sweep adds them: the memory held afterwards per row."""
    n = 2000
    store = RowStore()
    held = _held_by_adding(store, n)
    assert len(store) == n
    assert held / n < ROW_BOUND, held / n
    cols = store.columns(["controller.mu"])
    assert np.array_equal(cols["point"], np.arange(n)) and cols["steady_ticks"].dtype == np.int64


#: Bound on a row of a sweep's store, which keeps the summary's columns only (`kept_columns`:
#: here 6 of 36) [bytes]: 6 cells of 8 bytes, their 6 arrays' headers (≈ 110 B each) and the
#: 30 other columns' kinds (≈ 60 B each) per 128-row batch add ≈ 20 B; measured ≈ 80 B.
KEPT_ROW_BOUND = 150


def test_a_sweeps_store_keeps_the_summarys_columns_and_every_columns_kinds():
    n = 2000
    keep = {"point", "seed", "variant", "controller.mu", "pass", "diverged"}
    store = RowStore(keep)
    held = _held_by_adding(store, n)
    assert held / n < KEPT_ROW_BOUND, held / n
    assert store.names()[-1] == "steady_ticks" and store.kinds("steady_ticks") == {"i"}
    assert store.kinds("metric_3") == {"f"} and store.kinds("pass") == {"b"}
    assert store.arrays("adaptive", ["pass"])["pass"].sum() == n // 2
    try:
        store.arrays("adaptive", ["metric_3"])
    except ValueError as exc:
        assert "not kept" in str(exc)
    else:
        raise AssertionError("a column that is not kept was read")
