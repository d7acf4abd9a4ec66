"""`formctl run` and `formctl compile`."""

from __future__ import annotations

import contextlib
import json
import math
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
from formctl.cli.complete import BACKENDS, LAWS, choices, comma_list, scenarios
from formctl.cli.extras import require
from formctl.cli.figure_options import (
    FiguresOption,
    StyleName,
    StyleOption,
    WidthOption,
    figure_style,
)
from formctl.cli.live import (
    WAIT_S,
    LiveOriginOption,
    LivePortOption,
    LiveWaitOption,
    live_speed,
    live_view,
    wait_for_client,
)
from formctl.errors import InputError
from formctl.experiments.run import backend_of, parse_laws, run_experiment
from formctl.figures.style import using
from formctl.results import provenance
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
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write the figures")] = True,
    out_dir: Annotated[Path, typer.Option("--out", help="results root")] = Path("results"),
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    check: Annotated[
        bool, typer.Option("--check", help="exit 1 if a criterion fails or a variant diverged")
    ] = False,
    yes: Annotated[
        bool, typer.Option("--yes", help="allow a run estimated at over 2 GB of memory")
    ] = False,
    live: Annotated[
        bool,
        typer.Option(
            "--live", help="show it in Foxglove while it runs (ws://127.0.0.1:--live-port)"
        ),
    ] = False,
    live_port: LivePortOption = 8765,
    live_origin: LiveOriginOption = None,
    live_speed_: Annotated[
        str,
        typer.Option(
            "--live-speed",
            metavar="FACTOR|max",
            help="--live: simulate at this many times real time; max (or 0): as fast as it "
            "runs, still shown",
        ),
    ] = "1",
    live_wait: LiveWaitOption = WAIT_S,
    figures: FiguresOption = None,
    style: StyleOption = StyleName.default,
    width: WidthOption = None,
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
    speed = live_speed(live_speed_) if live else None
    if not (math.isfinite(live_wait) and 0 <= live_wait <= 3600):
        raise InputError(f"--live-wait {live_wait:g}: expected 0 to 3600 s")
    drawn = figure_style(style, width, figures)
    backend = backend_of(s, backend)
    if backend == "physics":
        require("physics")
    if live:
        require("live")
    if backend == "sim" and s.physics.disturbed() and not quiet:
        err.print("note: the physics: section is ignored by the kinematic simulator", markup=False)
    bar, update = _progress_callback(not (as_json or quiet))

    holder = InterruptsHeld("the results folder")
    with contextlib.ExitStack() as stack:
        stack.enter_context(compile_notice(not quiet))
        watch = None
        view = None
        stop = stack.enter_context(Interrupts(first=say_stopping_simulation))
        if speed is not None:
            view = stack.enter_context(_live_view(s, baseline, law_list, live_port, live_origin,
                                                  speed, live_wait, quiet))  # fmt: skip
        stack.enter_context(bar if bar is not None else contextlib.nullcontext())
        stack.enter_context(using(drawn))
        if view is not None and speed is not None:
            if not wait_for_client(view, live_wait, stop) and stop():
                err.print("interrupted before the run started: nothing written", markup=False)
                raise typer.Exit(130)
            watch = _watch(view, speed, stop)
        started = provenance.now()  # t = 0 of the run, of its live view and of its exports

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
            formats=drawn.saved_as,
            backend=backend,
            seeds=seeds,
            laws=law_list,
            label=label,
            source=scenario_file(scenario),
            watch=watch,
            started=started,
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
    first = next(iter(summary["variants"]))  # the scenario's own law, or the first of --laws
    failed = any(not v["pass"] for n, v in summary["variants"].items() if n == first != "baseline")
    spread = (summary.get("seeds") or {}).get("variants", {}).get(first)
    if spread is not None:
        failed = failed or spread["passed"] < spread["runs"]
    diverged = any(v["diverged"] for v in summary["variants"].values())
    if check and (failed or diverged):
        raise typer.Exit(1)


def _live_view(
    s: Any,
    baseline: bool,
    laws: list[str] | None,
    port: int,
    origins: list[str] | None,
    speed: float,
    wait: float,
    quiet: bool,
) -> contextlib.AbstractContextManager[Any]:
    """The live view of the run's variants (`formctl.cli.live.live_view`)."""
    from formctl.experiments.run import variants_of
    from formctl.trajectory import dense_points

    names, _ = variants_of(s, baseline, laws)
    pace = "as fast as it runs" if speed == float("inf") else f"at {speed:g}× real time"
    what = f"simulating {pace} once a client subscribes (starts anyway after {WAIT_S:g} s)"
    path = dense_points(s.trajectory)[::10]
    return live_view(names, s.formation.robots, path, port, origins or [], what, quiet)


def _watch(view: Any, speed: float, stop: Any) -> Any:
    """The run's `formctl.experiments.run.run_experiment` ``watch``: each tick paced to
    ``speed`` × real time and shown on ``view``; a held stop signal ends the simulation at the
    next tick (interrupted, as a run is)."""
    from formctl.live import Pace, feed

    pace = Pace(speed)

    def watch(batch: Any, epoch: float) -> Any:
        show = feed(view, batch, epoch, pace)

        def observe(*tick: Any) -> None:
            if stop():
                raise KeyboardInterrupt
            show(*tick)

        return observe

    return watch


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
