"""What `formctl sweep` prints: its progress, the table of a short 1-D sweep, the summary lines
(stable range, predicted bound, criteria met, best point) and an edge search's lines, or the
summary as JSON. Only `formctl.cli.sweep` uses it; the numbers come from the sweep's
``summary.json`` and ``points.csv`` (`formctl.sweep.analysis`)."""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from formctl.cli.common import err, out
from formctl.cli.verbosity import result
from formctl.results.schema import jsonable
from formctl.results.schema import metric as metric_row
from formctl.sweep import analysis as sweep_analysis
from formctl.sweep.grid import short_name
from formctl.sweep.run import SweepOutcome
from formctl.sweep.spec import SweepSpec

TABLE_MAX = 45  # 1-D sweeps with at most this many points print a table
EDGE_LINES_SHOWN = 10  # of an edge search with more points, the first and last this many
LINE_EVERY_S = 2.0  # off a terminal, progress lines at most this often [s]
#: Narrow column names for the criteria metrics (the schema's label otherwise).
SHORT = {"path_deviation_max_m": "path max", "formation_error_max_pct": "form. max"}


class SweepProgress:
    """Progress: a rich bar on a terminal; otherwise (a log, CI) a plain line at most every
    `LINE_EVERY_S` seconds, and the last one."""

    def __init__(self, label: str, enabled: bool = True):
        self.label = label
        self.enabled = enabled
        self.bar: Progress | None = None
        self.start = time.monotonic()
        self.first: float | None = None
        self.last_line = -1.0
        self.last_time = -math.inf

    def __enter__(self) -> SweepProgress:
        if self.enabled and err.is_terminal:
            self.bar = Progress(
                TextColumn(f"sweep {self.label}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("points"),
                TextColumn("{task.fields[rate]}"),
                TimeRemainingColumn(),
                console=err,
                transient=True,
            )
            self.bar.__enter__()
            self.task = self.bar.add_task("sweep", total=None, rate="")
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def __call__(self, done: float, total: int) -> None:
        if self.first is None:
            self.first, self.start = done, time.monotonic()
        elapsed = time.monotonic() - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        if self.bar is not None:
            self.bar.update(self.task, completed=done, total=total, rate=f"{rate:.1f}/s")
            return
        if not self.enabled or done != int(done) or done <= max(self.last_line, self.first):
            return
        now = time.monotonic()
        if done < total and now - self.last_time < LINE_EVERY_S:
            return
        self.last_line, self.last_time = done, now
        eta = (total - done) / rate if rate > 0 else float("nan")
        eta_text = f", ETA {eta:.0f} s" if rate > 0 and done < total else ""
        err.print(
            f"sweep {self.label}: {int(done)}/{total} points ({100 * done / max(total, 1):.0f} %), "
            f"{rate:.1f} points/s{eta_text}",
            markup=False,
        )


def _fmt(value: Any) -> str:
    """A table cell: a float to 3 significant digits (its unit is in the column header), other
    values as they are, "—" for none."""
    if value is None or (isinstance(value, float) and value != value):
        return "—"
    if isinstance(value, float):
        return f"{value:.3g}"
    return f"{value}"


def _header(key: str) -> str:
    """Column header of a metric: its short or schema label and its schema unit."""
    row = metric_row(key)
    return f"{SHORT.get(key, row.label)} [{row.unit}]"


def _table(outcome: SweepOutcome, spec: SweepSpec, metric: str) -> Table | None:
    """value | adaptive metrics | verdict | baseline metrics, for short 1-D sweeps."""
    if len(spec.params) != 1 or spec.points > TABLE_MAX:
        return None
    import pandas as pd

    df = pd.read_csv(outcome.folder / sweep_analysis.POINTS_CSV)
    if df.empty:
        return None
    param = spec.params[0]
    cols = sweep_analysis.shown_metrics(metric)
    names = [v for v in sweep_analysis.VARIANT_ORDER if (df["variant"] == v).any()]
    aggs = {n: sweep_analysis.per_point(df, spec, n, metric).set_index("point") for n in names}
    table = Table(
        title=f"{spec.base.name} — steady regime t ≥ {spec.base.time.settle:g} s"
        + (f", mean of {len(spec.seeds)} seeds" if len(spec.seeds) > 1 else "")
    )
    table.add_column(short_name(param), justify="right")
    for n in names:
        for c in cols:
            prefix = "" if n == names[0] else f"{n} "
            table.add_column(prefix + _header(c), justify="right")
        if n == names[0]:
            table.add_column(f"{n}", no_wrap=True)
    first = aggs[names[0]]
    for point in first.index:
        cells = [_fmt(first.loc[point, param])]
        for n in names:
            a = aggs[n]
            if point not in a.index:
                cells += ["—"] * (len(cols) + (n == names[0]))
                continue
            r = a.loc[point]
            cells += [_fmt(r[f"{c}_mean"]) for c in cols]
            if n != names[0]:
                continue
            if r["diverged"]:
                at = df[(df["point"] == point) & (df["variant"] == n)]["diverged_at_s"].min()
                cells.append(f"diverged {at:.2f} s")
            else:
                cells.append("PASS" if r["pass"] else "FAIL")
        table.add_row(*cells)
    return table


def _interval_text(iv: dict[str, float] | None, param: str, edge: dict[str, bool] | None) -> str:
    if iv is None:
        return "none"
    text = f"{iv['low']:.4g} ≤ {param} ≤ {iv['high']:.4g}"
    ends = [w for w in ("low", "high") if edge and edge.get(w)]
    if ends:
        text += f" (reaches the grid's {' and '.join(ends)} end)"
    return text


def _bound_text(bound: float | None, param: str) -> str:
    if bound is None:
        return "none: the disturbance's peak |m| leaves |Θ| no room inside controller.theta_limit"
    if param == "controller.ki":  # the integral law's edge is an upper one
        return f"{param} ≤ {bound:.4g}"
    return f"{param} ≥ {bound:.4g}"


def _report(outcome: SweepOutcome, spec: SweepSpec) -> None:
    s = outcome.summary
    metric = s["metric"]
    table = _table(outcome, spec, metric)
    if table is not None:
        out.print(table)
    law = "each law" if "controller.law" in spec.params else spec.base.controller.law
    variants = f"{law} + baseline" if spec.baseline else f"{law} only"
    seeds = len(spec.seeds)
    out.print(
        f"{spec.base.name} — {' × '.join(spec.params)}: {spec.points} points × {seeds} "
        f"seed{'s' if seeds > 1 else ''}, {variants}, metric {metric}",
        markup=False,
    )
    lines: list[tuple[str, str]] = []
    if len(spec.params) == 1:
        p = spec.params[0]
        lines.append(
            (
                "stable (no divergence, no cycle)",
                _interval_text(s["stable_interval"], p, s.get("stable_at_grid_edge")),
            )
        )
        if s["predicted_bound"] is not None:
            d = spec.base.controller.differentiator
            given = (
                f" (dt {spec.base.time.dt:g} s, delays, lag)"
                if p == "controller.ki"
                else f" (dt {spec.base.time.dt:g} s, {d.kind} τ {d.tau:g} s, delays, lag, noise)"
            )
            lines.append(("predicted bound", _bound_text(s["predicted_bound"][p], p) + given))
        crit = s["criteria"]
        fe, pd_ = crit["formation_error_pct"], crit["path_deviation_m"]
        lines.append(
            (
                f"criteria met (≤ {fe:g} %, ≤ {pd_:g} m)",
                _interval_text(s["pass_interval"], p, None),
            )
        )
    elif s["predicted_bound"] is not None:
        lines.append(
            (
                "predicted bound",
                "; ".join(_bound_text(v, k) for k, v in s["predicted_bound"].items())
                + " for the base",
            )
        )
    best = s["best"]
    if best is not None:
        where = ", ".join(f"{p} = {_fmt(best[p])}" for p in spec.params)
        what = ", ".join(f"{c} {_fmt(best.get(c))}" for c in sweep_analysis.shown_metrics(metric))
        lines.append(("best", f"{where}: {what}"))
    else:
        lines.append(("best", "none (every point diverged)"))
    lines.append(("diverged", f"{s['diverged']} of {spec.points} points"))
    if s.get("limit_cycles"):
        lines.append(("limit cycle", f"{s['limit_cycles']} of {spec.points} points (not diverged)"))
    width = max(len(k) for k, _ in lines)
    for k, v in lines:
        out.print(f"  {k:<{width}}  {v}", markup=False)
    if s["plots"]:
        out.print(f"  {'figures':<{width}}  {', '.join(s['plots'])}", markup=False)
    result(outcome.folder, f"results: {outcome.folder}")


def print_json(summary: dict[str, Any]) -> None:
    """The sweep's ``summary.json`` on stdout (``--json``), standard JSON."""
    sys.stdout.write(json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")


def finish_output(outcome: SweepOutcome, spec: SweepSpec, as_json: bool) -> None:
    """A finished sweep's output: its summary as JSON, or its lines (and table)."""
    if as_json:
        print_json(outcome.summary)
    elif spec.edge is not None:
        _report_edges(outcome, spec)
    else:
        _report(outcome, spec)


def _report_edges(outcome: SweepOutcome, spec: SweepSpec) -> None:
    """One line per point: the other parameters, its edges with brackets, the predicted bound
    and the runs it took; of more than `TABLE_MAX` points, the first and last
    `EDGE_LINES_SHOWN` and where the rest are (summary.json's ``edges``, the figure)."""
    s = outcome.summary
    edge = s["edge"]
    p = short_name(edge["param"])
    seeds = len(spec.seeds)
    out.print(
        f"{spec.base.name} — edge of {edge['param']} ({edge['criterion']}, rtol {edge['rtol']:g})"
        f"{' × ' + ' × '.join(spec.params) if spec.params else ''}: {spec.points} point"
        f"{'s' if spec.points > 1 else ''} × {seeds} seed{'s' if seeds > 1 else ''}, "
        f"{s['runs_done']} runs",
        markup=False,
    )
    found = s["edges"] or []
    shown = list(enumerate(found))
    if len(found) > TABLE_MAX:
        shown = shown[:EDGE_LINES_SHOWN] + shown[-EDGE_LINES_SHOWN:]
    for k, f in shown:
        if len(found) > TABLE_MAX and k == len(found) - EDGE_LINES_SHOWN:
            rest = len(found) - 2 * EDGE_LINES_SHOWN
            out.print(f"  … {rest} more points: summary.json (edges)", markup=False)
        where = ", ".join(f"{short_name(q)} = {_fmt(f[q])}" for q in spec.params)
        if f["edges"]:
            parts = [
                f"{p} = {e['value']:.4g} [{e['bracket']['low']:.4g}, {e['bracket']['high']:.4g}]"
                f" ({'meets above' if e['meets_above'] else 'meets below'})"
                for e in f["edges"]
            ]
            text = "; ".join(parts)
        else:
            text = f"no edge: {f.get('everywhere', '?')} the criterion at every start value"
        if f.get("predicted") is not None:
            text += f"; predicted bound {f['predicted']:.4g}"
        out.print(f"  {where + ': ' if where else ''}{text} — {f['runs']} runs", markup=False)
    if s["plots"]:
        out.print(f"  figures: {', '.join(s['plots'])}", markup=False)
    result(outcome.folder, f"results: {outcome.folder}")
