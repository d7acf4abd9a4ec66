"""The strip of a sweep's axes that holds the points without a usable result.

A diverged point has no metric to plot; a point in a limit cycle at the wheel limit has one,
but not of a working controller. Marked along the bottom of an error axis, where small
errors are drawn, either reads as the best value. They are marked instead in a shaded strip
along the top of the axes (`STRIP`, a fraction of its height), labelled inside at its right
end, above every plotted value: `reserve` raises the upper limit of the y axis (on a log
axis, in decades) so that the data end below the strip.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.patches import Rectangle

from formctl.figures import palette
from formctl.figures.style import current

#: The strip's extent [fraction of the axes' height], and where its marks sit.
STRIP = (0.88, 1.0)
MARK_AT = 0.94
#: The data's upper end [fraction of the axes' height], below the strip.
DATA_TOP = 0.84


def mark(ax: Any, x: np.ndarray, marker: str, color: str, label: str | None, **kw: Any) -> None:
    """Marks at the x positions ``x`` [data units] in the strip of ``ax``."""
    ax.plot(x, np.full(len(x), MARK_AT), marker, color=color, ls="none", label=label,
            transform=ax.get_xaxis_transform(), clip_on=False, zorder=6, **kw)  # fmt: skip


def reserve(ax: Any, what: str) -> None:
    """Shade the strip of ``ax``, label it with ``what`` (``diverged``) at its right end (small μ
    diverges: marks gather at the left), and raise
    the y limits so that the data, as they stand, end at `DATA_TOP` of the axes' height."""
    lo, hi = ax.get_ylim()
    log = ax.get_yscale() == "log"
    a, b = (np.log10(lo), np.log10(hi)) if log else (lo, hi)
    top = a + (b - a) / DATA_TOP
    ax.set_ylim(lo, 10**top if log else top)
    ax.add_patch(
        Rectangle(
            (0.0, STRIP[0]),
            1.0,
            STRIP[1] - STRIP[0],
            transform=ax.transAxes,
            color=palette.DIVERGED,
            alpha=0.08,
            lw=0,
            zorder=0.5,
        )  # fmt: skip
    )
    ax.text(0.995, MARK_AT, what, transform=ax.transAxes, ha="right", va="center",
            color=palette.DIVERGED, **current().size(7))  # fmt: skip
