"""Reading one ``formctl sweep`` folder into a `SweepEntry`.

What ``summary.json`` (validated as `SweepSummary`) gives is taken as is; what it lacks — the
counts, the best point, the stable interval of a one-parameter sweep — is computed from
``points.csv`` (or, for an unfinished sweep, the finished batches of ``ledger.jsonl``), and
``computed`` says so. A summary.json that does not validate makes a finished sweep unreadable.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from formctl.report.read.entries import HEADLINE, SweepEntry, Variant, variant_verdict
from formctl.report.read.files import (
    STAMP,
    created_time,
    csv_file,
    is_readable,
    json_file,
    ledger_rows,
    present,
    stamp_time,
    validated,
    variant_row,
    yaml_file,
)
from formctl.results.schema import SweepSummary, default_criteria, jsonable
from formctl.results.store import INCOMPLETE, SUMMARY

#: The data files of a sweep folder the report links to, in this order.
SWEEP_DATA = ("points.csv", "ledger.jsonl", "sweep.yaml", "summary.json")


def _adaptive_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The rows of each point's law (adaptive or integral, every variant but the baseline:
    `formctl.sweep.rows.PRIMARY`; all rows when the table has no ``variant``)."""
    if "variant" not in df:
        return df
    v = df["variant"].astype(str)
    return df[v.isin(["adaptive", "integral"])]


def _variants(d: pd.DataFrame) -> list[Variant]:
    return [variant_row(r) for r in d.to_dict("records")]


def _points_counts(e: SweepEntry) -> None:
    """n_points, n_diverged, n_pass from points.csv: a point passes when its law's variant
    passes in every seed (recomputed against the sweep's criteria), diverges if any seed did."""
    df = e.points
    if df is None or df.empty:
        return
    keys = ["point"] if "point" in df else [p for p in e.params if p in df]
    d = _adaptive_rows(df)
    if d.empty:
        d = df
    rows = _variants(d)
    passed = [variant_verdict(v, e.criteria) == "PASS" for v in rows]
    diverged = [bool(v["diverged"]) for v in rows]
    if not keys:
        e.n_points, e.n_pass, e.n_diverged = len(d), sum(passed), sum(diverged)
        return
    g = d[keys].assign(_p=passed, _d=diverged)
    agg = g.groupby(keys, dropna=False).agg(p=("_p", "all"), d=("_d", "any"))
    e.n_points, e.n_pass, e.n_diverged = len(agg), int(agg["p"].sum()), int(agg["d"].sum())


def _best(e: SweepEntry, ok: pd.DataFrame) -> None:
    """The point with the smallest median of the metric over its non-diverged seeds."""
    med = ok.groupby(e.params)["_m"].median().sort_values()
    key = med.index[0] if len(e.params) > 1 else (med.index[0],)
    rows = ok[(ok[e.params] == pd.Series(key, index=e.params)).all(axis=1)]
    best: dict[str, Any] = dict(zip(e.params, key, strict=True))
    for m in HEADLINE:
        if m in rows:
            best[m] = jsonable(float(pd.to_numeric(rows[m], errors="coerce").median()))
    e.best = best
    e.computed.append("best")


def _stable_interval(e: SweepEntry, d: pd.DataFrame, div: pd.Series) -> None:
    """The longest run of consecutive swept values without a diverged seed."""
    p = e.params[0]
    try:
        values = sorted({float(v) for v in d[p]})
    except (TypeError, ValueError):
        return
    bad = {float(v) for v in d[div][p]}
    run: list[float] = []
    best_run: list[float] = []
    for v in values:
        run = [*run, v] if v not in bad else []
        if len(run) > len(best_run):
            best_run = run
    e.stable_interval = {"low": best_run[0], "high": best_run[-1]} if best_run else None
    e.computed.append("stable_interval")


def _sweep_fallbacks(e: SweepEntry) -> None:
    """stable_interval and best from points.csv when summary.json does not give them."""
    df = e.points
    if df is None or df.empty or not e.params or not all(p in df for p in e.params):
        return
    d = _adaptive_rows(df)
    if d.empty:
        return
    div = pd.Series([bool(v["diverged"]) for v in _variants(d)], index=d.index, dtype=bool)
    if not e.stated("best") and e.metric in d:
        ok = (
            d[~div]
            .assign(_m=pd.to_numeric(d[~div][e.metric], errors="coerce"))
            .dropna(subset=["_m"])
        )
        if len(ok):
            _best(e, ok)
    if not e.stated("stable_interval") and len(e.params) == 1:
        _stable_interval(e, d, div)


