"""The formctl command line: the only place that prints, parses options and sets exit codes.

Commands are listed in `COMMANDS` (`formctl.cli.commands`): (name, module, one-line help).
``formctl --help`` and shell completion of command names read only this table; the first time a
command runs, its module is imported and its ``@app.command()`` registers it on
`formctl.cli.common.app` (`formctl.cli.lazy.LazyGroup` does this). So a command's heavy stack
(numpy, numba, pandas, matplotlib, the serial link, the report) loads only when that command
runs, and ``--help``, ``validate`` and ``schema`` start with typer, rich, pydantic and yaml
alone.

**Adding a command** is one row in `formctl.cli.commands` plus the module that defines it::

    ("run", "formctl.cli.run", "Simulate a scenario with and without the adaptive contour."),

with, in ``formctl/cli/run.py``, ``from formctl.cli.common import app`` and
``@app.command()`` on the function named ``run`` (or ``@app.command(name="run")``). Keep
optional stacks (OpenCV, MuJoCo, pyarrow) inside the command function: the module loads for
that command's ``--help`` too. Its examples go in `formctl.cli.examples`.
``tests/cli/test_first.py`` checks that every row's module registers its command, that no
module registers a command missing here, and that every command has its examples. What the
commands share is in `formctl.cli.common`.

`main` installs the stop-signal handling (SIGTERM, SIGHUP, SIGQUIT end like Ctrl-C: exit 130;
those of them the platform has, `formctl.posix.signals`) first, before a command module is
imported (a few tenths of a second), so that a signal in that window ends the command cleanly
too; ``formctl.cli.app`` is the typer app.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from typing import Any

from formctl import posix
from formctl.cli.commands import COMMANDS, hold_collector, resume_collector

__all__ = ["COMMANDS", "app", "main", "resume_collector"]

#: The stop signals `main` catches before a command takes over (those this platform has).
_EARLY = posix.signals("SIGTERM", "SIGHUP", "SIGQUIT")


def _early_stop(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _app() -> Any:
    """The typer app (`formctl.cli.lazy.LazyGroup` imports a command's module when it runs)."""
    from formctl.cli.common import app

    return app


def __getattr__(name: str) -> Any:
    if name == "app":
        return _app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: BLAS threads for the command's process, unless the user chose (`main`).
BLAS_THREADS = "1"


def main() -> None:
    """Console-script entry point (also ``python -m formctl``).

    One BLAS thread unless ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` say otherwise: the
    largest product formctl asks of BLAS is a ~130 × 130 matrix (the noise bound's Lyapunov
    sum, `formctl.stability`), too small for threads to pay; numpy's and scipy's OpenBLAS each
    start a pool of threads that spin after every call, which took 6 % of a 1000-point sweep's
    CPU and competed with ``--workers`` for the cores (perf). Set before numpy is imported."""
    if "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ:
        os.environ["OPENBLAS_NUM_THREADS"] = BLAS_THREADS
    for sig in _EARLY:
        signal.signal(sig, _early_stop)
    hold_collector()  # while the command's module loads: `resume_collector`
    try:
        try:
            _app()(prog_name="formctl")
        except KeyboardInterrupt:  # a stop signal before a command took over its handling
            print("interrupted", file=sys.stderr)
            sys.exit(130)
        except BrokenPipeError:  # `formctl … | head`
            sys.stderr.close()
            sys.exit(0)
    except SystemExit as done:  # typer ends every command so
        _exit_now(done.code)
        raise


def _exit_now(code: object) -> None:
    """End the process with ``code`` once the command is done, without tearing the interpreter
    down, or return (and Python exits as usual) where that would lose anything.

    Freeing every module, array and compiled function one by one took 0.15–0.2 s after each
    command had written its last byte (a 3.4 s sweep, a 1 s run). The exit handlers still run
    (`atexit`: process pools, Dask clients, logging, temporary folders) and the standard streams
    are flushed; the files formctl writes are closed and synced before. Only a plain exit with
    no other thread alive goes this way: a thread still running is joined by the usual exit,
    a code that is not an int (a message) is printed by it, and a profiler or tracer
    (``python -m cProfile -m formctl``, coverage) writes its results when `main` returns."""
    if not (code is None or type(code) is int) or threading.active_count() > 1:
        return
    if sys.getprofile() is not None or sys.gettrace() is not None:
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
    except (OSError, ValueError):  # a closed or broken stream: Python's exit reports it
        return
    os._exit(code or 0)
