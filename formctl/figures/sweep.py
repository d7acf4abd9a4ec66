"""Figures of a sweep: per-point aggregates (`formctl.sweep.analysis.per_point`) → Figure.

* `sweep_line` — 1-D: each shown metric against the swept value, baseline and adaptive, criteria
  lines, the stable region and the criteria-met region shaded, diverged points (×) and limit
  cycles (○) marked in a strip along the top (`formctl.figures.strip`), never among the values,
  and the predicted bound of μ;
* `heatmap` — 2-D: the metric over the grid, diverged cells marked ×, cells meeting the criteria
  dotted, the predicted μ bound drawn across the other axis where it is known;
* `seed_bands` — seeds > 1: mean over seeds with the p5–p95 band and the worst seed.

Metric axes are labelled by `formctl.results.schema` (`Metric.axis`). Like `formctl.figures.run`,
figures are `matplotlib.figure.Figure` objects (no pyplot, never shown), sized and lettered by the
style in force (`formctl.figures.style`), variants in `palette.VARIANT_ORDER` and colours.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogFormatterMathtext, LogLocator

from formctl.figures import palette, strip
from formctl.figures.style import current, fit_label, legend
from formctl.figures.style import title as set_title
from formctl.results.schema import metric as metric_row

PARAM_LABELS = {
    "controller.mu": r"$\mu$ [s]",
    "time.dt": "dt [s]",
    "formation.spacing": "spacing [m]",
    "trajectory.speed": "speed [m/s]",
    "sensing.noise_xy": r"position noise $\sigma$ [m]",
    "disturbance.scale": "disturbance scale",
    "controller.differentiator.tau": r"$\tau$ [s]",
}

_MATH = {"Θ_v": r"$\Theta_v$", "Θ_ω": r"$\Theta_\omega$", "m_v": "$m_v$", "m_ω": r"$m_\omega$"}


def axis_label(key: str) -> str:
    """The schema's axis label of a metric with its symbols in mathtext (Θ_v → $\\Theta_v$)."""
    text = metric_row(key).axis
    for plain, math in _MATH.items():
        text = text.replace(plain, math)
    return text


def title_of(
    scenario: str, metrics: Sequence[str], params: Sequence[str], variants: Sequence[str]
) -> str:
    """A sweep figure's title: ``column3: path deviation, max; formation error, max against
    controller.mu, baseline and adaptive`` (the scenario, the metrics' labels, the swept
    parameters, the variants drawn, in `palette.VARIANT_ORDER`)."""
    labels = "; ".join(metric_row(m).label for m in metrics)
    drawn = " and ".join(palette.in_order(variants))
    return f"{scenario}: {labels} against {' × '.join(params)}, {drawn}"


def _label(param: str) -> str:
    return PARAM_LABELS.get(param, param)


