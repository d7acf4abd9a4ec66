"""`formctl report`: one page (and Markdown) of every run and sweep in results/.

formctl report                           # results/ → results/report/index.html + report.md
formctl report --self-contained          # one index.html that opens anywhere, alone
formctl report results/column3 results/sweeps/column3-mu    # a chosen subset
formctl report --compare RUN_A RUN_B     # → results/report/compare.html + compare.md
formctl report --format md               # Markdown only
formctl report --json                    # the index as JSON on stdout, nothing written
"""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from formctl.cli.common import ForceOption, app, err, handles_errors, out
from formctl.cli.figure_options import StyleName, StyleOption, WidthOption, figure_style
from formctl.errors import InputError
from formctl.figures.style import using
from formctl.report.read.compare import compare, compare_json
from formctl.report.read.entries import Entry, RunEntry, SweepEntry
from formctl.report.read.index import generated_at, index_json
from formctl.report.read.scan import folder_holding, scan
from formctl.report.read.select import describe, parse_since, select
from formctl.report.sections.compare import compare_blocks
from formctl.report.sections.drawn import FIGURES, Kept, keeping
from formctl.report.sections.page import report_blocks
from formctl.report.sections.text import exact
from formctl.report.sections.write import check_target, write_outputs


class Format(StrEnum):
    html = "html"
    md = "md"
    both = "both"


STYLE = {
    "PASS": "green",
    "PARTIAL": "yellow",
    "FAIL": "red",
    "DIVERGED": "yellow",
    "INCOMPLETE": "magenta",
    "INTERRUPTED": "magenta",
    "UNREADABLE": "dim",
    "UNKNOWN": "dim",
}


def _n(k: int, word: str) -> str:
    """``1 run``, ``2 runs``."""
    return f"{k} {word}{'' if k == 1 else 's'}"


def _verdict(e: Entry) -> str:
    v = e.overall if isinstance(e, RunEntry | SweepEntry) else "UNREADABLE"
    if e.state == "unreadable":
        v = "UNREADABLE"
    return f"[{STYLE.get(v, 'default')}]{v}[/]"


def _summary_table(entries: list[Entry]) -> Table:
    runs = sum(isinstance(e, RunEntry) and e.state != "unreadable" for e in entries)
    sweeps = sum(isinstance(e, SweepEntry) and e.state != "unreadable" for e in entries)
    bad = sum(e.state == "unreadable" for e in entries)
    t = Table(title=f"{_n(runs, 'run')}, {_n(sweeps, 'sweep')}, {bad} unreadable (newest first)")
    t.add_column("date", no_wrap=True)
    t.add_column("folder", no_wrap=True)
    t.add_column("verdict", no_wrap=True)
    t.add_column("note", min_width=16)
    for e in entries:
        when = e.created.strftime("%Y-%m-%d %H:%M") if e.created else "—"
        note = e.reason
        if isinstance(e, RunEntry) and e.state == "complete":
            imp = e.improvement()["path_deviation"]
            note = f"path deviation {imp:.3g}× smaller than baseline" if imp else ""
        kind = "sweep " if isinstance(e, SweepEntry) else ""
        t.add_row(when, escape(f"{kind}{e.name}"), _verdict(e), escape(note))
    return t


