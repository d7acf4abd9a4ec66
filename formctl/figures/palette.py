"""The colours of formctl's figures, animations and exported scenes, and the order of their
variants, one owner for all: robot 2 is the same colour in a run's figures, its animation, a
comparison of runs and its MCAP scene; the adaptive variant is the same blue, and comes in the
same place (`VARIANT_ORDER`: the baseline first, as the paper's Fig. 2 (a) and (b)), in every
figure that shows variants; a diverged point is the same red in every sweep figure.

No matplotlib, so that the exporters (`formctl.results.export.scene`) take it without it.
"""

from __future__ import annotations

from collections.abc import Iterable

#: One colour per robot, run or group, in order (matplotlib's first seven "tab10" colours),
#: starting again past the seventh: `series`.
SERIES = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")

#: The two variants of a run, where a figure shows both.
VARIANTS = {"adaptive": "#1f77b4", "integral": "#d62728", "baseline": "#7f7f7f"}

#: The order of variants in every figure: panels top to bottom or left to right, curves and
#: legend entries: without Θ first, then the laws that compensate m (the paper's Fig. 2: (a)
#: without, (b) with the tuned Θ).
VARIANT_ORDER = ("baseline", "integral", "adaptive")
#: How a figure names a variant (mathtext).
VARIANT_TITLES = {
    "baseline": r"without $\Theta$ (baseline)",
    "integral": "integral action (integral)",
    "adaptive": r"with $\Theta$ (adaptive)",
}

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


def variant(name: str) -> str:
    """The colour of a variant (black for one outside `VARIANTS`)."""
    return VARIANTS.get(name, "#000000")


def in_order(names: Iterable[str]) -> list[str]:
    """The distinct ``names`` of variants in `VARIANT_ORDER`, any others after them, sorted."""
    present = list(dict.fromkeys(names))
    known = [n for n in VARIANT_ORDER if n in present]
    return known + sorted(n for n in present if n not in known)
