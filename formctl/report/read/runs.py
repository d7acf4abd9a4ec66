"""Reading one ``formctl run`` / ``formctl drive`` folder into a `RunEntry`.

A finished run is read from its ``summary.json`` (validated as `RunSummary`; one that does not
validate makes the folder unreadable). An unfinished one (``INCOMPLETE``, no summary.json) shows
the group rows of its ``metrics.csv`` and the parameters of its ``scenario.yaml``, never a
verdict.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from formctl.errors import FormctlError
from formctl.report.read.entries import RunEntry, Variant
from formctl.report.read.files import (
    created_time,
    csv_file,
    is_readable,
    json_file,
    present,
    stamp_time,
    validated,
    variant_row,
    yaml_file,
)
from formctl.results.schema import RUN_FIGURES, RunSummary, default_criteria
from formctl.results.store import INCOMPLETE, SUMMARY

#: The data files of a run folder the report links to, in this order.
RUN_DATA = ("timeseries.csv", "metrics.csv", "summary.json", "scenario.yaml", "link.csv")
#: Outcome fields that keep their value when a run stopped before the steady regime.
BEFORE_STEADY = ("diverged", "diverged_at_s")


def _from_scenario(e: RunEntry) -> None:
    """Fill parameters, bounds and criteria of a run without summary.json from scenario.yaml."""
    from formctl.experiments.run import parameters
    from formctl.scenario import load_scenario

    try:
        s = load_scenario(e.path / "scenario.yaml")
    except (FormctlError, OSError) as exc:
        e.notes.append(f"scenario.yaml does not validate: {str(exc).splitlines()[0]}")
        return
    e.scenario = e.scenario or s.name
    e.params = parameters(s)
    e.bounds = s.disturbance.bounds(s.formation.robots)
    e.criteria = s.criteria.model_dump()


def _group_metrics(df: pd.DataFrame) -> dict[str, Variant]:
    """The group rows of metrics.csv, per variant: ``group`` true (since formctl 0.2), or
    ``robot == "group"`` in folders written before."""
    if "group" in df.columns:
        group = df[df["group"].astype(str).str.lower() == "true"]
    else:
        group = df[df["robot"].astype(str) == "group"]
    return {str(row["variant"]): variant_row(row.to_dict()) for _, row in group.iterrows()}


def _unfinished(e: RunEntry, why: str) -> None:
    """An INCOMPLETE run without a (valid) summary.json: metrics.csv and scenario.yaml."""
    e.state = "incomplete"
    e.reason = "not finished: crashed or still running (INCOMPLETE, no summary.json)"
    if why != f"no {SUMMARY}":
        e.notes.append(why)
    metrics, mwhy = csv_file(e.path / "metrics.csv")
    if metrics is not None and {"variant", "robot"} <= set(metrics.columns):
        e.variants = _group_metrics(metrics)
        e.notes.append("metrics below are from metrics.csv of an unfinished run")
    elif mwhy:
        e.notes.append(mwhy)
    if e.scenario_data:
        _from_scenario(e)


def _interrupted(e: RunEntry, summary: RunSummary) -> None:
    """A run stopped early: how far it got; no steady-regime metrics if it stopped before."""
    e.state = "interrupted"
    ticks, dt, settle = summary.ticks, e.params.get("dt"), e.params.get("settle")
    e.reason = f"stopped after {ticks} of {summary.ticks_planned} ticks"
    if ticks is None or not isinstance(dt, int | float):
        return
    e.reason += f" ({ticks * dt:.4g} s)"
    if isinstance(settle, int | float) and ticks * dt <= settle:
        # the steady regime never began: the summary's zeros are no measurement
        for v in e.variants.values():
            for k in v:
                v[k] = v[k] if k in BEFORE_STEADY else None
        e.notes.append(
            f"stopped before the steady regime (t ≥ {settle:g} s) began: no steady-regime metrics"
        )


def read_run(path: Path) -> RunEntry:
    """Read one run folder; problems go to ``state``/``reason``/``notes``, never raised."""
    e = RunEntry(kind="run", path=path, created=stamp_time(path.name))
    incomplete = present(path / INCOMPLETE)
    data, text, why = yaml_file(path / "scenario.yaml")
    e.scenario_text, e.scenario_data = text, data or {}
    if why and present(path / "scenario.yaml"):
        e.notes.append(why)
    e.scenario = str(e.scenario_data.get("name", "")) or path.parent.name
    e.files = [f for f in RUN_DATA if is_readable(path / f)]
    e.figures = {f: path / f for f, _ in RUN_FIGURES if is_readable(path / f)}
    doc, why = json_file(path / SUMMARY)
    summary, why = validated(doc, RunSummary) if doc is not None else (None, why)
    if summary is None:
        if incomplete:
            _unfinished(e, why)
        else:
            e.state, e.reason = "unreadable", why
        return e
    e.summary = summary
    e.scenario = summary.scenario or e.scenario
    e.created = created_time(summary.created, path) or e.created
    e.backend = summary.backend or ""
    e.variants = {name: v.model_dump(by_alias=True) for name, v in summary.variants.items()}
    e.params = summary.parameters.given()
    e.bounds = list(summary.disturbance_bounds)
    if summary.criteria:
        e.criteria = dict(summary.criteria)
    else:
        e.criteria = dict(e.scenario_data.get("criteria") or default_criteria())
        e.notes.append("summary.json gives no criteria; using the scenario's or the paper's")
    if summary.status == "interrupted":
        _interrupted(e, summary)
    elif incomplete:
        e.state = "incomplete"
        e.reason = "INCOMPLETE marker present although summary.json was written"
    for name, v in e.variants.items():
        stored, ours = v["pass"], e.verdict(name)
        if isinstance(stored, bool) and ours in ("PASS", "FAIL") and stored != (ours == "PASS"):
            e.notes.append(f"{name}: summary.json says pass={stored}, the metrics say {ours}")
    return e
