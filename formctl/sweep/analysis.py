"""What a sweep found: ``points.csv``, per-point aggregates, the stable interval, the best value,
the predicted bound, the figures and ``summary.json``.

Definitions (documented in docs/how-to/sweep.md):

* **per point** — the rows of one variant at one grid point, over seeds. A point is *diverged*
  when any seed diverged; its metric aggregates (mean, p5, p95, worst) use the seeds that did
  not, so a diverged run never poisons a mean. A point *passes* when every seed passes.
* **stable interval** (1-D numeric sweeps) — sorting the points by value, the longest run of
  consecutive points neither diverged nor in a limit cycle (their ``regime``, `formctl.regime`;
  a noise-driven point is stable) that contains the best point; ``{"low", "high"}`` are its end
  values. The ``pass_interval`` is the same for points meeting both criteria.
* **best** — the point with the smallest mean of the chosen metric (lower is better for every
  metric offered) among those that pass on every seed, or, when none does, among the
  non-diverged ones (`formctl.sweep.aggregate.recommended`).
* **predicted bound** — for sweeps of ``controller.mu``: `formctl.plant.mu_bound` of the base
  scenario, the smallest μ at which the discrete fast contour is stable and its noise keeps
  |Θ| inside the limit (`formctl.stability`); for sweeps of ``controller.ki`` with the integral
  law, `formctl.plant.ki_bound`, the largest stable k_i (docs/explanation/laws.md).

Everything here reads the primary variant (`primary_of`: the law's, adaptive or integral; every
point's own law's when ``controller.law`` is swept; "baseline" only if nothing else ran) unless
told otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

import formctl
from formctl.errors import InputError
from formctl.regime import REGIMES
from formctl.results import provenance
from formctl.results.schema import DEFAULT_METRIC, JUDGED, METRICS, SweepSummary, jsonable
from formctl.results.store import SUMMARY, ResultFolder
from formctl.sweep import aggregate
from formctl.sweep.bound import predicted_bound, predicted_curve
from formctl.sweep.rows import PRIMARY, VARIANT_ORDER, RowStore, cell
from formctl.sweep.spec import SweepSpec

if TYPE_CHECKING:  # pandas is imported where a frame is built: a --json sweep needs none
    import pandas as pd

__all__ = ["VARIANT_ORDER", "RowStore", "predicted_bound", "predicted_curve"]
POINTS_CSV = "points.csv"


def check_metric(metric: str) -> None:
    """Raise `InputError` unless ``metric`` is a key of `formctl.results.schema.METRICS` (every
    one of them is lower-is-better), with a did-you-mean."""
    keys = [m.key for m in METRICS if m.better == "lower"]
    if metric not in keys:
        import difflib

        hint = difflib.get_close_matches(metric, keys, n=1)
        raise InputError(
            f"--metric {metric}: unknown metric"
            + (f" (did you mean '{hint[0]}'?)" if hint else f"; one of {', '.join(keys)}")
        )


def kept_columns(spec: SweepSpec, metric: str) -> set[str]:
    """The columns of a sweep's rows the summary and the figures read (`write_results`): what
    a sweep's `RowStore` keeps; points.csv is written from the ledger (`formctl.sweep.points`)."""
    return {"point", "seed", "variant", *spec.params, *AGGREGATED, *shown_metrics(metric)}


def shown_metrics(metric: str) -> list[str]:
    """The metric, then the default one, then the metrics the paper's criteria judge
    (`formctl.results.schema.JUDGED`), each once."""
    return list(dict.fromkeys([metric, DEFAULT_METRIC, *JUDGED]))


def points_frame(rows: Sequence[dict[str, Any]], spec: SweepSpec) -> pd.DataFrame:
    """points.csv: one row per point × seed × variant, sorted; columns point, seed, variant,
    the swept fields, then the metrics in `LoopResult.summary` order. (The reference
    `RowStore.columns` is tested against; a sweep writes from its `RowStore`.)"""
    import pandas as pd

    lead = ["point", "seed", "variant", *spec.params]
    if not rows:
        return pd.DataFrame(columns=lead)
    df = pd.DataFrame([{k: cell(v) if k in spec.params else v for k, v in r.items()} for r in rows])
    rank = {v: i for i, v in enumerate(VARIANT_ORDER)}
    df["_v"] = df["variant"].map(lambda v: rank.get(v, len(rank)))
    df = df.sort_values(["point", "seed", "_v"], kind="stable").drop(columns="_v")
    rest = [c for c in df.columns if c not in lead]
    return df[lead + rest].reset_index(drop=True)


