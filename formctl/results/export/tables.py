"""Tables: Parquet (the long-form time series, typed) and a wide CSV for PlotJuggler.

The wide table has one row per tick of the scenario clock and one column per
variant-robot-channel, named ``<variant>/robot<i>/<channel>`` (PlotJuggler shows the slashes as
a tree), after a numeric ``t`` [s]. Variants are aligned by tick (t = k·dt), so a variant that
diverged early leaves its cells empty after its divergence instead of restarting the clock.
"""

from __future__ import annotations

from typing import IO

import numpy as np
import pandas as pd

from formctl.loop.columns import COLUMNS
from formctl.results.export.run_data import RunData


def wide(data: RunData) -> pd.DataFrame:
    """The wide table: ``t`` then ``<variant>/robot<i>/<channel>`` for every variant, robot and
    `COLUMNS` channel; rows: the ticks of the longest variant."""
    dt = data.scenario.time.dt
    ticks = [np.rint(v.t / dt).astype(np.int64) for v in data.variants]
    k_all = np.unique(np.concatenate(ticks)) if ticks else np.zeros(0, np.int64)
    cols: dict[str, object] = {"t": k_all * dt}
    for v, k in zip(data.variants, ticks, strict=True):
        rows = np.searchsorted(k_all, k)
        for i in range(v.robots):
            for j, c in enumerate(COLUMNS):
                col = np.full(len(k_all), np.nan)
                col[rows] = v.values[:, i, j]
                cols[f"{v.name}/robot{i}/{c}"] = col
    return pd.DataFrame(cols)


def long(data: RunData) -> pd.DataFrame:
    """``timeseries.csv`` as typed columns: t float, variant string, robot int, then `COLUMNS`."""
    parts = []
    for v in data.variants:
        T, N, _ = v.values.shape
        frame: dict[str, object] = {
            "t": np.repeat(v.t, N),
            "variant": pd.array([v.name] * (T * N), dtype="string"),
            "robot": np.tile(np.arange(N, dtype=np.int32), T),
        }
        for j, c in enumerate(COLUMNS):
            frame[c] = v.values[:, :, j].ravel()
        parts.append(pd.DataFrame(frame))
    return pd.concat(parts, ignore_index=True)


def write_parquet(data: RunData, f: IO[bytes]) -> dict[str, int]:
    """Parquet of `long` (zstd); returns the row count."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(long(data), preserve_index=False)
    pq.write_table(table, f, compression="zstd")
    return {"rows": table.num_rows}


def write_wide_csv(data: RunData, f: IO[str]) -> dict[str, int]:
    """The `wide` table as CSV (``%.9g``, empty cells where a variant has no tick)."""
    df = wide(data)
    df.to_csv(f, index=False, float_format="%.9g")
    return {"rows": len(df)}