def _positions(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """x positions of swept values: the numbers, or 0…n−1 with tick labels for other values."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, float), None
    return np.arange(len(values), dtype=float), [str(v) for v in values]


def decades(axis: Any) -> None:
    """Ticks of a log axis at every decade, labelled 10ⁿ in mathtext; over less than two decades
    the 2× and 5× ticks are labelled too (plain numbers), so an axis never shows one label."""
    lo, hi = sorted(axis.get_view_interval())
    axis.set_major_locator(LogLocator(base=10, numticks=12))
    axis.set_major_formatter(LogFormatterMathtext(base=10))
    axis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0), numticks=12))
    few = lo > 0 and hi / lo < 100
    axis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}" if few else ""))


def _log_y(ax: Any) -> None:
    """Log y axis with decade ticks (`decades`)."""
    ax.set_yscale("log")
    decades(ax.yaxis)


def _positive_span(arrays: Sequence[np.ndarray]) -> bool:
    x = np.concatenate([a[np.isfinite(a)] for a in arrays]) if arrays else np.array([])
    return bool(len(x) and (x > 0).all() and x.max() / x.min() > 10)


def sweep_line(
    curves: dict[str, pd.DataFrame],
    param: str,
    metrics: Sequence[str],
    criteria: dict[str, float],
    stable: dict[str, float] | None,
    passing: dict[str, float] | None,
    bound: float | None,
    log_x: bool,
    title: str = "",
) -> Figure:
    """1-D sweep: one panel per metric; curves by variant ({name: per-point aggregates})."""
    style = current()
    width = style.figure_width(8.0)
    panel, extra = (max(1.2, 0.4 * width), 1.4) if style.paper else (2.7, 0.8)
    fig = Figure(figsize=(width, panel * len(metrics) + extra), layout="constrained")
    axes = fig.subplots(len(metrics), 1, sharex=True, squeeze=False)[:, 0]
    first = next(iter(curves.values()))
    order = np.argsort(_positions(list(first[param]))[0], kind="stable")
    x_all, ticks = _positions(list(first[param]))
    for ax, m in zip(axes, metrics, strict=True):
        ys = []
        unusable: list[str] = []
        for name in palette.in_order(curves):
            agg = curves[name]
            x, _ = _positions(list(agg[param]))
            o = np.argsort(x, kind="stable")
            y = agg[f"{m}_mean"].to_numpy(float)[o]
            ys.append(y)
            ax.plot(
                x[o],
                y,
                "o-" if name != "baseline" else "s--",
                ms=3,
                lw=1.2,
                color=palette.variant(name),
                label=name,
            )
            dv = agg["diverged"].to_numpy(bool)[o]
            cy = agg["limit_cycle"].to_numpy(bool)[o] if "limit_cycle" in agg else dv & False
            if cy.any():
                strip.mark(ax, x[o][cy], "o", palette.LIMIT_CYCLE, f"{name} limit cycle",
                           mfc="none", ms=5, mew=1.2)  # fmt: skip
                unusable.append("limit cycle")
            if dv.any():
                strip.mark(ax, x[o][dv], "x", palette.DIVERGED, f"{name} diverged", ms=6, mew=1.5)
                unusable.append("diverged")
        if m in criteria:
            ax.axhline(criteria[m], color="k", ls="--", lw=0.9, label=f"criterion {criteria[m]:g}")
        if stable is not None:
            ax.axvspan(
                stable["low"],
                stable["high"],
                color=palette.STABLE,
                alpha=0.07,
                lw=0,
                label="stable (no divergence, no limit cycle)",
            )
        if passing is not None:
            ax.axvspan(
                passing["low"],
                passing["high"],
                color=palette.STABLE,
                alpha=0.13,
                lw=0,
                label="criteria met",
            )
        if bound is not None:
            ax.axvline(
                bound,
                color=palette.BOUND,
                ls=":",
                lw=1.3,
                label=f"predicted bound {bound:.3g}",
            )
        if _positive_span(ys):
            _log_y(ax)
        if unusable:
            strip.reserve(ax, " · ".join(dict.fromkeys(unusable)))
        ax.set_ylabel(fit_label(axis_label(m), panel))
        ax.grid(alpha=0.3, which="both" if log_x else "major")
    if log_x:
        axes[-1].set_xscale("log")
        decades(axes[-1].xaxis)
    if ticks is not None:
        axes[-1].set_xticks(x_all[order], [ticks[i] for i in order])
    axes[-1].set_xlabel(_label(param))
    legend(list(axes), 7)
    if title:
        set_title(fig, title)
    return fig


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around sorted centres (geometric midpoints on a log axis)."""
    v = np.log10(values) if log else values
    if len(v) == 1:
        e = np.array([v[0] - 0.5, v[0] + 0.5])
    else:
        mid = (v[1:] + v[:-1]) / 2
        e = np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])
    return 10**e if log else e


