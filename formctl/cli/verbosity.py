"""``-q/--quiet`` and ``-v/--verbose``, on every command (`formctl.cli.lazy` adds both).

* quiet: on success the command prints at most one line on stdout, the path of what it wrote
  (`result`), or nothing where it writes no output folder or file; notes, tables, progress and
  the compile notice are silenced (the consoles `formctl.cli.common.err` and ``out`` are
  ``quiet``); errors still print, one line each (`error`).
* verbose: the records of the ``formctl`` logger at INFO and above on stderr, with the time
  since the command started: the resolved parameters, each phase and how long it took
  (`formctl.timing.phase`), the command's total time.

Only the CLI configures logging; the library logs through ``logging.getLogger(__name__)``.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

try:  # typer ≥ 0.2x carries its own copy of click
    from typer._click.exceptions import UsageError
except ImportError:  # pragma: no cover  (older typer on click)
    from click.exceptions import UsageError  # type: ignore[assignment]

if TYPE_CHECKING:
    from rich.console import Console

#: The consoles ``-q`` silences: ``err`` and ``out`` of `formctl.cli.common`, which puts them here.
CONSOLES: dict[str, Console] = {}

#: The options added to every command (click parameters, `options`).
QUIET_HELP = "print only the path of what was written (errors still on stderr)"
VERBOSE_HELP = "log the resolved parameters, each phase's time and the total on stderr"

log = logging.getLogger("formctl.cli")
_root = logging.getLogger("formctl")

_state = {"quiet": False, "verbose": False}
_handler: logging.Handler | None = None


def quiet() -> bool:
    """Whether the running command was given ``-q``."""
    return _state["quiet"]


def verbose() -> bool:
    """Whether the running command was given ``-v``."""
    return _state["verbose"]


def options() -> list[Any]:
    """The ``-q/--quiet`` and ``-v/--verbose`` click parameters (the same two objects for
    every command: click keeps what they parse in each command's context)."""
    global _OPTIONS
    if _OPTIONS is None:
        from typer.main import get_command

        holder = typer.Typer(add_completion=False)

        @holder.command()
        def _both(
            quiet: Annotated[
                bool,
                typer.Option(
                    "--quiet", "-q", help=QUIET_HELP, callback=_set("quiet"),
                    is_eager=True, expose_value=False,
                ),
            ] = False,
            verbose: Annotated[
                bool,
                typer.Option(
                    "--verbose", "-v", help=VERBOSE_HELP, callback=_set("verbose"),
                    is_eager=True, expose_value=False,
                ),
            ] = False,
        ) -> None:  # fmt: skip
            """Only a holder of the two options."""

        _OPTIONS = list(get_command(holder).params)
    return _OPTIONS


_OPTIONS: list[Any] | None = None


def _set(which: str) -> Any:
    def callback(ctx: typer.Context, value: bool) -> bool:
        seen = ctx.meta.setdefault("formctl.verbosity", {})
        seen[which] = bool(value)
        if len(seen) == 2:
            apply(ctx, seen["quiet"], seen["verbose"])
        return value

    return callback


def apply(ctx: Any, q: bool, v: bool) -> None:
    """Set the consoles and the ``formctl`` logger for one command (``ctx``: its click
    context, which logs the total time when it closes, then puts both back as they are
    without options: a program or test that goes on in the same process is not quiet)."""
    if q and v:
        raise UsageError("-q/--quiet and -v/--verbose exclude each other", ctx)
    _state["quiet"], _state["verbose"] = q, v
    for console in CONSOLES.values():
        console.quiet = q
    configure(v)
    ctx.call_on_close(reset)  # called after the one below, which is registered later
    if v:
        t0 = time.perf_counter()
        name = ctx.command_path
        ctx.call_on_close(lambda: log.info("%s: %.3f s in all", name, time.perf_counter() - t0))


def reset() -> None:
    """Neither quiet nor verbose (the state between commands)."""
    _state["quiet"] = _state["verbose"] = False
    for console in CONSOLES.values():
        console.quiet = False
    configure(False)


class _Since(logging.Formatter):
    """``  0.412 s formctl.experiments.run: simulate: 0.398 s``: time since the command began."""

    def __init__(self) -> None:
        super().__init__()
        self.t0 = time.perf_counter()

    def format(self, record: logging.LogRecord) -> str:
        return f"{time.perf_counter() - self.t0:7.3f} s {record.name}: {record.getMessage()}"


def configure(v: bool) -> None:
    """The ``formctl`` logger: INFO and above to stderr (``v``), else WARNING and above
    through Python's last-resort handler (a library warning still shows)."""
    global _handler
    if _handler is not None:
        _root.removeHandler(_handler)
        _handler = None
    if v:
        _handler = logging.StreamHandler(_Stderr())
        _handler.setFormatter(_Since())
        _root.addHandler(_handler)
        _root.setLevel(logging.INFO)
        _root.propagate = False
    else:
        _root.setLevel(logging.WARNING)
        _root.propagate = True


class _Stderr:
    """sys.stderr as it is at each write (a test's captured stream, a replaced one)."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


def error(line: str) -> None:
    """One error line on stderr, quiet or not."""
    err = CONSOLES["err"]
    was, err.quiet = err.quiet, False
    try:
        err.print(line, markup=False)
    finally:
        err.quiet = was


def result(path: str | Path, line: str | None = None) -> None:
    """What a command wrote: its path alone on stdout when quiet, else ``line`` (default: the
    path) through the output console."""
    if quiet():
        sys.stdout.write(f"{path}\n")
        sys.stdout.flush()
    else:
        CONSOLES["out"].print(line if line is not None else str(path), markup=False)


def parameters(what: str, values: dict[str, Any]) -> None:
    """Log the resolved parameters of ``what`` (a command's, a scenario's) at INFO."""
    if log.isEnabledFor(logging.INFO):
        text = ", ".join(f"{k}={v!r}" for k, v in values.items())
        log.info("%s: %s", what, text)