@app.command()
@handles_errors
def report(
    paths: Annotated[
        list[Path] | None,
        typer.Argument(help="run or sweep folders, or folders holding them (default: results/)"),
    ] = None,
    compare_: Annotated[
        bool, typer.Option("--compare", help="compare the given runs side by side")
    ] = False,
    format_: Annotated[
        Format, typer.Option("--format", help="html, md (+ PNGs) or both")
    ] = Format.both,
    linked: Annotated[
        bool,
        typer.Option(
            "--linked/--self-contained",
            help="linked: thumbnails and large files linked to the results folders (a page "
            "of hundreds of runs opens at once, on this machine); self-contained: one HTML file "
            "holding every figure, that opens anywhere alone",
        ),
    ] = True,
    as_json: Annotated[
        bool, typer.Option("--json", help="print the index (or comparison) as JSON; write nothing")
    ] = False,
    out_dir: Annotated[
        Path | None, typer.Option("--out", help="report folder (default: <results>/report)")
    ] = None,
    results: Annotated[
        Path, typer.Option("--results", help="results root scanned when no path is given")
    ] = Path("results"),
    regenerate: Annotated[
        bool,
        typer.Option(
            "--regenerate/--no-regenerate",
            help="draw figures a run folder lacks from its timeseries.csv",
        ),
    ] = True,
    title: Annotated[str, typer.Option("--title", help="title of the page")] = "formctl report",
    since: Annotated[
        str | None,
        typer.Option(
            "--since", metavar="WHEN", help="only folders created since: 2026-12-01, 36h, 7d"
        ),
    ] = None,
    last: Annotated[
        int | None, typer.Option("--last", min=1, help="only the newest N folders")
    ] = None,
    scenario: Annotated[
        list[str] | None,
        typer.Option("--scenario", metavar="NAME", help="only this scenario's folders; repeatable"),
    ] = None,
    tag: Annotated[
        list[str] | None,
        typer.Option(
            "--tag", metavar="TAG", help="only folders tagged TAG; repeatable: all of them"
        ),
    ] = None,
    style: StyleOption = StyleName.default,
    width: WidthOption = None,
    force: ForceOption = False,
) -> None:
    """Build the report of runs and sweeps: index with verdicts, per-run and per-sweep sections.
    --style and --width draw the run figures the report draws itself (of a run written with
    --no-plots); figures in the folders are shown as they were written. With SOURCE_DATE_EPOCH
    set (seconds since 1970, UTC) the report says it was generated then, so a rebuild of
    unchanged folders gives the same bytes."""
    drawn = figure_style(style, width, None)
    generated = generated_at()  # before anything is written: a SOURCE_DATE_EPOCH that is no time
    roots = list(paths) if paths else [results]
    if not paths and not results.exists():
        raise InputError(f"{results}: no such folder — run `formctl run` first, or give folders")
    target = out_dir if out_dir is not None else results / "report"
    if not as_json:
        check_target(target, force)
    holder = None if as_json else folder_holding(target)
    if holder is not None:
        kind, folder = holder
        raise InputError(
            f"--out {target}: inside the {kind} folder {folder}; a report there would hide "
            "it from later reports: choose a folder outside it"
        )
    formats = ("html", "md") if format_ is Format.both else (format_.value,)
    if compare_:
        if not paths:
            raise InputError("--compare needs the run folders to compare")
        ordered: list[Entry] = []  # in the order given (A, B, …), each path newest first
        for p in paths:
            ordered += [
                e for e in scan([p], exclude=[target]) if e.path not in {o.path for o in ordered}
            ]
        c = compare(ordered)
        if as_json:
            sys.stdout.write(json.dumps(compare_json(c), indent=2) + "\n")
            return
        written = write_outputs(
            compare_blocks(c, target, generated),
            target,
            "formctl report — compare",
            "compare.html",
            "compare.md",
            "compare-figures",
            formats,
            not linked,
        )
        t = Table(title=f"{len(c.differences)} scenario fields differ")
        t.add_column("field")
        for lab, e in zip(c.labels, c.runs, strict=True):
            t.add_column(escape(f"{lab}: {e.name}"))
        for k, vals in c.differences:
            t.add_row(escape(k), *[escape(exact(v)) for v in vals])
        out.print(t)
        quiet_result(target, written)
        return
    when = parse_since(since) if since is not None else None
    entries = select(scan(roots, exclude=[target]), when, last, scenario or [], tag or [])
    if as_json:
        sys.stdout.write(json.dumps(index_json(entries, roots, generated), indent=2) + "\n")
        return
    if not entries:
        err.print(
            f"warning: no run or sweep folders under {', '.join(map(str, roots))}", markup=False
        )
    selection = describe(when, last, scenario or [], tag or [])
    store = Kept(target / FIGURES) if linked else None  # a self-contained page keeps none
    with using(drawn), keeping(store):
        blocks = report_blocks(
            entries, roots, target, title, generated, regenerate, selection, linked
        )
    written = write_outputs(
        blocks, target, title, "index.html", "report.md", FIGURES, formats, not linked, store
    )
    out.print(_summary_table(entries))
    quiet_result(target, written)


def quiet_result(target: Path, written: list[Path]) -> None:
    """The files written, one line each, or with ``-q`` the report's folder alone."""
    from formctl.cli import verbosity

    if verbosity.quiet():
        verbosity.result(target)
    for p in written:
        out.print(f"written: {p}", markup=False)
