"""`formctl sweep`: parameter studies of the adaptive contour (see `formctl.sweep.run`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from formctl.cli.common import (
    SCENARIO_HELP,
    Interrupts,
    NameOption,
    NoteOption,
    SetOption,
    TagOption,
    app,
    compile_notice,
    err,
    fail,
    handles_errors,
    load,
    say_stopping_simulation,
    scenario_file,
)
from formctl.cli.complete import choices, metrics, scenarios
from formctl.cli.extras import require
from formctl.cli.figure_options import (
    FiguresOption,
    StyleName,
    StyleOption,
    WidthOption,
    figure_style,
)
from formctl.cli.sweep_output import SweepProgress, finish_output, print_json
from formctl.errors import InputError
from formctl.experiments.run import BACKENDS
from formctl.figures.style import using
from formctl.results.label import RunLabel
from formctl.results.schema import DEFAULT_METRIC
from formctl.sweep import analysis as sweep_analysis
from formctl.sweep.edge import split_edge
from formctl.sweep.edge_run import run_edge_sweep
from formctl.sweep.exec import SCHEDULER_TIMEOUT_S, open_executor
from formctl.sweep.grid import grid_size
from formctl.sweep.resume import resume_spec
from formctl.sweep.run import SweepOutcome, run_sweep
from formctl.sweep.spec import (
    BATCHES_PER_WORKER,
    DEFAULT_BATCH,
    MIN_BATCH,
    SweepSpec,
    build_spec,
    default_batch,
)


@app.command()
@handles_errors
def sweep(
    params: Annotated[
        list[str] | None,
        typer.Argument(
            metavar="FIELD[=VALUES]...",
            help="swept fields: mu | dt | spacing | speed | noise | scale | any dotted field, "
            "optionally =values: 0.01,0.05 | start:stop:count | logspace(a,b,count)",
            show_default=False,
        ),
    ] = None,
    scenario: Annotated[
        Path | None,
        typer.Option(
            "--scenario",
            metavar="SCENARIO",
            help=f"base scenario: {SCENARIO_HELP}",
            autocompletion=scenarios,
        ),
    ] = None,
    set_: SetOption = None,
    values: Annotated[
        str | None, typer.Option("--values", help="values of the one parameter named without '='")
    ] = None,
    seeds: Annotated[
        int | None, typer.Option("--seeds", help="noise seeds per point: seed, seed+1, … [1]")
    ] = None,
    baseline: Annotated[
        bool | None,
        typer.Option("--baseline/--no-baseline", help="also run each point without Θ [baseline]"),
    ] = None,
    workers: Annotated[
        int | None, typer.Option("--workers", help="run batches in N local worker threads")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    ] = None,
    scheduler_timeout: Annotated[
        float,
        typer.Option(
            "--scheduler-timeout",
            metavar="SECONDS",
            help="give up reaching (or re-reaching) the Dask scheduler after this long",
        ),
    ] = SCHEDULER_TIMEOUT_S,
    resume: Annotated[
        Path | None, typer.Option("--resume", help="finish an interrupted sweep folder")
    ] = None,
    metric: Annotated[
        str,
        typer.Option(
            "--metric", help="judge points by this metric (lower is better)", autocompletion=metrics
        ),
    ] = DEFAULT_METRIC,
    batch_size: Annotated[
        int | None,
        typer.Option(
            "--batch-size",
            help=f"scenarios per batch [{DEFAULT_BATCH}; with --workers N ≥ 2, about "
            f"{BATCHES_PER_WORKER} batches a worker, at least {MIN_BATCH}]",
        ),
    ] = None,
    out_dir: Annotated[Path, typer.Option("--out", help="results root")] = Path("results"),
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write the figures")] = True,
    figures: FiguresOption = None,
    style: StyleOption = StyleName.default,
    width: WidthOption = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    yes: Annotated[bool, typer.Option("--yes", help="allow more than 1,000,000 runs")] = False,
    backend: Annotated[
        str | None,
        typer.Option(
            "--backend",
            help="sim | physics (sets physics.enabled of the base)",
            autocompletion=choices(BACKENDS),
        ),
    ] = None,
    edge: Annotated[
        bool,
        typer.Option(
            "--edge",
            help="find the edge of μ (or of the 'name=edge' parameter) by bisection, per point "
            "of the other parameters, where runs stop diverging or cycling at the wheel limit; "
            "'--edge pass' for the criteria, '--edge diverge' for the divergence detector alone",
        ),
    ] = False,
    rtol: Annotated[
        float, typer.Option("--rtol", help="relative width of an edge's final bracket")
    ] = 0.01,
    name: NameOption = None,
    tag: TagOption = None,
    note: NoteOption = None,
) -> None:
    """Sweep scenario fields over a grid; report the stable interval, the best value, the
    predicted bound of μ, and write points.csv, figures and summary.json. With --edge
    (or 'mu=edge') find the stability edge by batched bisection instead of a grid."""
    sweep_analysis.check_metric(metric)
    drawn = figure_style(style, width, figures)
    label = RunLabel.of(name, tag, note)
    if label is not None and resume is not None:
        raise InputError("--name, --tag and --note name a new sweep; a resume keeps the folder's")
    if backend is not None:  # the base scenario carries the choice: resumes and batches see it
        if backend not in BACKENDS:
            raise InputError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
        set_ = [*(set_ or []), f"physics.enabled={str(backend == 'physics').lower()}"]
    tokens = list(params or [])
    resumed = None
    search = None
    if resume is None:
        tokens, search = split_edge(tokens, edge, rtol)
    if resume is not None:
        named = None if scenario is None else scenario_file(scenario)
        spec, folder, doc = resume_spec(resume, named, set_, tokens, values, seeds, baseline)
        if batch_size is not None and batch_size != spec.batch_size:
            raise InputError(
                f"--batch-size {batch_size}: {resume} was planned with {spec.batch_size}; "
                "a resume keeps the plan"
            )
        if folder.complete:
            err.print(f"{resume}: already complete, nothing to run", markup=False)
            finish_output(_existing(folder.path, spec), spec, as_json)
            return
        resumed = (folder, doc)
    else:
        base = load(scenario, set_)
        source = {"file": str(scenario_file(scenario)), "set": list(set_ or [])}
        spec = build_spec(
            base,
            tokens,
            values,
            seeds=1 if seeds is None else seeds,
            baseline=True if baseline is None else baseline,
            batch_size=_batch_size(batch_size, workers, tokens, values, seeds, search),
            yes=yes,
            source=source,
            edge=search,
        )
        spec.named = {} if label is None else label.fields()
    # The first stop signal is held and read by the engine between blocks of ticks (`execute`),
    # which ends the sweep as interrupted and keeps what finished; a second one ends it at once.
    if spec.base.physics.enabled:
        require("physics")
    if scheduler is not None:
        require("scheduler")
    processes = spec.base.physics.enabled  # the physics loop is Python: processes, not threads
    with (
        compile_notice(),
        open_executor(workers, scheduler, processes, scheduler_timeout) as executor,
        SweepProgress(spec.label) as reporter,
        Interrupts(first=say_stopping_simulation) as stop,
        using(drawn),
    ):
        run = run_edge_sweep if spec.edge is not None else run_sweep
        outcome = run(spec, out_dir, executor, reporter, resumed, plots, metric, stop)
    if outcome.error is not None:
        err.print(
            f"stopped: {outcome.summary['runs_done']} of {outcome.summary['runs_total']} runs "
            f"kept in {outcome.folder}; finish with: formctl sweep --resume {outcome.folder}",
            markup=False,
        )
        raise fail(outcome.error)
    if outcome.status != "complete":
        err.print(
            f"interrupted: {outcome.summary['runs_done']} of {outcome.summary['runs_total']} runs "
            f"kept in {outcome.folder}; finish with: formctl sweep --resume {outcome.folder}",
            markup=False,
        )
        if as_json:
            print_json(outcome.summary)
        raise typer.Exit(130)
    finish_output(outcome, spec, as_json)


def _batch_size(
    given: int | None,
    workers: int | None,
    tokens: list[str],
    values: str | None,
    seeds: int | None,
    search: object,
) -> int:
    """``--batch-size``, or its default for the grid's runs and the local workers (an edge
    search runs one batch a round: the default)."""
    if given is not None:
        return given
    if search is not None or not tokens or workers is None:
        return DEFAULT_BATCH
    return default_batch(grid_size(tokens, values) * (seeds or 1), workers)


def _existing(folder: Path, spec: SweepSpec) -> SweepOutcome:
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    return SweepOutcome(folder, summary, str(summary.get("status", "complete")))
