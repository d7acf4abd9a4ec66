"""Running a sweep (`formctl.sweep.spec`) and writing its folder, resumable.

Batches run in this process or on an executor (`formctl.sweep.exec`). Results
(`formctl.results.store.ResultFolder`, ``results/sweeps/<scenario>-<params>/<stamp>/``):

* ``sweep.yaml`` — written first: `formctl.sweep.spec.SweepSpec.document`;
* ``ledger.jsonl`` — one flushed JSON line per finished batch:
  ``{"batch": i, "points": [...], "seeds": [...], "units": [[point, seed], ...], "rows": [...]}``
  where rows are the `points.csv` rows of the runs that batch simulated (a run shared with an
  identical earlier one, `formctl.sweep.plan`, is in its owner's entry only);
* ``points.csv`` — one row per point × seed × variant (sorted), `formctl.sweep.analysis`;
* ``sweep.png`` / ``seeds.png`` — `formctl.figures.sweep`; ``summary.json`` last.

Resume. The batch plan is a pure function of the spec (`formctl.sweep.spec.plan`), so
``--resume`` re-plans, skips the batches in the ledger and runs exactly the missing ones: the
final ``points.csv`` is identical to an uninterrupted sweep's.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formctl.errors import InputError, RunError
from formctl.results import provenance
from formctl.results.lock import FolderLock
from formctl.results.schema import DEFAULT_METRIC
from formctl.results.store import ResultFolder
from formctl.sweep import analysis as sweep_analysis
from formctl.sweep.document import write_document
from formctl.sweep.exec import Task, execute
from formctl.sweep.points import write_points
from formctl.sweep.rows import RowStore, add_shared
from formctl.sweep.spec import SWEEP_YAML, SweepSpec, plan
from formctl.timing import phase

log = logging.getLogger(__name__)

LEDGER = "ledger.jsonl"

Progress = Callable[[float, int], None]  # (units done, possibly fractional; units in total)


@dataclass
class SweepOutcome:
    """Where a sweep was written, its summary and whether it finished."""

    folder: Path
    summary: dict[str, Any]
    status: str  # complete | interrupted
    error: RunError | None = None


def read_ledger(folder: ResultFolder) -> dict[int, dict[str, Any]]:
    """Finished batches of a sweep folder by index; a torn last line (a kill mid-write) is cut.

    An entry that is not ``{"batch": int, "units": [[point, seed], ...], "rows": [{...}, ...]}``
    is an `InputError` naming the ledger and the entry."""
    return {entry["batch"]: entry for entry in ledger_entries(folder)}


def ledger_entries(folder: ResultFolder) -> Iterator[dict[str, Any]]:
    """The ledger's entries one at a time, checked as `read_ledger` checks them (a sweep of 10⁶
    points reads its ledger without holding it)."""
    path = folder.path / LEDGER
    if not path.exists():
        return
    if not path.is_file():
        raise InputError(f"{path}: not a file; the ledger of a sweep is a file of JSON lines")
    try:
        for k, entry in enumerate(folder.iter_lines(LEDGER), 1):
            problem = _entry_problem(entry)
            if problem:
                raise InputError(f"{path}: entry {k}: {problem}")
            yield entry
    except OSError as exc:
        raise InputError(f"{path}: cannot read it: {exc.strerror or exc}") from None


def _load(
    folder: ResultFolder, spec: SweepSpec, metric: str
) -> tuple[RowStore, dict[int, list[list[int]]]]:
    """The ledger's rows as columns (those `kept_columns` names), and each finished batch's
    units; a batch recorded twice counts once, its last entry (as `read_ledger`)."""
    store = RowStore(sweep_analysis.kept_columns(spec, metric))
    units: dict[int, list[list[int]]] = {}
    for entry in ledger_entries(folder):
        store.add(entry["batch"], entry["rows"], spec.params)
        units[entry["batch"]] = entry["units"]
    return store, units


def _entry_problem(entry: Any) -> str | None:
    if not isinstance(entry, dict) or "batch" not in entry or "rows" not in entry:
        return "expected an object with batch, units and rows"
    batch, units, rows = entry["batch"], entry.get("units"), entry["rows"]
    if not isinstance(batch, int) or isinstance(batch, bool) or batch < 0:
        return f"batch: expected a batch number, got {batch!r:.40}"
    if not isinstance(units, list) or not all(
        isinstance(u, list) and len(u) == 2 and all(type(x) is int for x in u) for u in units
    ):
        return "units: expected a list of [point, seed] pairs"
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        return f"rows: expected a list of result rows, got {type(rows).__name__}"
    return None


def run_sweep(
    spec: SweepSpec,
    root: str | Path = "results",
    executor: Executor | None = None,
    progress: Progress | None = None,
    resume: tuple[ResultFolder, dict[str, Any]] | None = None,
    plots: bool = True,
    metric: str = DEFAULT_METRIC,
    stop: Callable[[], object] | None = None,
) -> SweepOutcome:
    """Run (or finish) a sweep and write its folder; an interrupt or a failed batch still leaves
    the ledger, ``points.csv`` and a ``summary.json`` with ``status: interrupted``.

    ``progress(units_done, units_total)`` reports after each batch (and during in-process ones);
    ``stop``: a flag that ends the simulating as an interrupt once set (`execute`). The folder
    is locked while the sweep writes it (`FolderLock`): a second writer is refused."""
    sweep_analysis.check_metric(metric)
    tasks = spec.tasks or plan(spec)
    if resume is None:
        folder = ResultFolder.create(root, "sweeps", spec.label, name=spec.named.get("name"))
    else:
        folder = resume[0]
    with FolderLock(folder.path):
        doc = None if resume is None else resume[1]
        return _run_sweep(spec, tasks, folder, doc, executor, progress, plots, metric, stop)


def _run_sweep(
    spec: SweepSpec,
    tasks: list[Task],
    folder: ResultFolder,
    resumed: dict[str, Any] | None,
    executor: Executor | None,
    progress: Progress | None,
    plots: bool,
    metric: str,
    stop: Callable[[], object] | None,
) -> SweepOutcome:
    """`run_sweep` in a folder it holds: a new one, or one to finish (``resumed``: its
    sweep.yaml)."""
    started = provenance.now()
    if resumed is None:
        created = started
        doc = spec.document(created)
        source = spec.source.get("file")
        doc["provenance"] = provenance.collect(created, source) | {"finished": None}  # summary's
        write_document(folder, SWEEP_YAML, doc)
        done: dict[int, list[list[int]]] = {}
        store = RowStore(sweep_analysis.kept_columns(spec, metric))
    else:
        doc = resumed
        created = str(doc.get("created") or provenance.now())
        store, done = _load(folder, spec, metric)
        by_index = {t.index: t for t in tasks}
        for i, entry_units in done.items():
            t = by_index.get(i)
            if t is None or [list(u[:2]) for u in t.units] != [list(u) for u in entry_units]:
                raise InputError(
                    f"--resume {folder.path}: {LEDGER} does not match the sweep's plan"
                )
            held = store.rows_of(i)
            if t.rows and held != t.rows:
                raise InputError(
                    f"--resume {folder.path}: {LEDGER}: batch {i} holds {held} "
                    f"rows, its plan gives {t.rows}; the ledger is damaged"
                )
    total = sum(len(t.units) for t in tasks)
    finished = sum(len(t.units) for t in tasks if t.index in done)
    todo = [t for t in tasks if t.index not in done]

    def on_done(task: Task, batch_rows: list[dict[str, Any]]) -> None:
        nonlocal finished
        folder.append_line(
            LEDGER,
            {
                "batch": task.index,
                "points": task.points,
                "seeds": sorted({s for _, s, _ in task.units}),
                "units": [[p, s] for p, s, _ in task.units],
                "rows": batch_rows,
            },
        )
        store.add(task.index, batch_rows, spec.params)
        finished += len(task.units)
        if progress is not None:
            progress(finished, total)

    def partial(units: float) -> None:
        if progress is not None:
            progress(finished + units, total)

    if progress is not None:
        progress(finished, total)
    status, error = "complete", None
    log.info(
        "sweep: %d points × %d seeds, %d batches to run of %d (%d units done)",
        spec.points, len(spec.seeds), len(todo), len(tasks), finished,
    )  # fmt: skip
    try:
        with phase(log, f"simulate {len(todo)} batches"):
            execute(todo, on_done, executor, partial, stop)
    except KeyboardInterrupt:
        status = "interrupted"
    except RunError as exc:
        status, error = "interrupted", exc
    units: set[tuple[int, int]] | None = None
    if status != "complete":  # the ledger is the record: an interrupt may split on_done
        store, entries = _load(folder, spec, metric)
        finished = sum(len(u) for u in entries.values())
        units = {(p, s) for u in entries.values() for p, s in u}
    add_shared(store, spec, units)
    with phase(log, "write points.csv"):
        write_points(folder, sweep_analysis.POINTS_CSV, LEDGER, spec, store, tasks, units)
    with phase(log, "analyse, write summary and figures"):
        summary = _results(folder, spec, store, status, created, metric, plots, finished,
                           total, error, started)  # fmt: skip
    if status == "complete":
        folder.finish()
    return SweepOutcome(folder.path, summary, status, error)


def _results(
    folder: ResultFolder, spec: SweepSpec, store: RowStore, status: str, created: str,
    metric: str, plots: bool, finished: int, total: int, error: RunError | None, started: str,
) -> dict[str, Any]:  # fmt: skip
    """`formctl.sweep.analysis.write_results` of `_run_sweep`."""
    return sweep_analysis.write_results(
        folder,
        spec,
        store,
        status=status,
        created=created,
        metric=metric,
        plots=plots and status == "complete",
        units_done=finished,
        units_total=total,
        error=None if error is None else "; ".join(error.problems),
        started=started,
    )
