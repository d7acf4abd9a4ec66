"""The CSV writer without pandas writes the bytes pandas writes (``to_csv(index=False,
float_format="%.9g")``): on a run's own time series and on the values where ``%.9g`` is hard
(ties at the ninth digit, powers of ten, subnormals, ±0, ±inf, NaN, any bit pattern)."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

from formctl.experiments.run import metrics_table, variants_of
from formctl.loop.runner import simulate
from formctl.results.table import csv_bytes, csv_chunks, csv_text
from formctl.scenario import load_scenario


def pandas_bytes(columns) -> bytes:
    buf = io.StringIO()
    pd.DataFrame(columns).to_csv(buf, index=False, float_format="%.9g")
    return buf.getvalue().encode()


def hard_values(rng: np.random.Generator, n: int) -> np.ndarray:
    ten_digits = rng.integers(10**9, 10**10, n)
    return np.concatenate(
        [
            [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -2.5e-310, 1e-290, 1.7e308, 0.5],
            [1e-5, 1e-4, 123456789.0, 1e9, 999999999.5, 9.9999999995, 1.0000000005],
            ten_digits / 10.0 ** rng.integers(0, 14, n),  # a 10th digit to round away
            (ten_digits // 10 * 10 + 5) * 2.0 ** -rng.integers(0, 8, n),  # exact ties
            rng.uniform(-1, 1, n) * 10.0 ** rng.integers(-300, 300, n),
            np.frombuffer(rng.bytes(8 * n), np.float64),  # any bit pattern
        ]
    )


def test_hard_values_give_pandas_bytes():
    x = hard_values(np.random.default_rng(7), 20_000)
    n = len(x)
    cols = {
        "t": x,
        "variant": np.array((["adaptive", "a,b", 'say "x"'] * n)[:n], dtype=object),
        "robot": np.arange(n) % 3 - 1,
        "neg": -x[::-1],
        "ok": np.arange(n) % 2 == 0,
    }
    want = pandas_bytes(cols)
    assert csv_bytes(cols) == want
    assert csv_text(cols).encode() == want


@pytest.mark.parametrize("text", [False, True], ids=["numbers", "text"])
@pytest.mark.parametrize("odd", [0.5, 5e-324], ids=["digits", "python-formatted"])
def test_any_mix_of_columns_gives_the_writer_the_signature_formctl_compile_compiles(
    monkeypatch, text, odd
):
    """Text cells or not, floats formatted in compiled code or by Python (5e-324 is below the
    compiled range): the writer gets arrays of the one type signature `compile_writer` (run by
    `formctl compile`) compiles, so no table makes numba compile it again (1–2 s each)."""
    from numba import typeof

    from formctl.results import cells
    from formctl.results.table import compile_writer

    kernel, seen = cells.write_rows, []

    def spy(*args):
        seen.append(tuple(typeof(a) for a in args))
        return kernel(*args)

    monkeypatch.setattr(cells, "write_rows", spy)
    compile_writer()
    cols = {"x": np.array([odd, np.nan]), "i": np.array([1, 2])}
    if text:
        cols["s"] = np.array(["a", "b"], dtype=object)
    assert csv_bytes(cols) == pandas_bytes(cols)
    assert len(seen) == 2 and seen[1] == seen[0]


@pytest.mark.parametrize("rows", [1, 7, 4096, 60_000, 100_000])
def test_a_table_written_in_slices_is_the_same_bytes(rows):
    """points.csv of a 10⁶-point sweep is formatted a slice at a time (`csv_chunks`); the pieces
    must join to the whole table's bytes, for a slice of one row, slices that do not divide the
    table, and one slice holding it all; text columns given as lists, NaN in a text column.
    Slices of a few rows on a table of 4,017 rows (each slice is a call of its own), the others
    on 40,017 rows."""
    x = hard_values(np.random.default_rng(3), 1_000 if rows < 100 else 10_000)
    n = len(x)
    cols = {
        "t": x,
        "text": [float("nan") if i % 5 == 0 else ("a,b" if i % 3 else "c") for i in range(n)],
        "i": np.arange(n) - 7,
        "ok": np.arange(n) % 4 == 0,
    }
    pieces = list(csv_chunks(cols, rows=rows))
    assert len(pieces) == 1 + -(-n // rows)  # the header, then one piece per slice
    assert b"".join(pieces) == csv_bytes(cols) == pandas_bytes(cols)


@pytest.fixture(scope="module")
def column3_result():
    s = load_scenario(None, ["time.duration=8", "time.settle=2"])
    names, variants = variants_of(s)
    return names, simulate(variants, keep=True)


def test_a_runs_time_series_and_metrics_give_pandas_bytes(column3_result):
    names, result = column3_result
    ts = result.timeseries_columns(names)
    assert len(ts["t"]) == 2 * 3 * 800
    assert csv_bytes(ts) == pandas_bytes(ts)
    metrics = metrics_table(result, names)
    assert csv_bytes(metrics) == pandas_bytes(metrics)


def test_small_and_single_column_tables():
    assert csv_bytes({"x": [np.nan, 1.5]}) == pandas_bytes({"x": [np.nan, 1.5]}) == b'x\n""\n1.5\n'
    empty = {"a": np.zeros(0), "b": np.zeros(0)}
    assert csv_bytes(empty) == b"a,b\n"
    mixed = {"a": [1, True, None, "x"], "b": [0.1, 0.2, 0.3, 0.4]}
    assert csv_bytes(mixed) == pandas_bytes(mixed)


def test_a_drives_link_table_gives_pandas_bytes():
    """link.csv: the columns `LinkLog` records (ints, floats with NaN and inf, booleans), and
    a drive that recorded no row."""
    from formctl.backends.epuck.linklog import LINK_COLUMNS, LinkLog

    log = LinkLog()
    assert csv_bytes(log.table()) == pandas_bytes(log.table())
    rng = np.random.default_rng(5)
    for tick in range(40):
        for robot in range(3):
            latency = [float("nan"), float("inf"), rng.uniform(0.5, 90.0)][tick % 3]
            log.rows.append(
                (
                    tick,
                    tick * 0.05 + 1e-10 * robot,
                    robot,
                    int(rng.integers(-1000, 1001)),
                    -int(rng.integers(0, 1001)),
                    bool(tick % 5 == 0),
                    tick > 30,
                    latency,
                    tick // 7,
                    0,
                    tick // 3,
                    -1 if tick < 2 else 3650,
                    int(rng.integers(-32768, 32768)),
                    0,
                    max(rng.normal(0.0, 3.0), 0.0),
                    tick // 11,
                )
            )
    table = log.table()
    assert list(table) == list(LINK_COLUMNS)
    assert csv_bytes(table) == pandas_bytes(table)
