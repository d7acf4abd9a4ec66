"""`formctl list`: the run, sweep, evaluate and drive folders under a results root, found by
name, tag, scenario and date (`formctl.report.read.listing`)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from formctl.cli.common import app, err, handles_errors, out
from formctl.errors import InputError


@app.command(name="list")
@handles_errors
def list_runs(
    results: Annotated[Path, typer.Option("--results", help="the results root to look in")] = Path(
        "results"
    ),
    name: Annotated[
        str | None, typer.Option("--name", metavar="TEXT", help="a part of the run's name")
    ] = None,
    tag: Annotated[
        list[str] | None,
        typer.Option("--tag", metavar="TAG", help="runs with this tag; repeatable: all of them"),
    ] = None,
    scenario: Annotated[
        str | None, typer.Option("--scenario", metavar="NAME", help="runs of this scenario")
    ] = None,
    since: Annotated[
        str | None,
        typer.Option("--since", metavar="WHEN", help="made at or after: 2026-12-01, …T14:30, 7d"),
    ] = None,
    until: Annotated[
        str | None,
        typer.Option("--until", metavar="WHEN", help="made at or before (a date: all of it)"),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the rows as JSON")] = False,
) -> None:
    """List the run, sweep, evaluate and drive folders, newest first, from their summary.json;
    a folder that cannot be read is listed as damaged, with the reason."""
    from rich.markup import escape
    from rich.table import Table

    from formctl.report.read.listing import find, parse_until
    from formctl.report.read.select import parse_since

    if not results.is_dir():
        raise InputError(f"--results {results}: no such folder")
    rows = find(
        results,
        name=name,
        tags=tag or [],
        scenario=scenario,
        since=None if since is None else parse_since(since),
        until=None if until is None else parse_until(until),
    )
    if as_json:
        sys.stdout.write(json.dumps([r.as_dict() for r in rows], indent=2) + "\n")
        return
    if not rows:
        err.print(f"no folders under {results} match", markup=False)
        return
    table = Table(title=f"{len(rows)} folders under {escape(str(results))}")
    for col in ("created", "kind", "scenario", "name", "tags", "verdict", "folder"):
        table.add_column(col, no_wrap=col in ("created", "kind"), overflow="fold")
    for r in rows:
        when = r.created.strftime("%Y-%m-%d %H:%M") if r.created else "—"
        verdict = r.verdict if r.kind != "damaged" else r.reason
        if r.status and r.status != "complete":
            verdict = f"{r.status.upper()} {verdict}".strip()
        table.add_row(
            when, r.kind, escape(r.scenario or "—"), escape(r.name or ""),
            escape(", ".join(r.tags)), escape(verdict), escape(str(r.path)),
        )  # fmt: skip
    out.print(table)
