"""Running an edge search (`formctl.sweep.edge`) and writing its folder, resumable.

The folder is a sweep folder (`formctl.sweep.run`): ``sweep.yaml`` first (with its ``edge``),
``ledger.jsonl`` one line per finished batch (``{"batch", "round", "points", "seeds", "units",
"rows"}``), then ``points.csv`` — one row per evaluated run, sorted by point, edge value and
seed: ``point`` (the combination of the other parameters, in grid order), ``seed``,
``variant``, the other parameters, the edge parameter, then the metrics of `formctl run` —
the figure ``edge.png`` (`formctl.figures.edge`) and ``summary.json`` last, whose ``edges`` list
gives per point its values, its edges with their brackets, the predicted bound where there is one
(`formctl.sweep.analysis.predicted_bound` of the point's scenario) and the runs it took.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formctl.errors import InputError, RunError
from formctl.experiments.run import variant_name
from formctl.results.lock import FolderLock
from formctl.results.schema import DEFAULT_METRIC, SweepSummary
from formctl.results.store import SUMMARY, ResultFolder
from formctl.scenario import scenario_with
from formctl.sweep import analysis
from formctl.sweep.document import write_document
from formctl.sweep.edge import EdgeSearch, PointEdges, edges_of, run_rounds
from formctl.sweep.exec import Task
from formctl.sweep.plan import pack
from formctl.sweep.run import LEDGER, Progress, SweepOutcome, read_ledger
from formctl.sweep.spec import SWEEP_YAML, Axis, SweepSpec

EDGE_PNG = "edge.png"


if TYPE_CHECKING:  # pandas only where a frame is built
    import pandas as pd


def run_edge_sweep(
    spec: SweepSpec,
    root: str | Path = "results",
    executor: Executor | None = None,
    progress: Progress | None = None,
    resume: tuple[ResultFolder, dict[str, Any]] | None = None,
    plots: bool = True,
    metric: str = DEFAULT_METRIC,
    stop: Callable[[], object] | None = None,
) -> SweepOutcome:
    """Run (or finish) the edge search of ``spec`` and write its folder; an interrupt, a set
    ``stop`` flag (`formctl.sweep.exec.execute`) or a failed batch leaves the ledger,
    ``points.csv`` and a ``summary.json`` with ``status: interrupted`` (resume with
    ``--resume``). The folder is locked while the search writes it (`FolderLock`): a second
    writer is refused."""
    assert spec.edge is not None
    analysis.check_metric(metric)
    if resume is None:
        folder = ResultFolder.create(root, "sweeps", spec.label, name=spec.named.get("name"))
    else:
        folder = resume[0]
    with FolderLock(folder.path):
        doc = None if resume is None else resume[1]
        return _run_edge_sweep(spec, spec.edge, folder, doc, executor, progress, plots, metric,
                               stop)  # fmt: skip


def _run_edge_sweep(
    spec: SweepSpec,
    edge: EdgeSearch,
    folder: ResultFolder,
    resumed: dict[str, Any] | None,
    executor: Executor | None,
    progress: Progress | None,
    plots: bool,
    metric: str,
    stop: Callable[[], object] | None,
) -> SweepOutcome:
    """`run_edge_sweep` in a folder it holds: a new one, or one to finish (``resumed``: its
    sweep.yaml)."""
    if resumed is None:
        created = datetime.now().isoformat(timespec="seconds")
        write_document(folder, SWEEP_YAML, spec.document(created))
        done: dict[int, dict[str, Any]] = {}
    else:
        doc = resumed
        created = str(doc.get("created") or datetime.now().isoformat(timespec="seconds"))
        done = read_ledger(folder)
    points = list(spec.assignments())
    rows: list[dict[str, Any]] = [r for e in done.values() for r in e["rows"]]
    planned = [0]  # runs of the rounds planned so far (progress total)
    rounds: dict[int, int] = {}

    def plan_round(units: list[Any], start: int) -> list[Task]:
        tasks = pack(spec.base, units, spec.batch_size, False, start)
        planned[0] += len(units)
        r = len(set(rounds.values()))
        for t in tasks:
            rounds[t.index] = r
        return tasks

    def on_done(task: Task, batch_rows: list[dict[str, Any]]) -> None:
        folder.append_line(
            LEDGER,
            {
                "batch": task.index,
                "round": rounds.get(task.index, 0),
                "points": task.points,
                "seeds": sorted({s for _, s, _ in task.units}),
                "units": [[p, s] for p, s, _ in task.units],
                "rows": batch_rows,
            },
        )
        rows.extend(batch_rows)
        if progress is not None:
            progress(len(rows), max(planned[0], len(rows)))

    status, error = "complete", None
    state: list[PointEdges] | None = None
    try:
        state = run_rounds(
            edge,
            points,
            spec.seeds,
            plan_round,
            done,
            on_done,
            executor,
            None if progress is None else lambda u: progress(len(rows) + u, planned[0]),
            stop,
            variant_name(spec.base),
        )
    except InputError as exc:
        raise InputError(f"--resume {folder.path}: {LEDGER}: {exc.problems[0]}") from None
    except KeyboardInterrupt:
        status = "interrupted"
    except RunError as exc:
        status, error = "interrupted", exc
    if status != "complete":
        rows = [r for e in read_ledger(folder).values() for r in e["rows"]]
    summary = write_edge_results(
        folder, spec, edge, rows, state, status, created, metric, plots and status == "complete",
        None if error is None else "; ".join(error.problems),
    )  # fmt: skip
    if status == "complete":
        folder.finish()
    return SweepOutcome(folder.path, summary, status, error)


def edge_frame(rows: Sequence[dict[str, Any]], spec: SweepSpec, param: str) -> pd.DataFrame:
    """points.csv of an edge search: sorted by point, edge value, seed."""
    import pandas as pd

    lead = ["point", "seed", "variant", *spec.params, param]
    if not rows:
        return pd.DataFrame(columns=lead)
    df = pd.DataFrame(list(rows))
    df = df.sort_values(["point", param, "seed"], kind="stable")
    rest = [c for c in df.columns if c not in lead]
    return df[lead + rest].reset_index(drop=True)


def _bounds(spec: SweepSpec, edge: EdgeSearch, points: list[dict[str, Any]]) -> list[Any]:
    """Per point, the predicted bound of the edge parameter where analysis knows one."""
    out = []
    for p in points:
        probe = SweepSpec(scenario_with(spec.base, p), [Axis(edge.param, edge.start)], spec.seeds)
        bound = analysis.predicted_bound(probe)
        out.append(None if bound is None else bound.get(edge.param))
    return out


def write_edge_results(
    folder: ResultFolder,
    spec: SweepSpec,
    edge: EdgeSearch,
    rows: Sequence[dict[str, Any]],
    state: list[PointEdges] | None,
    status: str,
    created: str,
    metric: str,
    plots: bool,
    error: str | None,
) -> dict[str, Any]:
    """points.csv, edge.png (when ``plots``) and summary.json (last); returns the summary."""
    df = edge_frame(rows, spec, edge.param)
    folder.write_csv(analysis.POINTS_CSV, df)
    found: list[dict[str, Any]] = []
    if state is not None:  # an interrupted search has no edges to give
        points = list(spec.assignments())
        bounds = _bounds(spec, edge, points)
        runs = (
            np.bincount(df["point"].to_numpy(np.intp), minlength=len(points)) if len(df) else None
        )
        for i, (p, st, b) in enumerate(zip(points, state, bounds, strict=True)):
            n = 0 if runs is None else int(runs[i])
            found.append({"point": i, **p, **edges_of(edge, st), "runs": n, "predicted": b})
    written: list[str] = []
    if plots and found:
        from formctl.figures import edge as edge_plots  # matplotlib only when figures are wanted

        title = f"{spec.base.name}: edge of {edge.param} ({edge.criterion}, rtol {edge.rtol:g})"
        fig = edge_plots.edge_curve(found, spec.params, spec.grid, edge.param, df, metric, title)
        folder.write_figure(EDGE_PNG, fig)
        written.append(EDGE_PNG)
    summary: dict[str, Any] = {
        **analysis.summary_head(folder, spec, created, status, baseline=False),
        "runs_done": len(df),
        "runs_total": len(df),
        "variant": variant_name(spec.base),
        "metric": metric,
        "criteria": spec.base.criteria.model_dump(),
        "predicted_bound": None,
        "edge": edge.document(),
        "edges": found if state is not None else None,
        "plots": written,
    }
    if edge.param == "controller.mu":
        probe = SweepSpec(spec.base, [Axis(edge.param, edge.start)], spec.seeds)
        summary["predicted_bound"] = analysis.predicted_bound(probe)
    if error:
        summary["error"] = error
    summary = SweepSummary.model_validate(summary).document()
    folder.write_json(SUMMARY, summary)
    return summary