def primary_of(variants: set[str]) -> str:
    """The variant a sweep is judged by: its law's (adaptive or integral), `PRIMARY` when the
    law is swept (each point's own), the baseline when only it ran (or nothing yet: adaptive)."""
    laws = [v for v in VARIANT_ORDER if v in variants and v != "baseline"]
    if not variants:
        return "adaptive"
    return laws[0] if len(laws) == 1 else PRIMARY if laws else "baseline"


def primary_variant(df: pd.DataFrame) -> str:
    return primary_of(set(df["variant"].astype(str)) if "variant" in df else set())


def per_point(df: pd.DataFrame, spec: SweepSpec, variant: str, metric: str) -> pd.DataFrame:
    """One row per finished point of ``variant``: ``point``, the swept values (as given),
    ``runs``, ``diverged`` (any seed), ``limit_cycle`` (any seed cycles, none diverged),
    ``regime`` (the worst seed's: `formctl.regime`), ``pass`` (all seeds), and for each shown
    metric its
    ``_mean``/``_p5``/``_p95``/``_worst`` over the non-diverged seeds (NaN when none)."""
    import pandas as pd

    if not len(df):
        sub = df
    else:
        sub = (
            df[df["variant"] != "baseline"] if variant == PRIMARY else df[df["variant"] == variant]
        )
    if sub.empty:
        return pd.DataFrame(columns=["point", *spec.params, "runs", "diverged", "pass"])
    point = sub["point"].astype(int)
    diverged = sub["diverged"].astype(bool)
    by = diverged.groupby(point, sort=True)
    out = pd.DataFrame({"runs": by.size(), "diverged": by.any()})
    col = sub["regime"].to_numpy() if "regime" in sub else None
    rank = pd.Series(aggregate.regime_ranks(col, diverged.to_numpy()), index=sub.index)
    worst = rank.groupby(point, sort=True).max()
    out["limit_cycle"] = worst == REGIMES.index("limit_cycle")
    out["regime"] = [REGIMES[k] for k in worst.tolist()]
    passed = sub["pass"].astype(bool).groupby(point, sort=True).all()
    out["pass"] = passed & (out["runs"] == len(spec.seeds))
    for c in shown_metrics(metric):
        x = pd.to_numeric(sub[c], errors="coerce").where(~diverged) if c in sub else None
        if x is None:
            out[[f"{c}_{k}" for k in ("mean", "p5", "p95", "worst")]] = np.nan
            continue
        g = x.groupby(point, sort=True)
        out[f"{c}_mean"] = g.mean()
        out[f"{c}_p5"] = g.quantile(0.05)
        out[f"{c}_p95"] = g.quantile(0.95)
        out[f"{c}_worst"] = g.max()
    out = pd.concat([swept_values(spec, out.index.to_numpy()), out], axis=1)
    out.insert(0, "point", out.index.to_numpy())
    return out.reset_index(drop=True)


