"""A grid sweep's summary from its rows without pandas: per point of one variant, the flags
(``diverged`` in any seed, ``limit_cycle`` in any and diverged in none, ``pass`` in every seed of
a complete point), its ``regime`` (the worst seed's, `formctl.regime`) and the mean of each
metric over the seeds that did not diverge; then the best
point, the stable and pass intervals and whether they reach the grid's ends.

The same numbers as `formctl.sweep.analysis.per_point` and its helpers, which the figures and the
CLI's table read through pandas (tests/sweep/test_aggregate.py holds them equal, bit for bit): a
mean is pandas' compensated (Kahan) group mean, summed in seed order. ``formctl sweep --json
--no-plots`` so never imports pandas.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formctl.regime import REGIMES


@dataclass
class PointStats:
    """Finished points of one variant, in point order: point (P,) grid indices, values
    {param: (P,) swept values as given}, runs, diverged, limit_cycle, passed (P,), regime (P,)
    the worst class over its seeds (`formctl.regime.REGIMES`), and mean {metric: (P,)} over the
    non-diverged seeds (NaN where none)."""

    point: np.ndarray
    values: dict[str, list[Any]]
    runs: np.ndarray
    diverged: np.ndarray
    limit_cycle: np.ndarray
    passed: np.ndarray
    mean: dict[str, np.ndarray]
    regime: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.point)


def _flags(col: np.ndarray | None, n: int) -> np.ndarray:
    """A column of bools (None or missing: False), as pandas' ``astype(bool)``."""
    if col is None:
        return np.zeros(n, bool)
    return col if col.dtype == bool else col.astype(bool)


def _numbers(col: np.ndarray | None, n: int) -> np.ndarray:
    """A column as floats, NaN where it holds no number (pandas' ``to_numeric(errors=
    "coerce")`` on the metric columns, which hold numbers, None or NaN)."""
    if col is None:
        return np.full(n, np.nan)
    if col.dtype.kind in "fiu":
        return col.astype(np.float64)
    out = np.full(n, np.nan)
    for i, v in enumerate(col.tolist()):
        if isinstance(v, int | float) and not isinstance(v, bool):
            out[i] = float(v)
    return out


def _group_mean(x: np.ndarray, start: np.ndarray, count: np.ndarray) -> np.ndarray:
    """pandas' group mean of x (NaN skipped) over the groups x[start[g]:start[g] + count[g]]:
    a Kahan sum in row order divided by the number of values, NaN for none."""
    total = np.zeros(len(start))
    comp = np.zeros(len(start))
    nobs = np.zeros(len(start), np.int64)
    for q in range(int(count.max(initial=0))):
        has = count > q
        val = np.where(has, x[np.minimum(start + q, len(x) - 1)], np.nan)
        ok = ~np.isnan(val)
        y = np.where(ok, val - comp, 0.0)
        t = total + y
        c = np.where(ok, (t - total) - y, comp)
        comp = np.where(np.isnan(c), 0.0, c)
        total = np.where(ok, t, total)
        nobs += ok
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(nobs > 0, total / np.maximum(nobs, 1), np.nan)


def regime_ranks(col: np.ndarray | None, diverged: np.ndarray) -> np.ndarray:
    """Each row's class as its index in `REGIMES`; a row without one (a ledger of another
    formctl): diverged or stable."""
    out = np.where(diverged, REGIMES.index("diverged"), 0).astype(np.int64)
    if col is None:
        return out
    for i, v in enumerate(col.tolist()):
        if v in REGIMES:
            out[i] = REGIMES.index(v)
    return out


