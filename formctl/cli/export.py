"""`formctl export`, `formctl animate`, `formctl evaluate`: a run taken to other tools, shown
moving, and external recordings judged like a run."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Annotated

import typer

from formctl.cli.common import (
    ForceOption,
    NameOption,
    NoteOption,
    SetOption,
    TagOption,
    app,
    brief_json,
    comparison_table,
    err,
    handles_errors,
    load,
    out,
    scenario_file,
    verdict_text,
)
from formctl.cli.complete import EXPORT_FORMATS, choices, scenarios
from formctl.cli.extras import EXTRAS, require
from formctl.cli.progress import Steps
from formctl.cli.verbosity import result


def needs(what: str) -> None:
    """Exit 2 with one line naming the extra when a library of ``what`` is not installed
    (`formctl.cli.extras`)."""
    require(what)


@app.command()
@handles_errors
def export(
    run_dir: Annotated[Path, typer.Argument(help="a run folder (results/<scenario>/<stamp>)")],
    fmt: Annotated[
        str,
        typer.Option(
            "--format",
            "-f",
            help="mcap | rosbag2 | parquet | csv-wide",
            autocompletion=choices(EXPORT_FORMATS),
        ),
    ] = "mcap",
    out_path: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="file (or bag folder) to write, or a folder to write it in; default: the run",
        ),
    ] = None,
    force: ForceOption = False,
) -> None:
    """Export a run: Foxglove (mcap), ROS 2 (rosbag2), pandas (parquet), PlotJuggler (csv-wide)."""
    from formctl.results.export.write import FORMATS, export_run

    if fmt in EXTRAS:
        needs(fmt)
    with Steps(f"export {fmt}", "ticks") as step:
        done = export_run(run_dir, fmt, out_path, force, progress=step)
    total = sum(done.counts.values())
    what = "rows" if fmt in ("parquet", "csv-wide") else f"messages on {len(done.counts)} topics"
    err.print(f"{fmt}: {total} {what} — open with {FORMATS[fmt][0]}", markup=False)
    result(done.path)


@app.command()
@handles_errors
def animate(
    run_dir: Annotated[Path, typer.Argument(help="a run folder (results/<scenario>/<stamp>)")],
    gif: Annotated[bool, typer.Option("--gif", help="a GIF (Pillow) instead of an MP4")] = False,
    fps: Annotated[float, typer.Option("--fps", help="frames per second of video")] = 20.0,
    speed: Annotated[
        float, typer.Option("--speed", help="simulated seconds per second of video (1: real time)")
    ] = 2.0,
    width: Annotated[int, typer.Option("--width", help="frame width [px]")] = 960,
    out_path: Annotated[
        Path | None, typer.Option("--out", help="file to write, or a folder to write it in")
    ] = None,
    force: ForceOption = False,
) -> None:
    """Animate a run: the robots moving, adaptive and baseline side by side (MP4 or GIF)."""
    from formctl.experiments.animate import animate_run

    kind = "gif" if gif else "mp4"
    needs(kind)
    with Steps(f"animate {kind}", "frames") as step:
        a = animate_run(run_dir, kind, fps, speed, width, out_path, force, progress=step)
    err.print(f"{kind}: {a.frames} frames of {a.width}×{a.height} px at {fps:g} fps", markup=False)
    result(a.path)


def _judged(recording: dict[str, object]) -> str:
    """``judged: robot 0 from /adaptive/robot0/pose, … (variant adaptive)``: the sources the
    verdict saw."""
    mapping = recording["mapping"]
    assert isinstance(mapping, dict)
    pairs = sorted(mapping.items(), key=lambda kv: kv[1])
    variant = recording.get("variant")
    of = f" (variant {variant})" if variant else ""
    if all(src == str(i) for src, i in pairs):
        return f"judged: the recording's robots {', '.join(src for src, _ in pairs)}{of}"
    return "judged: " + ", ".join(f"robot {i} from {src}" for src, i in pairs) + of


def mapping(items: list[str] | None) -> dict[str, int] | None:
    from formctl.errors import InputError

    if not items:
        return None
    mapping: dict[str, int] = {}
    for item in items:
        src, sep, idx = item.rpartition("=")
        if not sep or not src or not re.fullmatch(r"[0-9]{1,6}", idx.strip()):
            raise InputError(f"--map {item!r}: expected SOURCE=INDEX (e.g. /robot0/pose=0)")
        if src in mapping:
            raise InputError(f"--map {item!r}: {src!r} is mapped twice")
        mapping[src] = int(idx.strip())
    return mapping


@app.command()
@handles_errors
def evaluate(
    recording: Annotated[Path, typer.Argument(help="rosbag2 folder, .bag, .mcap, .csv or .jsonl")],
    scenario: Annotated[
        Path | None,
        typer.Option("--scenario", help="scenario YAML", autocompletion=scenarios),
    ] = None,
    set_: SetOption = None,
    map_: Annotated[
        list[str] | None,
        typer.Option("--map", help="SOURCE=INDEX: a topic, TF child frame or table robot → robot"),
    ] = None,
    variant: Annotated[
        str | None,
        typer.Option(
            "--variant",
            help="the variant of a formctl recording (timeseries.csv, an export) [the first]",
        ),
    ] = None,
    t0: Annotated[
        float | None, typer.Option("--t0", help="recording time of the scenario's t = 0 [s]")
    ] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write the figures")] = True,
    out_dir: Annotated[Path, typer.Option("--out", help="results root")] = Path("results"),
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    check: Annotated[
        bool, typer.Option("--check", help="exit 1 unless the verdict is PASS (UNVERIFIED fails)")
    ] = False,
    name: NameOption = None,
    tag: TagOption = None,
    note: NoteOption = None,
) -> None:
    """Judge an external recording by the scenario's criteria, like a run (backend: recording).

    Each robot needs a pose on evaluate.coverage of the steady ticks (default 95 %), else the
    verdict is UNVERIFIED; gaps longer than evaluate.max_gap_ticks stay missing, never
    interpolated. Exit 0 with any verdict, 1 with --check unless PASS, 2 for bad input."""
    from formctl.experiments.evaluate import evaluate_recording
    from formctl.results.label import RunLabel

    label = RunLabel.of(name, tag, note)
    if recording.is_dir() or recording.suffix in (".bag", ".mcap"):
        needs("recording")
    s = load(scenario, set_)
    outcome = evaluate_recording(
        recording, s, mapping(map_), out_dir, variant, t0, plots, label, scenario_file(scenario)
    )
    summary = outcome.summary
    why = summary.get("unverified")
    for i, r in summary["coverage"]["robots"].items():
        if r["long_gaps"]:
            err.print(
                f"robot {i}: {r['long_gaps']} gap(s) longer than "
                f"{summary['coverage']['max_gap_ticks']} ticks, longest {r['longest_gap_s']:.2f} s"
                " (not interpolated: missing, left out of the metrics)",
                markup=False,
            )
    if as_json:
        brief = brief_json(summary, outcome.folder) | {
            "unverified": why,
            "coverage": {i: r["coverage"] for i, r in summary["coverage"]["robots"].items()},
        }
        sys.stdout.write(json.dumps(brief, indent=2) + "\n")
    else:
        out.print(comparison_table(summary))
        out.print(_judged(summary["recording"]), markup=False)
        if why:
            out.print(f"UNVERIFIED: {why}", markup=False)
        result(outcome.folder, f"results: {outcome.folder}")
    main = next(iter(summary["variants"].values()))
    if check and verdict_text(main, summary.get("poses"), why) != "PASS":
        raise typer.Exit(1)