def swept_columns(spec: SweepSpec, points: np.ndarray) -> dict[str, list[Any]]:
    """The swept values of ``points`` (grid indices), one list per parameter, without listing
    the grid's every point as dicts."""
    cols: dict[str, list[Any]] = {}
    stride = 1
    for a in reversed(spec.axes):
        k = (np.asarray(points, np.int64) // stride) % len(a.values)
        cols[a.param] = [a.values[j] for j in k.tolist()]
        stride *= len(a.values)
    return {p: cols[p] for p in spec.params}


def swept_values(spec: SweepSpec, points: np.ndarray) -> pd.DataFrame:
    """`swept_columns` as a frame indexed by point."""
    import pandas as pd

    return pd.DataFrame(swept_columns(spec, points), index=points)


#: The columns of `per_point` reads.
AGGREGATED = ("diverged", "pass", "regime")


def numeric_axis(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def log_axis(param: str, values: Sequence[Any]) -> bool:
    """Log scale for μ, and for positive values spread over a factor ≥ 4 that are closer to
    evenly spaced in log than in linear terms (0.005, 0.01, 0.02, 0.04)."""
    if not numeric_axis(values) or len(values) < 2 or min(values) <= 0:
        return False
    v = np.unique(np.asarray(values, float))
    ratio = v[-1] / v[0]
    if param == "controller.mu" and ratio > 3:
        return True
    if len(v) < 3 or ratio < 4:
        return False
    lin, log = np.diff(v), np.diff(np.log(v))
    return bool(np.std(log) / np.mean(log) < np.std(lin) / np.mean(lin))


def _run_around(ok: np.ndarray, anchor: int) -> tuple[int, int]:
    lo = hi = anchor
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ok) - 1 and ok[hi + 1]:
        hi += 1
    return lo, hi


def best_point(agg: pd.DataFrame, metric: str, require_pass: bool = False) -> int | None:
    """Row index (in ``agg``) of the non-diverged point with the lowest mean metric."""
    if agg.empty:
        return None
    score = agg[f"{metric}_mean"].where(~agg["diverged"])
    if require_pass:
        score = score.where(agg["pass"])
    if score.notna().sum() == 0:
        return None
    return int(cast(int, score.idxmin()))


def interval(agg: pd.DataFrame, param: str, metric: str, by: str) -> dict[str, float] | None:
    """1-D: the run of consecutive points (in value order) that are ``by`` ("stable" or "pass")
    around the best such point → {"low", "high"}; None when there is none or values are not
    numbers."""
    if agg.empty or not numeric_axis(list(agg[param])):
        return None
    a = agg.sort_values(param, kind="stable").reset_index(drop=True)
    if by == "stable":
        ok = (~(a["diverged"] | a.get("limit_cycle", False))).to_numpy(bool)
    else:
        ok = a["pass"].to_numpy(bool)
    anchor = best_point(a, metric, require_pass=by == "pass")
    if anchor is None:
        return None
    lo, hi = _run_around(ok, anchor)
    v = a[param].to_numpy(float)
    return {"low": float(v[lo]), "high": float(v[hi])}


def grid_edges(agg: pd.DataFrame, param: str, stable: dict[str, float] | None) -> dict[str, bool]:
    """Whether the stable interval reaches the grid's ends (its true end lies beyond the grid)."""
    if stable is None or agg.empty:
        return {"low": False, "high": False}
    v = agg[param].astype(float)
    return {"low": bool(stable["low"] <= v.min()), "high": bool(stable["high"] >= v.max())}


def summary_head(
    folder: ResultFolder,
    spec: SweepSpec,
    created: str,
    status: str,
    baseline: bool,
    started: str | None = None,
) -> dict[str, Any]:
    """The fields every sweep's summary.json opens with (grid and edge sweeps alike): what ran,
    where, when, and its provenance."""
    return {
        "formctl": formctl.__version__,
        "sweep_dir": str(folder.path),
        "scenario": spec.base.name,
        **spec.named,
        "created": created,
        "status": status,
        "params": spec.params,
        "grid": spec.grid,
        "points": spec.points,
        "seeds": len(spec.seeds),
        "baseline": baseline,
        "fingerprint": spec.fingerprint,
        "provenance": provenance.collect(started or created, spec.source.get("file")),
    }


def write_results(
    folder: ResultFolder,
    spec: SweepSpec,
    rows: RowStore,
    status: str,
    created: str,
    metric: str = DEFAULT_METRIC,
    plots: bool = True,
    units_done: int = 0,
    units_total: int = 0,
    error: str | None = None,
    started: str | None = None,
) -> dict[str, Any]:
    """Write the figures (when ``plots``) and summary.json (last; points.csv is written before,
    from the ledger: `formctl.sweep.points`); return the summary. ``started``: when this
    process began the sweep (a resume's own start; default ``created``), for the provenance.
    ``rows``: every row, shared ones included; the aggregates read only the columns they need
    of one variant (`RowStore.frame`, `kept_columns`)."""
    variants = rows.variants()
    variant = primary_of(variants)
    metrics = shown_metrics(metric)
    cols = rows.arrays(variant, [*AGGREGATED, *metrics]) if len(rows) else {"point": np.zeros(0)}
    stats = aggregate.point_stats(cols, {}, len(spec.seeds), metrics)
    stats.values = swept_columns(spec, stats.point)
    one_d = len(spec.params) == 1
    param = spec.params[0]
    stable = aggregate.interval(stats, param, metric, "stable") if one_d else None
    passing = aggregate.interval(stats, param, metric, "pass") if one_d else None
    bound = predicted_bound(spec)
    i_best = aggregate.recommended(stats, metric)
    best = None
    if i_best is not None:
        best = {p: jsonable(stats.values[p][i_best]) for p in spec.params}
        for c in metrics:
            best[c] = jsonable(float(stats.mean[c][i_best]))
        best["pass"] = bool(stats.passed[i_best])
    written: list[str] = []
    if plots and len(stats):
        agg = per_point(rows.frame(variant, [*AGGREGATED, *metrics]), spec, variant, metric)
        written = _figures(folder, spec, rows, agg, metric, stable, passing, bound, variant)
    summary: dict[str, Any] = {
        **summary_head(folder, spec, created, status, spec.baseline, started),
        "runs_done": units_done,
        "runs_total": units_total,
        "variant": variant,
        "diverged": int(stats.diverged.sum()),
        "limit_cycles": int(stats.limit_cycle.sum()),
        "regimes": {r: stats.regime.count(r) for r in REGIMES},
        "point_regimes": stats.regime,
        "metric": metric,
        "criteria": spec.base.criteria.model_dump(),
        "stable_interval": stable,
        "stable_at_grid_edge": aggregate.grid_edges(stats, param, stable) if stable else None,
        "pass_interval": passing,
        "predicted_bound": bound,
        "best": best,
        "plots": written,
    }
    if error:
        summary["error"] = error
    summary = SweepSummary.model_validate(summary).document()
    folder.write_json(SUMMARY, summary)
    return summary


def _figures(
    folder: ResultFolder,
    spec: SweepSpec,
    rows: RowStore,
    agg: pd.DataFrame,
    metric: str,
    stable: dict[str, float] | None,
    passing: dict[str, float] | None,
    bound: dict[str, float | None] | None,
    variant: str = "adaptive",
) -> list[str]:
    from formctl.figures import sweep as sweep_plots  # matplotlib only when figures are wanted
    from formctl.figures.style import save

    crit = spec.base.criteria.model_dump()
    criteria = {m: float(crit[c]) for m, c in JUDGED.items()}
    curves = {variant: agg}
    variants = rows.variants()
    if spec.baseline and "baseline" in variants and variant != "baseline":
        needed = [*AGGREGATED, *shown_metrics(metric)]
        curves["baseline"] = per_point(rows.frame("baseline", needed), spec, "baseline", metric)
    one = len(spec.params) == 1  # a curve per variant; a heat map shows ``variant`` alone
    shown, drawn = (shown_metrics(metric), list(curves)) if one else ([metric], [variant])
    title = sweep_plots.title_of(spec.base.name, shown, spec.params, drawn)
    written: list[str] = []
    if len(spec.params) == 1:
        p = spec.params[0]
        fig = sweep_plots.sweep_line(
            curves,
            p,
            shown_metrics(metric),
            criteria,
            stable,
            passing,
            None if bound is None else bound.get(p),
            log_axis(p, spec.grid[p]),
            title,
        )
        written += save(folder, "sweep.png", fig)
    elif len(spec.params) == 2:
        px, py = spec.params
        fig = sweep_plots.heatmap(
            agg,
            px,
            py,
            spec.grid[px],
            spec.grid[py],
            metric,
            log_axis(px, spec.grid[px]),
            log_axis(py, spec.grid[py]),
            predicted_curve(spec),
            title,
        )
        written += save(folder, "sweep.png", fig)
    if len(spec.seeds) > 1:
        p = spec.params[0]
        group = spec.params[1] if len(spec.params) == 2 else None
        fig = sweep_plots.seed_bands(
            curves if group is None else {variant: agg},
            p,
            metric,
            criteria.get(metric),
            log_axis(p, spec.grid[p]),
            group,
            len(spec.seeds),
            title,
        )
        written += save(folder, "seeds.png", fig)
    return written
