"""A sweep's section of the report (grid, counts, intervals, best point, plots, points) and the
texts the index shows of a sweep."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from formctl.report.doc import Block, Content, Details, Heading, Mono, Para, Section, Table
from formctl.report.read.entries import HEADLINE, SweepEntry, variant_verdict
from formctl.report.read.files import variant_row
from formctl.report.sections.drawn import drawn_key, kept_in
from formctl.report.sections.text import (
    criteria_text,
    fmt,
    label_paras,
    links,
    provenance_block,
    sweep_badge,
)
from formctl.report.sections.thumbs import figure
from formctl.results.schema import JUDGED, metric

#: At most this many points are listed in a sweep's points table.
MAX_POINT_ROWS = 60
#: How the index's "best" column names the `HEADLINE` metrics.
SHORT = {"path_deviation_max_m": "path dev.", "formation_error_max_pct": "form. err."}


def grid_text(s: SweepEntry) -> str:
    """``controller.mu: 6 values 0.001 … 0.5`` (all values when there are at most four)."""
    parts = []
    for p in s.params:
        values = s.grid.get(p, [])
        if len(values) > 4:
            parts.append(f"{p}: {len(values)} values {fmt(values[0])} … {fmt(values[-1])}")
        else:
            parts.append(f"{p}: {', '.join(fmt(v) for v in values) or '?'}")
    return "; ".join(parts) or "—"


def interval_text(s: SweepEntry, key: str = "stable_interval") -> str:
    """``0.01 ≤ controller.mu ≤ 0.5`` of the stable (or ``pass_interval``) interval."""
    si = getattr(s, key)
    if si is None:
        return "none found" if s.stated(key) or key in s.computed else "—"
    p = s.params[0] if len(s.params) == 1 else "point"
    tail = " (from points.csv)" if key in s.computed else ""
    return f"{fmt(si.get('low'))} ≤ {p} ≤ {fmt(si.get('high'))}{tail}"


def best_text(s: SweepEntry) -> str:
    """The best point and its `HEADLINE` metrics."""
    if not s.best:
        return "—"
    parts = [f"{p} = {fmt(s.best.get(p))}" for p in s.params if p in s.best]
    parts += [f"{SHORT[k]} {metric(k).fmt(s.best[k])}" for k in HEADLINE if k in s.best]
    return ", ".join(parts) + (" (from points.csv)" if "best" in s.computed else "")


def _points_table(s: SweepEntry) -> list[Block]:
    """One row per swept point: per variant, seeds passing / diverged and the median metric."""
    df = s.points
    if df is None or df.empty or "variant" not in df:
        return []
    keys = [p for p in s.params if p in df] or (["point"] if "point" in df else [])
    if not keys:
        return []
    name = s.metric if s.metric in df else None
    laws = ("adaptive", "integral", "baseline")
    variants = [v for v in laws if v in set(df["variant"].astype(str))]
    cells: dict[tuple[Any, ...], dict[str, list[Content]]] = {}
    for key, g in df.groupby([*keys, "variant"], sort=True, dropna=False):
        *vals, variant = key if isinstance(key, tuple) else (key,)
        verdicts = [variant_verdict(variant_row(r), s.criteria) for r in g.to_dict("records")]
        m = pd.to_numeric(g[name], errors="coerce") if name else None
        cells.setdefault(tuple(vals), {})[str(variant)] = [
            f"{verdicts.count('PASS')}/{len(g)}",
            f"{verdicts.count('DIVERGED')}/{len(g)}",
            fmt(float(m.median())) if m is not None and m.notna().any() else "—",
        ]
    rows: list[list[Content]] = []
    for point, per in cells.items():
        row: list[Content] = [fmt(v) for v in point]
        for v in variants:
            row += per.get(v, ["—", "—", "—"])
        rows.append(row)
    header = list(keys)
    for v in variants:
        tag = {"adaptive": "with Θ", "integral": "integral"}.get(v, "without Θ")
        header += [f"{tag}: pass", f"{tag}: diverged", f"{tag}: {name or 'metric'} (median)"]
    shown = rows[:MAX_POINT_ROWS]
    table = Table(header, shown, numeric=set(range(len(header))))
    blocks: list[Block] = [table]
    if len(rows) > len(shown):
        blocks.append(Para(f"… {len(rows) - len(shown)} more points in points.csv.", "muted"))
    return [Details(f"Points ({len(rows)}; seeds passing and diverged per variant)", blocks)]


def _sweep_figures(s: SweepEntry, linked: bool, out_dir: Path) -> list[Block]:
    blocks: list[Block] = []
    captions = {
        "sweep.png": f"{s.metric} against {', '.join(s.params) or 'the swept parameter'}",
        "seeds.png": "spread over seeds",
    }
    for name, p in s.plots.items():
        if not name.endswith(".png"):  # the PDF or SVG copies of --style paper / --figures
            continue
        png = p.read_bytes()
        blocks.append(figure(f"{s.anchor}-{name}", png, captions.get(name, name), p, linked))
    if "sweep.png" in s.plots:
        return blocks
    if s.points is None or not s.params or not all(p in s.points for p in s.params):
        blocks.append(
            Para("No sweep.png, and no points.csv with the swept columns to draw one from.", "note")
        )
        return blocks
    from formctl.figures.compare import png_bytes, sweep_curve

    crit = s.criteria.get(JUDGED[s.metric]) if s.metric in JUDGED else None
    title = f"{s.label}: {metric(s.metric).label} against {' × '.join(s.params)}"
    name = f"{s.anchor}-sweep-regenerated.png"
    inputs = {"params": s.params, "metric": s.metric, "criterion": crit, "title": title}
    key = drawn_key(s.path, ("points.csv",), inputs)
    drawn = kept_in(out_dir).drawn(name, key)
    if drawn is None:
        drawn = png_bytes(sweep_curve(s.points, s.params, s.metric, crit, title))
    caption = (
        f"{s.metric} against {', '.join(s.params)} — drawn by the report "
        "from points.csv (the sweep wrote no sweep.png)"
    )
    blocks.insert(0, figure(name, drawn, caption, None, linked, key))
    return blocks


def sweep_section(s: SweepEntry, out_dir: Path, linked: bool = True) -> Section:
    """One sweep: grid, stable interval, predicted bound, best value, plots, points
    (``linked``: as `formctl.report.sections.run.run_section`)."""
    when = s.created.strftime("%Y-%m-%d %H:%M:%S") if s.created else "date unknown"
    head: list[Content] = [sweep_badge(s), f"  {when} · scenario {s.scenario}"]
    blocks: list[Block] = [Heading(3, f"Sweep {s.name}"), Para(head)]
    if s.summary is not None:
        blocks += label_paras(s.summary.name, s.summary.tags, s.summary.note)
    if s.reason:
        blocks.append(Para(f"{s.state.capitalize()}: {s.reason}.", "note"))
    for n in s.notes:
        blocks.append(Para(n, "muted"))
    pb = s.predicted_bound
    facts: list[list[Content]] = [
        ["grid", grid_text(s)],
        ["seeds", ", ".join(fmt(x) for x in s.seeds) or fmt(s.n_seeds)],
        ["baseline included", fmt(s.spec.get("baseline")) if "baseline" in s.spec else "—"],
        ["points", fmt(s.n_points)],
        ["points passing in every seed (with Θ)", fmt(s.n_pass)],
        ["points with a diverged seed", fmt(s.n_diverged)],
        ["metric", Mono(s.metric)],
        ["criteria", criteria_text(s.criteria, named=True)],
        ["stable interval (no seed diverged)", interval_text(s)],
        ["criteria met", interval_text(s, "pass_interval")],
        ["predicted bound", ", ".join(f"{k} = {fmt(v)}" for k, v in pb.items()) if pb else "—"],
        ["best", best_text(s)],
    ]
    if s.spec.get("fingerprint"):
        facts.append(["fingerprint", Mono(str(s.spec["fingerprint"]))])
    blocks.append(Table([], facts, css="facts"))
    blocks += _sweep_figures(s, linked, out_dir)
    blocks += _points_table(s)
    made_by = provenance_block(s.summary.provenance if s.summary is not None else None)
    if made_by is not None:
        blocks.append(made_by)
    if s.files:
        blocks.append(links(s.path, s.files, out_dir, linked))
    return Section(s.anchor, blocks)
