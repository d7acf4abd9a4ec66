"""The formctl command line: the only place that prints, parses options and sets exit codes.

Commands live in submodules that add themselves to `app`: `formctl.cli.run` (run, validate,
schema), `formctl.cli.sweep`, `formctl.cli.report`, `formctl.cli.robots` (drive, emulate).
Library errors (`formctl.errors.FormctlError`) become one line per problem on stderr and the
error's fixed exit code.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar

import typer
from rich.console import Console

from formctl.errors import FormctlError

app = typer.Typer(
    name="formctl",
    help="Adaptive formation control experiments: simulate, sweep, report, drive e-pucks.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)

F = TypeVar("F", bound=Callable[..., Any])


def fail(exc: FormctlError) -> typer.Exit:
    """Print every problem of ``exc`` on its own line; the exit carrying its code."""
    for line in exc.problems:
        err.print(f"error: {line}", markup=False)
    return typer.Exit(exc.exit_code)


def handles_errors(fn: F) -> F:
    """Decorator for commands: FormctlError → clear lines + exit code; Ctrl-C → 130."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        # SIGTERM ends a command like Ctrl-C does: through the same clean-up paths.
        previous = _on_sigterm(_terminate)
        try:
            return fn(*args, **kwargs)
        except FormctlError as exc:
            raise fail(exc) from None
        except KeyboardInterrupt:
            err.print("interrupted", markup=False)
            raise typer.Exit(130) from None
        finally:
            if previous is not None:
                _on_sigterm(previous)

    return wrapper  # type: ignore[return-value]


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


class InterruptsHeld:
    """Holds Ctrl-C and SIGTERM while a block completes (a second one interrupts at once).

    ``with holder:`` … then ``holder.held`` says whether an interrupt arrived meanwhile; the
    caller finishes cleanly and exits 130 itself.
    """

    def __init__(self, what: str):
        self.what = what
        self.held: list[int] = []
        self._previous: list[Any] = []

    def _hold(self, signum: int, frame: object) -> None:
        if self.held:
            raise KeyboardInterrupt
        self.held.append(signum)
        err.print(f"finishing {self.what} first (interrupt again to abandon it)", markup=False)

    def __enter__(self) -> InterruptsHeld:
        try:
            self._previous = [signal.signal(s, self._hold) for s in (signal.SIGINT, signal.SIGTERM)]
        except ValueError:  # not the main thread: nothing to hold
            self._previous = []
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous:
            signal.signal(signal.SIGINT, self._previous[0])
            signal.signal(signal.SIGTERM, self._previous[1])


def _on_sigterm(handler: Any) -> Any:
    """Install a SIGTERM handler; returns the previous one, or None where signals cannot be
    handled (outside the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


# Command modules register themselves on import.
from formctl.cli import report as _report  # noqa: E402,F401
from formctl.cli import robots as _robots  # noqa: E402,F401
from formctl.cli import run as _run  # noqa: E402,F401
from formctl.cli import sweep as _sweep  # noqa: E402,F401


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except BrokenPipeError:  # `formctl … | head`
        sys.stderr.close()
        sys.exit(0)