def _from_summary(e: SweepEntry, s: SweepSummary, path: Path) -> None:
    """The sweep's facts from its summary.json (an empty `SweepSummary` when it has none),
    then sweep.yaml."""
    base = e.spec.get("base") if isinstance(e.spec.get("base"), dict) else {}
    e.scenario = str(s.scenario or (base or {}).get("name") or e.label)
    e.created = created_time(s.created, path) or e.created
    grid = s.grid or e.spec.get("grid") or {}
    e.grid = (
        {str(k): list(v) if isinstance(v, list) else [v] for k, v in grid.items()}
        if isinstance(grid, dict)
        else {}
    )
    e.params = list(s.params) or list(e.grid)
    listed_seeds = [x for x in (e.spec.get("seeds"), s.seeds) if isinstance(x, list)]
    e.seeds = list(listed_seeds[0]) if listed_seeds else []
    e.n_seeds = len(e.seeds) if listed_seeds else s.seeds if isinstance(s.seeds, int) else None
    e.metric = s.metric
    crit = s.criteria or (base or {}).get("criteria")
    e.criteria = {**default_criteria(), **(crit if isinstance(crit, dict) else {})}
    e.stable_interval, e.pass_interval = s.stable_interval, s.pass_interval
    e.predicted_bound, e.best = s.predicted_bound, s.best
    for name in [*s.plots, "sweep.png", "seeds.png"]:
        if is_readable(path / name):
            e.plots[name] = path / name
        elif name in s.plots:
            e.notes.append(f"{name} is listed in summary.json but missing")


def read_sweep(path: Path) -> SweepEntry:
    """Read one sweep folder, tolerating missing plots and fields (the reason is noted)."""
    label = path.parent.name if STAMP.match(path.name) else path.name
    e = SweepEntry(kind="sweep", path=path, label=label, created=stamp_time(path.name))
    incomplete = present(path / INCOMPLETE)
    spec, _, why_spec = yaml_file(path / "sweep.yaml")
    doc, why_sum = json_file(path / SUMMARY)
    summary, invalid = validated(doc, SweepSummary) if doc is not None else (None, "")
    if invalid and not incomplete:
        e.state, e.reason = "unreadable", invalid
        return e
    points, why_pts = csv_file(path / "points.csv")
    ledger, batches = ledger_rows(path / "ledger.jsonl")
    if points is None and ledger:  # an unfinished sweep: the rows finished so far
        points = pd.DataFrame(ledger)
        e.computed.append("points")
    e.spec, e.summary, e.points = spec or {}, summary, points
    why_sum = why_sum or invalid
    for why, f in ((why_spec, "sweep.yaml"), (why_sum, SUMMARY), (why_pts, "points.csv")):
        if why and (present(path / f) or not incomplete):
            e.notes.append(why)
    s = summary or SweepSummary()
    _from_summary(e, s, path)
    e.files = [f for f in SWEEP_DATA if is_readable(path / f)]
    _points_counts(e)
    if e.n_points is None:  # no points.csv: what summary.json says
        e.n_points, e.n_diverged = s.points, s.diverged
    _sweep_fallbacks(e)
    if incomplete:
        e.state = "incomplete"
        e.reason = "not finished: running, interrupted or crashed (INCOMPLETE marker)"
        if "points" in e.computed:
            e.notes.append(
                f"no points.csv yet: {batches} finished batches ({len(ledger)} rows) "
                "read from ledger.jsonl; counts and plots cover those only"
            )
    elif summary is not None and summary.status == "interrupted":
        e.state, e.reason = "interrupted", "stopped before every point was evaluated"
    elif summary is None and points is None:
        e.state = "unreadable"
        e.reason = "; ".join(w for w in (why_sum, why_pts) if w)
    elif summary is None:
        e.notes.append("summary.json missing: counts and best value computed from points.csv")
    return e
