"""The figure of an edge search (`formctl.sweep.edge`): ``edge.png``.

* With other swept parameters: the **edge curve** — the edge value (log axis when the search is
  geometric) against the first other parameter, its bracket as an error bar, one line per
  combination of the remaining ones, and beside each the predicted bound
  (`formctl.sweep.analysis.predicted_bound` of that point's scenario, whatever it accounts for)
  dashed in the same colour.
* Without: the runs the search evaluated, the chosen metric against the edge parameter,
  diverged runs ×, each edge with its bracket shaded, and the predicted bound dotted.

Like the other figures, a `matplotlib.figure.Figure` (no pyplot, never shown).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from formctl.figures import palette
from formctl.figures.sweep import _label, _log_y
from formctl.results.schema import metric as metric_row


def edge_curve(
    found: Sequence[dict[str, Any]],
    params: Sequence[str],
    grid: dict[str, list[Any]],
    param: str,
    runs: pd.DataFrame,
    metric: str,
    title: str,
) -> Figure:
    """found: summary.json's ``edges`` entries (one per point); params/grid: the other swept
    parameters; param: the edge parameter; runs: points.csv of the search."""
    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    ax = fig.add_subplot()
    positive = bool((runs[param] > 0).all()) if len(runs) else True
    if not params:
        _runs_panel(ax, found[0], param, runs, metric, positive)
    else:
        _curve_panel(ax, found, params, grid, param, positive)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def _curve_panel(
    ax: Any,
    found: Sequence[dict[str, Any]],
    params: Sequence[str],
    grid: dict[str, list[Any]],
    param: str,
    positive: bool,
) -> None:
    x_param, rest = params[0], list(params[1:])
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for f in found:
        groups.setdefault(tuple(f[p] for p in rest), []).append(f)
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in grid[x_param])
    for k, (key, entries) in enumerate(groups.items()):
        color = palette.series(k)
        name = ", ".join(f"{_label(p)} = {v}" for p, v in zip(rest, key, strict=True))
        xs, ys, lo, hi, pred_x, pred_y = [], [], [], [], [], []
        for i, f in enumerate(entries):
            x = float(f[x_param]) if numeric else float(i)
            if f.get("predicted") is not None:
                pred_x.append(x)
                pred_y.append(float(f["predicted"]))
            for e in f["edges"][:1]:  # the lowest edge: the stability edge of μ
                xs.append(x)
                ys.append(e["value"])
                lo.append(e["value"] - e["bracket"]["low"])
                hi.append(e["bracket"]["high"] - e["value"])
        ax.errorbar(
            xs, ys, yerr=[lo, hi], color=color, marker="o", ms=4, capsize=3,
            label=f"edge{' — ' + name if name else ''}",
        )  # fmt: skip
        if pred_x:
            ax.plot(
                pred_x, pred_y, color="black" if len(groups) == 1 else color, ls="--", lw=1.0,
                marker="x", ms=7, zorder=3, label=f"predicted bound{' — ' + name if name else ''}",
            )  # fmt: skip
    if not numeric:
        ax.set_xticks(range(len(grid[x_param])), [str(v) for v in grid[x_param]])
    if positive:
        _log_y(ax)
    ax.set_xlabel(_label(x_param))
    ax.set_ylabel(f"edge of {_label(param)}")
    ax.legend(fontsize=8)


def _runs_panel(
    ax: Any, found: dict[str, Any], param: str, runs: pd.DataFrame, metric: str, positive: bool
) -> None:
    row = metric_row(metric)
    diverged = runs["diverged"].astype(bool).to_numpy() if len(runs) else np.zeros(0, bool)
    x = runs[param].to_numpy(float) if len(runs) else np.zeros(0)
    y = pd.to_numeric(runs[metric], errors="coerce").to_numpy(float) if len(runs) else x
    ax.plot(x[~diverged], y[~diverged], "o", color=palette.series(0), ms=4, label="evaluated")
    finite = y[np.isfinite(y)]
    floor = float(finite.min()) if finite.size else 1.0
    if diverged.any():
        ax.plot(
            x[diverged],
            np.full(diverged.sum(), floor),
            "x",
            color=palette.DIVERGED,
            label="diverged",
        )
    for k, e in enumerate(found["edges"]):
        ax.axvspan(e["bracket"]["low"], e["bracket"]["high"], color=palette.STABLE, alpha=0.25)
        ax.axvline(e["value"], color=palette.STABLE, lw=1.2, label="edge" if k == 0 else None)
    if found.get("predicted") is not None:
        ax.axvline(float(found["predicted"]), color=palette.BOUND, ls=":", label="predicted bound")
    if positive:
        ax.set_xscale("log")
    if finite.size and finite.min() > 0:
        _log_y(ax)
    ax.set_xlabel(_label(param))
    ax.set_ylabel(row.axis)
    ax.legend(fontsize=8)
