"""`formctl run` and `formctl compile`."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from formctl.cli import verbosity
from formctl.cli.common import (
    SCENARIO_HELP,
    Interrupts,
    InterruptsHeld,
    NameOption,
    NoteOption,
    SetOption,
    TagOption,
    app,
    brief_json,
    comparison_table,
    compile_notice,
    err,
    handles_errors,
    load,
    out,
    say_stopping_simulation,
    scenario_file,
)
from formctl.cli.complete import BACKENDS, FIGURE_FORMATS, LAWS, choices, comma_list, scenarios
from formctl.cli.extras import require
from formctl.errors import InputError
from formctl.experiments.run import backend_of, parse_laws, run_experiment
from formctl.results.label import RunLabel


def _progress_callback(enabled: bool) -> tuple[Any, Any]:
    if not enabled or not err.is_terminal:
        return None, None
    bar = Progress(
        TextColumn("simulating"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    )
    task = bar.add_task("run", total=1.0)

    def update(done: int, total: int) -> None:
        bar.update(task, completed=done / total)

    return bar, update


def figure_formats(text: str) -> tuple[str, ...]:
    """``--figures png,pdf,svg`` → the formats, each known (`FIGURE_FORMATS`), or an InputError."""
    from formctl.results.store import FIGURE_FORMATS

    formats = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise InputError(f"--figures {text!r}: formats are {', '.join(FIGURE_FORMATS)}")
    return formats


@app.command()
@handles_errors
def run(
    scenario: Annotated[
        Path | None,
        typer.Argument(
            metavar="SCENARIO", help=SCENARIO_HELP, show_default=False, autocompletion=scenarios
        ),
    ] = None,
    set_: SetOption = None,
    baseline: Annotated[
        bool, typer.Option("--baseline/--no-baseline", help="also run the baseline without Θ")
    ] = True,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write the PNG figures")] = True,
    out_dir: Annotated[Path, typer.Option("--out", help="results root")] = Path("results"),
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    check: Annotated[
        bool, typer.Option("--check", help="exit 1 if a criterion fails or a variant diverged")
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", help="allow a run estimated at over 2 GB of memory")
    ] = False,
    live: Annotated[
        bool, typer.Option("--live", help="then play it to Foxglove (ws://127.0.0.1:--live-port)")
    ] = False,
    live_port: Annotated[int, typer.Option("--live-port", help="port of --live")] = 8765,
    live_origin: Annotated[
        list[str] | None,
        typer.Option(
            "--live-origin",
            metavar="ORIGIN",
            help="a web origin besides the Foxglove app and localhost that may read --live, "
            "e.g. https://foxglove.example.org; repeatable",
        ),
    ] = None,
    figures: Annotated[
        str,
        typer.Option(
            "--figures",
            help="figure formats, comma-separated: png,pdf,svg",
            autocompletion=comma_list(FIGURE_FORMATS),
        ),
    ] = "png",
    backend: Annotated[
        str | None,
        typer.Option(
            "--backend",
            help="sim (model (1)) | physics (MuJoCo); default: physics.enabled",
            autocompletion=choices(BACKENDS),
        ),
    ] = None,
    seeds: Annotated[
        int,
        typer.Option(
            "--seeds",
            help="judge noise seeds seed, seed+1, …: pass rate and worst case (--check: all)",
        ),
    ] = 1,
    laws: Annotated[
        str | None,
        typer.Option(
            "--laws",
            autocompletion=comma_list(LAWS),
            help="one variant per control law, same seed: adaptive,integral,none "
            "(default: the scenario's law and the baseline)",
        ),
    ] = None,
    name: NameOption = None,
    tag: TagOption = None,
    note: NoteOption = None,
) -> None:
    """Simulate a scenario with and without the adaptive contour and judge both."""
    quiet = verbosity.quiet()
    if quiet and as_json:
        raise InputError("--quiet and --json exclude each other: --json prints the summary")
    s = load(scenario, set_)
    label = RunLabel.of(name, tag, note)
    law_list = parse_laws(laws) if laws is not None else None
    formats = figure_formats(figures)
    backend = backend_of(s, backend)
    if backend == "physics":
        require("physics")
    if live:
        require("live")
    if backend == "sim" and s.physics.disturbed() and not quiet:
        err.print("note: the physics: section is ignored by the kinematic simulator", markup=False)
    bar, update = _progress_callback(not (as_json or quiet))

    holder = InterruptsHeld("the results folder")
    with (
        compile_notice(not quiet),
        bar if bar is not None else contextlib.nullcontext(),
        Interrupts(first=say_stopping_simulation) as stop,
    ):

        def progress(done: int, total: int) -> None:
            """After each block of ticks: the held stop signal ends the simulation here, where
            nothing is half done (the run is written as interrupted)."""
            if stop():
                raise KeyboardInterrupt
            if update is not None:
                update(done, total)

        outcome = run_experiment(
            s,
            out_dir,
            baseline=baseline,
            plots=plots,
            progress=progress,
            writing=lambda: holder,
            yes=yes,
            formats=formats,
            backend=backend,
            seeds=seeds,
            laws=law_list,
            label=label,
            source=scenario_file(scenario),
        )
    if holder.held:
        err.print(f"interrupted after the results were written: {outcome.folder}", markup=False)
        raise typer.Exit(130)
    summary = outcome.summary
    if summary["status"] == "interrupted":
        err.print(
            f"interrupted: results up to the interrupt in {outcome.folder} (marked INCOMPLETE)",
            markup=False,
        )
        raise typer.Exit(130)
    if outcome.seeds_interrupted:
        err.print(
            f"interrupted while judging the other seeds: the run of seed {s.seed} is complete in "
            f"{outcome.folder}, without the spread",
            markup=False,
        )
        raise typer.Exit(130)
    if as_json:
        sys.stdout.write(
            json.dumps(brief_json(summary, outcome.folder), indent=2, allow_nan=False) + "\n"
        )
    elif quiet:
        sys.stdout.write(f"{outcome.folder}\n")
    else:
        out.print(comparison_table(summary))
        out.print(f"results: {outcome.folder}", markup=False)
    if live:
        from formctl.cli.export import serve_live

        serve_live(outcome.folder, live_port, origins=live_origin or [])
    first = next(iter(summary["variants"]))  # the scenario's own law, or the first of --laws
    failed = any(not v["pass"] for n, v in summary["variants"].items() if n == first != "baseline")
    spread = (summary.get("seeds") or {}).get("variants", {}).get(first)
    if spread is not None:
        failed = failed or spread["passed"] < spread["runs"]
    diverged = any(v["diverged"] for v in summary["variants"].values())
    if check and (failed or diverged):
        raise typer.Exit(1)


@app.command(name="compile")
def compile_kernels() -> None:
    """Compile the simulation kernels now (otherwise the first run does it, ~20 s, once), and
    formctl's Python modules to bytecode; says how many functions numba compiled (none when
    its cache held them all)."""
    from numba.core import event

    from formctl.loop.runner import warm_up
    from formctl.results.table import compile_writer

    with compile_notice(), event.install_recorder("numba:compile") as compiled:
        warm_up()
        compile_writer()
    write_bytecode(Path(__file__).resolve().parents[1])
    n = sum(1 for _, ev in compiled.buffer if ev.is_start)
    err.print(
        f"done: {n} functions compiled" if n else "done: every kernel was compiled already",
        markup=False,
    )


def write_bytecode(package: Path) -> bool:
    """The modules under ``package`` compiled to bytecode beside them (``__pycache__``), as pip
    does for an installed wheel; whether every one was written.

    An editable install (``make install``) has no bytecode until an import writes it, and
    never gets any where ``PYTHONDONTWRITEBYTECODE`` is set (container images often set it):
    every command then compiled its sixty-odd formctl modules from source again, 50–120 ms of
    each (measured: importing what a sweep imports). Python reads bytecode that exists whatever
    that setting, and compiles in memory any module edited since. A folder that cannot be
    written is left as it is, quietly: imports still work, only slower."""
    import compileall

    return bool(compileall.compile_dir(package, quiet=2))
