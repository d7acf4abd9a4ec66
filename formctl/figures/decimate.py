"""Lines thinned to what a saved figure can show, so that drawing costs pixels, not samples.

A column3 run records 6000 ticks per robot and variant; a 9-inch figure at 150 dpi has 1350
pixel columns. Drawing every sample costs the renderer the samples, and the picture gains
nothing from the ones that fall in a pixel already drawn.

* `envelope` — a time series y(t): per pixel column, its first and last samples and those of
  least and greatest y, in time order (M4: Jugel et al., "M4: a visualization-oriented time
  series data aggregation", PVLDB 7(10), 2014). Every extremum of each column is kept, so the
  line's vertical extent in every pixel column (and its global min and max) is that of the
  whole series; and the segment from one column to the next joins the same two consecutive
  samples as the whole line does, so a one-sample spike is not smeared into the next column
  (with min and max alone it would be). At most 4 × columns points are drawn.
* `along_path` — a path (x, y) in the plane: one point per ``step`` of arc length [m] (half a
  pixel, as the caller gives it), and the last point. A dropped point lies within one ``step``
  of arc length of a kept point, hence within ``step`` of the drawn line.

A series with gaps (NaN) or not in time order is returned whole: decimation never moves a gap.
Both return the indices to keep (ascending), so that every column of a series is thinned alike.
"""

from __future__ import annotations

import numpy as np


def envelope(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray:
    """Indices (ascending) of the samples of y(t) to draw at ``columns`` pixel columns.

    t, y: (n,) sample times [any unit, ascending] and values. The span of t is cut into
    ``columns`` equal bins; in each, the first and last samples and those of least and greatest
    y are kept (of equals, the earliest least and the latest greatest). When n ≤ 4 × columns,
    or t is not in order, or t or y holds a NaN, every index is returned.
    """
    n = len(t)
    every = np.arange(n)
    if n <= 4 * columns or columns < 1:
        return every
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (np.isfinite(t).all() and np.isfinite(y).all()) or np.any(np.diff(t) < 0):
        return every
    span = t[-1] - t[0]
    if span <= 0:
        return every
    bins = np.minimum(((t - t[0]) / span * columns).astype(np.int64), columns - 1)
    start = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])  # t ascending: bins contiguous
    end = np.r_[start[1:] - 1, n - 1]
    order = np.lexsort((every, y, bins))  # by bin, then y, then time: first and last are min, max
    low, high = order[start], order[end]  # the same bins in the same order: sizes match
    return np.unique(np.r_[start, low, high, end])


def along_path(x: np.ndarray, y: np.ndarray, step: float) -> np.ndarray:
    """Indices (ascending) of the points of the path (x, y) [m] to draw: the first point in each
    ``step`` [m] of arc length, and the last point. Every index when ``step`` ≤ 0 or the path
    holds a NaN."""
    n = len(x)
    every = np.arange(n)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if n <= 2 or step <= 0 or not (np.isfinite(x).all() and np.isfinite(y).all()):
        return every
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(x), np.diff(y)))]
    k = np.floor(s / step).astype(np.int64)
    keep = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    return np.unique(np.r_[keep, n - 1])
