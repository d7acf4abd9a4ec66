"""The colours of formctl's figures, animations and exported scenes, one owner for all: robot 2
is the same colour in a run's figures, its animation, a comparison of runs and its MCAP scene,
and a diverged point is the same red in every sweep figure.

No imports, so that the exporters (`formctl.results.export.scene`) take it without matplotlib.
"""

from __future__ import annotations

#: One colour per robot, run or group, in order (matplotlib's first seven "tab10" colours),
#: starting again past the seventh: `series`.
SERIES = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")

#: The two variants of a run, where a figure shows both.
VARIANTS = {"adaptive": "#1f77b4", "integral": "#d62728", "baseline": "#7f7f7f"}

#: Marks of a sweep or an edge search: a diverged run and the predicted μ bound (red), the
#: stable range, the criteria met and a found edge (green), a limit cycle at the wheel limit
#: (orange).
DIVERGED = "#d62728"
BOUND = "#d62728"
STABLE = "#2ca02c"
LIMIT_CYCLE = "#ff7f0e"

#: Neutral tones of a drawing: the floor, and axes and labels drawn into it.
FLOOR = "#d9d9d9"
GUIDE = "#7f7f7f"


def series(k: int) -> str:
    """The colour of the k-th robot, run or group (k ≥ 0), as '#rrggbb'."""
    return SERIES[k % len(SERIES)]