def heatmap(
    agg: pd.DataFrame,
    px: str,
    py: str,
    xs: Sequence[Any],
    ys: Sequence[Any],
    metric: str,
    log_x: bool,
    log_y: bool,
    curve: list[tuple[float, float]] | None = None,
    title: str = "",
) -> Figure:
    """2-D sweep: mean ``metric`` over the px × py grid (diverged cells ×, limit cycles ○
    (`formctl.regime`), cells whose every seed meets both criteria •).

    curve: (py value, px value) pairs of the predicted μ bound, drawn when px or py is μ.
    """
    xpos, xt = _positions(list(xs))
    ypos, yt = _positions(list(ys))
    xo, yo = np.argsort(xpos, kind="stable"), np.argsort(ypos, kind="stable")
    # Grid index of a value → its column/row once sorted; point = ix·len(ys) + iy (px slowest).
    col, row = np.argsort(xo), np.argsort(yo)
    Z = np.full((len(ys), len(xs)), np.nan)
    div = np.zeros_like(Z, bool)
    cyc = np.zeros_like(Z, bool)
    ok = np.zeros_like(Z, bool)
    for _, r in agg.iterrows():
        ix, iy = divmod(int(r["point"]), len(ys))
        j, i = col[ix], row[iy]
        Z[i, j] = r[f"{metric}_mean"]
        div[i, j] = bool(r["diverged"])
        cyc[i, j] = bool(r.get("limit_cycle", False))
        ok[i, j] = bool(r["pass"])
    X = _edges(xpos[xo], log_x and xt is None)
    Y = _edges(ypos[yo], log_y and yt is None)
    style = current()
    width = style.figure_width(8.0)
    fig = Figure(figsize=(width, width * 0.85 + 0.8 if style.paper else 5.2), layout="constrained")
    ax = fig.subplots()
    finite = Z[np.isfinite(Z)]
    norm: Normalize = (
        LogNorm(finite.min(), finite.max())
        if len(finite) and (finite > 0).all() and finite.max() / finite.min() > 10
        else Normalize()
    )
    mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(Z), norm=norm, cmap="viridis_r", shading="flat")
    fig.colorbar(mesh, ax=ax, label=axis_label(metric))
    cx, cy = xpos[xo], ypos[yo]
    gx, gy = np.meshgrid(cx, cy)
    if div.any():
        ax.plot(gx[div], gy[div], "x", color=palette.DIVERGED, ms=6, mew=1.5, label="diverged")
    if cyc.any():
        ax.plot(gx[cyc], gy[cyc], "o", mfc="none", color=palette.LIMIT_CYCLE, ms=5, mew=1.2,
                label="limit cycle")  # fmt: skip
    if ok.any():
        ax.plot(gx[ok], gy[ok], ".", color="white", mec="0.3", mew=0.3, ms=5,
                label="criteria met")  # fmt: skip
    if curve and xt is None and yt is None:
        other = np.array([c[0] for c in curve])
        mu = np.array([c[1] for c in curve])
        o = np.argsort(other)
        if px == "controller.mu":
            ax.plot(mu[o], other[o], "-", color=palette.BOUND, lw=1.5, label="predicted μ bound")
        else:
            ax.plot(other[o], mu[o], "-", color=palette.BOUND, lw=1.5, label="predicted μ bound")
    for on, axis, pos, set_scale in (
        (log_x and xt is None, ax.xaxis, xpos, ax.set_xscale),
        (log_y and yt is None, ax.yaxis, ypos, ax.set_yscale),
    ):
        if on:
            set_scale("log")
            if pos.max() / pos.min() < 1000:  # a few decades: 0.005, 0.01 read better than 10^x
                axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
                axis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
                axis.set_ticks(np.unique(pos))
    if xt is not None:
        ax.set_xticks(cx, [xt[i] for i in xo])
    if yt is not None:
        ax.set_yticks(cy, [yt[i] for i in yo])
    ax.set_xlim(X[0], X[-1])
    ax.set_ylim(Y[0], Y[-1])
    ax.set_xlabel(_label(px))
    ax.set_ylabel(_label(py))
    if div.any() or cyc.any() or ok.any() or curve:
        legend([ax], 7)
    if title:
        set_title(fig, title)
    return fig


def seed_bands(
    curves: dict[str, pd.DataFrame],
    param: str,
    metric: str,
    criterion: float | None,
    log_x: bool,
    group: str | None = None,
    seeds: int = 0,
    title: str = "",
) -> Figure:
    """Mean over seeds with the p5–p95 band and the worst seed, by variant — or, for 2-D grids,
    one curve per value of ``group`` (adaptive variant)."""
    style = current()
    width = style.figure_width(8.0)
    fig = Figure(figsize=(width, width * 0.7 + 1.2 if style.paper else 4.4), layout="constrained")
    ax = fig.subplots()
    series: list[tuple[str, str, pd.DataFrame]] = []
    if group is None:
        series = [(n, palette.variant(n), curves[n]) for n in palette.in_order(curves)]
    else:
        agg = next(iter(curves.values()))
        for k, (value, g) in enumerate(agg.groupby(group, sort=True)):
            series.append(
                (
                    f"{_label(group)} = {value:g}"
                    if isinstance(value, float)
                    else f"{group} = {value!s}",
                    palette.series(k),
                    g,
                )
            )
    ticks = None
    ys = []
    for name, color, a in series:
        x, ticks = _positions(list(a[param]))
        o = np.argsort(x, kind="stable")
        mean = a[f"{metric}_mean"].to_numpy(float)[o]
        ys.append(mean)
        ax.fill_between(
            x[o],
            a[f"{metric}_p5"].to_numpy(float)[o],
            a[f"{metric}_p95"].to_numpy(float)[o],
            color=color,
            alpha=0.18,
            lw=0,
        )
        ax.plot(x[o], mean, "-", color=color, lw=1.4, label=f"{name}: mean (band p5–p95)")
        ax.plot(
            x[o],
            a[f"{metric}_worst"].to_numpy(float)[o],
            ":",
            color=color,
            lw=1.0,
            label=f"{name}: worst seed",
        )
    if criterion is not None:
        ax.axhline(criterion, color="k", ls="--", lw=0.9, label=f"criterion {criterion:g}")
    if log_x:
        ax.set_xscale("log")
        decades(ax.xaxis)
    if _positive_span(ys):
        _log_y(ax)
    if ticks is not None:
        ax.set_xticks(np.arange(len(ticks)), ticks)
    ax.set_xlabel(_label(param))
    ax.set_ylabel(axis_label(metric))
    ax.grid(alpha=0.3)
    legend([ax], 7)
    set_title(fig, (title + ", " if title else "") + f"spread over {seeds} seeds per point")
    return fig
