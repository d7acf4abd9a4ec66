"""Figures of the report that no single run draws: sweep curves regenerated from ``points.csv``
and the overlays of `formctl report --compare`. DataFrame → `matplotlib.figure.Figure` (no pyplot,
no global state, no display), like `formctl.figures.run`; `png_bytes` encodes one for embedding.

Inputs:

* ``points`` — a sweep's ``points.csv``: columns ``point``, ``seed``, ``variant``, one column per
  swept dotted parameter (``controller.mu``), metric columns (``path_deviation_max_m`` [m],
  ``formation_error_max_pct`` [%], …), ``pass``, ``diverged`` (booleans);
* ``series`` — ``[(label, timeseries)]``, each a run's ``timeseries.csv`` table with at least
  ``t`` [s], ``variant``, ``robot``, ``x``, ``y`` [m], ``formation_error``, ``path_deviation`` [m].
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from formctl.figures import palette, strip
from formctl.figures.encode import write_png
from formctl.figures.palette import VARIANT_TITLES as _VARIANT_TITLES
from formctl.figures.style import PAPER_DPI, current
from formctl.results import schema

_ROBOT_STYLES = ["-", "--", ":", "-."]


def png_bytes(fig: Figure, dpi: int | None = None) -> bytes:
    """The figure as PNG bytes (no timestamp metadata: same input, same bytes), at ``dpi``
    (default 110, or `formctl.figures.style.PAPER_DPI` in the paper style)."""
    buf = io.BytesIO()
    if dpi is None:
        dpi = PAPER_DPI if current().paper else 110
    write_png(fig, buf, dpi, {"Software": None})
    return buf.getvalue()


def _bool(col: pd.Series) -> pd.Series:
    """A CSV column of True/False/1/0/empty as booleans (empty → False)."""
    if col.dtype == bool:
        return col
    return col.astype(str).str.strip().str.lower().isin(("true", "1", "1.0", "yes"))


def _numeric(values: Sequence[object]) -> bool:
    try:
        [float(v) for v in values]  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return True


def _order(v: object) -> tuple[bool, float, str]:
    """Sort key: numbers by value first, then everything else by text."""
    num = _numeric([v])
    return (not num, float(v) if num else 0.0, str(v))  # type: ignore[arg-type]


def _variants(df: pd.DataFrame) -> list[str]:
    """The variants of ``df`` in `formctl.figures.palette.VARIANT_ORDER`."""
    present = [str(v) for v in pd.unique(df["variant"])] if "variant" in df else ["adaptive"]
    return palette.in_order(present)


def sweep_curve(
    points: pd.DataFrame,
    params: list[str],
    metric: str,
    criterion: float | None = None,
    title: str = "",
) -> Figure:
    """The metric (a `formctl.results.schema.METRICS` key) against the swept parameter(s),
    its axis labelled as the schema says.

    One parameter: the median over seeds per value and variant (in the variant's colour), a
    min–max band, diverged values marked ✕ in the strip along the top (`formctl.figures.strip`).
    Two or more: a heat map of the adaptive variant's median over the
    first two parameters (the others and the seeds pooled), diverged cells marked ✕.
    ``criterion`` (same unit as the metric) is drawn as a dashed line / outlined cells.
    """
    df = points.copy()
    df["_div"] = _bool(df["diverged"]) if "diverged" in df else False
    df[metric] = pd.to_numeric(df[metric], errors="coerce") if metric in df else np.nan
    if len(params) >= 2:
        return _sweep_heatmap(df, params, metric, criterion, title)
    p = params[0]
    fig = Figure(figsize=(8.0, 4.2), layout="constrained")
    ax = fig.subplots()
    values = list(pd.unique(df[p]))
    numeric = _numeric(values)
    if numeric:
        values = sorted(float(v) for v in values)
        df["_x"] = df[p].astype(float)
        pos = {v: v for v in values}
    else:
        pos = {v: float(i) for i, v in enumerate(values)}
        df["_x"] = df[p].map(pos)
    diverged = False
    for variant in _variants(df):
        d = df[df["variant"] == variant] if "variant" in df else df
        ok = d[~d["_div"] & np.isfinite(d[metric])]
        g = ok.groupby("_x")[metric]
        stats = pd.DataFrame({"med": g.median(), "lo": g.min(), "hi": g.max()}).sort_index()
        color = palette.variant(variant)
        if len(stats):
            ax.plot(
                stats.index,
                stats["med"],
                "o-",
                color=color,
                ms=4,
                lw=1.3,
                label=f"{_VARIANT_TITLES.get(variant, variant)} (median over seeds)",
            )
            if (stats["hi"] > stats["lo"]).any():
                ax.fill_between(
                    stats.index, stats["lo"], stats["hi"], color=color, alpha=0.15, lw=0
                )
        div = d[d["_div"]].groupby("_x").size()
        if len(div):
            strip.mark(ax, div.index.to_numpy(float), "x", color, f"{variant}: diverged", ms=8,
                       mew=2)  # fmt: skip
            diverged = True
    if criterion is not None:
        ax.axhline(criterion, color="k", ls="--", lw=0.9, label=f"criterion {criterion:g}")
    finite = df[metric][np.isfinite(df[metric]) & ~df["_div"]]
    if numeric and len(values) > 1 and min(values) > 0 and max(values) / min(values) > 20:
        ax.set_xscale("log")
    if len(finite) and finite.min() > 0 and finite.max() / finite.min() > 30:
        ax.set_yscale("log")
    if diverged:
        strip.reserve(ax, "diverged")
    if not numeric:
        ax.set_xticks(list(pos.values()), [str(v) for v in pos])
    ax.set_xlabel(p)
    ax.set_ylabel(schema.metric(metric).axis)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{schema.metric(metric).label} vs {p}", fontsize=11)
    return fig


def _sweep_heatmap(
    df: pd.DataFrame, params: list[str], metric: str, criterion: float | None, title: str
) -> Figure:
    p1, p2 = params[0], params[1]
    d = df
    if "variant" in df and (df["variant"] == "adaptive").any():
        d = df[df["variant"] == "adaptive"]
    v1 = sorted(pd.unique(d[p1]), key=_order)
    v2 = sorted(pd.unique(d[p2]), key=_order)
    grid = np.full((len(v2), len(v1)), np.nan)
    diverged = np.zeros_like(grid, dtype=bool)
    for (a, b), cell in d.groupby([p1, p2]):
        i, j = v2.index(b), v1.index(a)
        ok = cell[~cell["_div"]][metric].dropna()
        grid[i, j] = float(ok.median()) if len(ok) else np.nan
        diverged[i, j] = bool(cell["_div"].any())
    fig = Figure(
        figsize=(1.0 + 0.75 * max(len(v1), 6), 1.6 + 0.5 * max(len(v2), 4)), layout="constrained"
    )
    ax = fig.subplots()
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label=f"{schema.metric(metric).axis} (median)")
    ax.set_xticks(range(len(v1)), [f"{v:g}" if isinstance(v, float) else str(v) for v in v1])
    ax.set_yticks(range(len(v2)), [f"{v:g}" if isinstance(v, float) else str(v) for v in v2])
    ax.set_xlabel(p1)
    ax.set_ylabel(p2)
    small = grid.size <= 144
    for i in range(len(v2)):
        for j in range(len(v1)):
            if diverged[i, j]:
                ax.text(j, i, "✕", ha="center", va="center", color=palette.DIVERGED, fontsize=12)
            elif small and np.isfinite(grid[i, j]):
                mark = "" if criterion is None or grid[i, j] <= criterion else "!"
                ax.text(
                    j, i, f"{grid[i, j]:.3g}{mark}", ha="center", va="center", color="w", fontsize=7
                )
    rest = f"; pooled over {', '.join(params[2:])}" if len(params) > 2 else ""
    name = schema.metric(metric).label
    ax.set_title(title or f"adaptive {name}: ✕ diverged, ! above criterion{rest}", fontsize=10)
    return fig


def compare_trajectories(
    series: list[tuple[str, pd.DataFrame]], path_xy: np.ndarray | None = None
) -> Figure:
    """Paths of every run overlaid: one panel per variant, one colour per run; path_xy (M, 2)
    [m] is the prescribed path."""
    variants = _variants(pd.concat([ts[["variant"]] for _, ts in series]))
    xs = pd.concat([ts["x"] for _, ts in series])
    ys = pd.concat([ts["y"] for _, ts in series])
    if path_xy is not None:
        xs = pd.concat([xs, pd.Series(path_xy[:, 0])])
        ys = pd.concat([ys, pd.Series(path_xy[:, 1])])
    span_x, span_y = float(np.ptp(xs)) or 1.0, float(np.ptp(ys)) or 1.0
    height = min(max(5.6 * span_y / span_x + 1.4, 2.6), 6.0)  # equal axes without empty bands
    fig = Figure(figsize=(6.2 * len(variants), height), layout="constrained")
    axes = fig.subplots(1, len(variants), squeeze=False)[0]
    for ax, variant in zip(axes, variants, strict=True):
        if path_xy is not None:
            ax.plot(
                path_xy[:, 0], path_xy[:, 1], color="0.6", lw=3, alpha=0.45, label="prescribed path"
            )
        for k, (label, ts) in enumerate(series):
            color = palette.series(k)
            d = ts[ts["variant"] == variant]
            for r in sorted(pd.unique(d["robot"])):
                dr = d[d["robot"] == r]
                ax.plot(
                    dr["x"],
                    dr["y"],
                    color=color,
                    lw=1.0,
                    ls=_ROBOT_STYLES[int(r) % len(_ROBOT_STYLES)],
                    label=label if r == 0 else None,
                )
        ax.set_title(_VARIANT_TITLES.get(variant, variant), fontsize=11)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    axes[0].legend(
        loc="upper right",
        fontsize=7,
        title="leader solid, followers dashed",
        title_fontsize=7,
        ncols=2,
    )
    return fig


def compare_deviations(
    series: list[tuple[str, pd.DataFrame]],
    formation_criterion_m: float | None = None,
    path_criterion_m: float | None = None,
    settle: float | None = None,
) -> Figure:
    """Group formation error (worst follower) and path deviation (worst robot) [m] against
    t [s], every run overlaid; columns: variants."""
    variants = _variants(pd.concat([ts[["variant"]] for _, ts in series]))
    fig = Figure(figsize=(5.6 * len(variants), 5.6), layout="constrained")
    axes = fig.subplots(2, len(variants), squeeze=False, sharex=True)
    rows = [
        ("formation_error", "formation error e [m]", formation_criterion_m),
        ("path_deviation", "path deviation [m]", path_criterion_m),
    ]
    for j, variant in enumerate(variants):
        for i, (col, ylabel, crit) in enumerate(rows):
            ax = axes[i, j]
            for k, (label, ts) in enumerate(series):
                d = ts[ts["variant"] == variant]
                if col == "formation_error" and d["robot"].nunique() > 1:
                    d = d[d["robot"] != 0]
                worst = d.groupby("t")[col].max()
                ax.plot(
                    worst.index,
                    worst.values,
                    color=palette.series(k),
                    lw=0.9,
                    label=label,
                )
            if crit is not None:
                ax.axhline(crit, color="k", ls="--", lw=0.8, label=f"criterion {crit:g} m")
            if settle:
                ax.axvspan(0, settle, color="0.85", alpha=0.5, lw=0)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(_VARIANT_TITLES.get(variant, variant), fontsize=11)
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    return fig