def point_stats(
    cols: dict[str, np.ndarray], values: dict[str, list[Any]], seeds: int, metrics: Sequence[str]
) -> PointStats:
    """`PointStats` of the rows ``cols`` (one variant's, sorted by point and seed, as
    `formctl.sweep.rows.RowStore.arrays` gives them); ``values(points)``: the swept values of
    the finished points, by parameter; ``seeds``: how many seeds a complete point has."""
    point = np.asarray(cols["point"]).astype(np.int64)
    n = len(point)
    uniq, start = np.unique(point, return_index=True)
    count = np.diff(np.r_[start, n]).astype(np.int64)
    diverged = _flags(cols.get("diverged"), n)
    passed = _flags(cols.get("pass"), n)
    rank = regime_ranks(cols.get("regime"), diverged)
    cycles = rank == REGIMES.index("limit_cycle")
    if n == 0:
        empty = np.zeros(0, bool)
        return PointStats(uniq, {}, count, empty, empty, empty, {m: np.zeros(0) for m in metrics})
    any_div = np.logical_or.reduceat(diverged, start)
    stats = PointStats(
        point=uniq,
        values={},
        runs=count,
        diverged=any_div,
        limit_cycle=np.logical_or.reduceat(cycles, start) & ~any_div,
        passed=np.logical_and.reduceat(passed, start) & (count == seeds),
        mean={},
        regime=[REGIMES[k] for k in np.maximum.reduceat(rank, start).tolist()],
    )
    for m in dict.fromkeys(metrics):
        x = _numbers(cols.get(m), n)
        x[diverged] = np.nan
        stats.mean[m] = _group_mean(x, start, count)
    return stats


def numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _first_min(score: np.ndarray) -> int | None:
    """Position of the first smallest value, NaN skipped (pandas' ``idxmin``)."""
    if np.isnan(score).all():
        return None
    return int(np.nanargmin(score))


def best(stats: PointStats, metric: str, require_pass: bool = False) -> int | None:
    """Index (in ``stats``) of the non-diverged point with the lowest mean metric (the first
    of equals), None when there is none."""
    if len(stats) == 0:
        return None
    score = np.where(stats.diverged, np.nan, stats.mean[metric])
    if require_pass:
        score = np.where(stats.passed, score, np.nan)
    return _first_min(score)


def recommended(stats: PointStats, metric: str) -> int | None:
    """The sweep's **best** point: the lowest mean metric among the points that pass on every
    seed, or, when none does, among the non-diverged ones. A point whose mean is lowest but
    which fails on one seed is a verdict that does not survive the next seed; the one chosen
    should."""
    passing = best(stats, metric, require_pass=True)
    return passing if passing is not None else best(stats, metric)


def interval(stats: PointStats, param: str, metric: str, by: str) -> dict[str, float] | None:
    """1-D: the run of consecutive points (in value order) that are ``by`` ("stable": neither
    diverged nor cycling; "pass") around the best such point → {"low", "high"}; None when there
    is none or the values are not numbers."""
    vals = stats.values.get(param, [])
    if len(stats) == 0 or not numeric(vals):
        return None
    order = np.argsort(np.asarray(vals, float), kind="stable")
    ok = ~(stats.diverged | stats.limit_cycle) if by == "stable" else stats.passed
    score = np.where(stats.diverged, np.nan, stats.mean[metric])
    if by == "pass":
        score = np.where(stats.passed, score, np.nan)
    anchor = _first_min(score[order])
    if anchor is None:
        return None
    ok_sorted = ok[order]
    lo = hi = anchor
    while lo > 0 and ok_sorted[lo - 1]:
        lo -= 1
    while hi < len(ok_sorted) - 1 and ok_sorted[hi + 1]:
        hi += 1
    v = np.asarray(vals, float)[order]
    return {"low": float(v[lo]), "high": float(v[hi])}


def grid_edges(stats: PointStats, param: str, stable: dict[str, float] | None) -> dict[str, bool]:
    """Whether the stable interval reaches the finished points' ends (its true end lies beyond
    the grid)."""
    if stable is None or len(stats) == 0:
        return {"low": False, "high": False}
    v = np.asarray(stats.values[param], float)
    return {"low": bool(stable["low"] <= v.min()), "high": bool(stable["high"] >= v.max())}
