"""`formctl init DIR`: start a project folder with the built-in scenarios."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

import typer

from formctl import builtin
from formctl.cli.common import app, err, handles_errors, out
from formctl.cli.verbosity import quiet, result
from formctl.errors import InputError, RunError

INIT_HELP = """Start a project: copy the built-in scenarios, comments and all, into
DIR/scenarios/ (DIR is created; an existing scenario file is never overwritten) and make
DIR/results/. Inside DIR, `formctl run` then uses scenarios/column3.yaml.
"""


@app.command(help=INIT_HELP)
@handles_errors
def init(
    folder: Annotated[Path, typer.Argument(metavar="DIR", help="the project folder")],
    force: Annotated[
        bool, typer.Option("--force", help="overwrite scenario files that exist already")
    ] = False,
) -> None:
    files = builtin.files()
    if not files:
        raise RunError(f"{builtin.BUILTIN_DIR}: no built-in scenarios (a broken install?)")
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder")
    target = folder / "scenarios"
    clash = [f.name for f in files if (target / f.name).exists()]
    if clash and not force:
        raise InputError(
            f"{target}: {', '.join(clash)} exist already; edit them, or pass --force to "
            "replace them with the built-in ones"
        )
    try:
        target.mkdir(parents=True, exist_ok=True)
        (folder / "results").mkdir(exist_ok=True)
        for f in files:
            shutil.copyfile(f, target / f.name)
    except OSError as exc:
        raise RunError(f"{folder}: cannot write there: {exc.strerror or exc}") from None
    if quiet():
        result(folder)
    for f in files:
        out.print(f"{target / f.name}", markup=False)
    err.print(f"{len(files)} scenarios in {target}; next: cd {folder} && formctl run", markup=False)
