"""What every formctl command shares: the app (`formctl.cli.lazy.app`, imported here for the
command modules), the consoles, error and signal handling, the scenario options and the
adaptive-vs-baseline comparison table.

Library errors (`formctl.errors.FormctlError`) become one line per problem on stderr and the
error's fixed exit code.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Callable, Iterator
from functools import wraps
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer
from rich.console import Console

from formctl import builtin, posix
from formctl.cli.complete import set_keys
from formctl.cli.lazy import app as app  # the app the commands register on
from formctl.cli.verbosity import CONSOLES, error, parameters
from formctl.errors import FormctlError, InputError
from formctl.printable import printable

if TYPE_CHECKING:  # imported where used: `formctl --help` needs neither
    from rich.table import Table

    from formctl.scenario import Scenario


class SafeConsole(Console):
    """A rich Console that shows every text it is given through `formctl.printable.printable`:
    a folder name or a description holding ``ESC[2J`` or an OSC 52 clipboard write prints as
    ``\\x1b[2J``, the terminal obeys nothing in it. Every string rich renders — `print`'s
    arguments, table cells and titles — goes through `Console.render_str`, the one override."""

    def render_str(self, text: str, **kwargs: Any) -> Any:
        return super().render_str(printable(text), **kwargs)


err = SafeConsole(stderr=True, highlight=False, soft_wrap=True)
out = SafeConsole(highlight=False, soft_wrap=True)
CONSOLES.update(err=err, out=out)  # ``-q`` silences both

F = TypeVar("F", bound=Callable[..., Any])


def one_line(text: str) -> str:
    """``text`` with control characters escaped (``\\n``, ``\\x00``): a problem that quotes the
    user's input stays one line."""
    return printable(text, lines=False)


def fail(exc: FormctlError) -> typer.Exit:
    """Print every problem of ``exc`` on its own line; the exit carrying its code."""
    for line in exc.problems:
        error(f"error: {one_line(line)}")
    return typer.Exit(exc.exit_code)


STOP_SIGNALS: tuple[signal.Signals, ...] = posix.signals("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
"""The signals that end a command like Ctrl-C: Ctrl-C, ``kill``, a closed terminal or ssh
session, Ctrl-\\ (those this platform has: Windows has the first two). Each ends through the
same clean-up paths (robots stopped, results kept) and exit code 130, whichever it was (its
name is printed and recorded)."""


def handles_errors(fn: F) -> F:
    """Decorator for commands: FormctlError → clear lines + exit code; Ctrl-C, SIGTERM, SIGHUP
    and SIGQUIT → 130."""

    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        # The other stop signals end a command like Ctrl-C does: through the same clean-up paths.
        with Interrupts(STOP_SIGNALS[1:]):
            try:
                parameters(fn.__name__, kwargs)
                return fn(*args, **kwargs)
            except FormctlError as exc:
                raise fail(exc) from None
            except KeyboardInterrupt:
                _say("interrupted", always=True)
                raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]


def _say(line: str, always: bool = False) -> None:
    """One line on stderr (``always``: quiet or not, `formctl.cli.verbosity.error`); a terminal
    that is gone (SIGHUP) must not turn a stop into a crash."""
    with contextlib.suppress(OSError):
        if always:
            error(line)
        else:
            err.print(line, markup=False)


def say_stopping_simulation(signum: int) -> None:
    """What `formctl run` and `formctl sweep` say when they hold a first stop signal: the
    simulation reads it between blocks of ticks (`formctl.sweep.exec.execute`)."""
    _say(
        f"{signal.Signals(signum).name}: stopping after the running block of ticks, keeping "
        "what finished (again to stop at once)"
    )


class Interrupts:
    """The one owner of the stop signals (`STOP_SIGNALS`), for a ``with`` block. Three uses:

    * ``Interrupts((signal.SIGTERM, …))``: the signals raise KeyboardInterrupt (`handles_errors`:
      SIGTERM, SIGHUP and SIGQUIT end a command through the same clean-up paths as Ctrl-C);
    * ``Interrupts(first=say)``: the first signal is held: ``say(signum)`` is called, the block
      goes on, and the holder (called, or its ``held`` and ``signal``) tells that a stop was
      asked for, e.g. a loop's stop flag read at each tick, or a folder that must be written
      whole (`InterruptsHeld`); a second signal raises KeyboardInterrupt at once.
    * ``Interrupts(first=say, pause=True)`` also takes Ctrl-Z (SIGTSTP): it only raises a flag
      (`pausing`); the loop that reads it brings the robots to a stop and then calls `suspend`,
      which suspends the process for real (SIGTSTP with its default action) and returns once it
      is continued (``fg``, SIGCONT). Where there is no SIGTSTP (Windows), nothing pauses.

    The previous handlers come back when the block ends. Outside the main thread, where signals
    cannot be handled, it does nothing.
    """

    def __init__(
        self,
        signals: tuple[signal.Signals, ...] = STOP_SIGNALS,
        first: Callable[[int], None] | None = None,
        pause: bool = False,
    ) -> None:
        self.signals = signals + (posix.signals("SIGTSTP") if pause else ())
        self.first = first
        self.held: list[int] = []
        self.pauses = 0
        self._pause_asked = False
        self._previous: list[Any] = []

    @property
    def signal(self) -> str | None:
        """Name of the first signal held (``"SIGINT"``, ``"SIGTERM"``), or None."""
        return signal.Signals(self.held[0]).name if self.held else None

    def __call__(self) -> str | None:
        """The stop flag: the held signal's name (truthy) once one arrived, else None."""
        return self.signal

    def pausing(self) -> bool:
        """True once Ctrl-Z (SIGTSTP) arrived and `suspend` was not called since."""
        return self._pause_asked

    def suspend(self) -> None:
        """Suspend the process now (the caller has stopped the robots); returns on SIGCONT."""
        self._pause_asked = False
        self.pauses += 1
        previous = signal.signal(signal.SIGTSTP, signal.SIG_DFL)
        try:
            os.kill(os.getpid(), signal.SIGTSTP)
        finally:
            signal.signal(signal.SIGTSTP, previous)

    def _handle(self, signum: int, frame: object) -> None:
        if signum == getattr(signal, "SIGTSTP", None):
            self._pause_asked = True
            return
        if self.first is None or self.held:
            raise KeyboardInterrupt
        self.held.append(signum)
        self.first(signum)

    def __enter__(self) -> Interrupts:
        try:
            self._previous = [signal.signal(s, self._handle) for s in self.signals]
        except ValueError:  # not the main thread: nothing to handle
            self._previous = []
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, previous in zip(self.signals, self._previous, strict=False):
            signal.signal(sig, previous)
        self._previous = []


class InterruptsHeld(Interrupts):
    """Holds the stop signals while a block completes (a second one interrupts at once).

    ``with holder:`` … then ``holder.held`` says whether an interrupt arrived meanwhile; the
    caller finishes cleanly and exits 130 itself.
    """

    def __init__(self, what: str):
        super().__init__(first=self._say)
        self.what = what

    def _say(self, signum: int) -> None:
        _say(f"finishing {self.what} first (interrupt again to abandon it)")


# --------------------------------------------------------------------------------------------
# scenario options

DEFAULT_SCENARIO = builtin.LOCAL_DEFAULT
#: What a scenario argument's help says about names and the default (`formctl.builtin.resolve`).
SCENARIO_HELP = (
    "a scenario file, or the name of a built-in one (column3, polyline3, …); "
    "default: scenarios/column3.yaml here, else the built-in column3"
)

#: ``--force`` of every command that writes to a path the user names (`formctl.results.target`)
ForceOption = Annotated[
    bool,
    typer.Option("--force", help="replace an existing file at the output path"),
]

SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        metavar="FIELD=VALUE",
        help="override a field: dotted.key=value (value parsed as YAML); repeatable",
        autocompletion=set_keys,
    ),
]

#: ``--name``, ``--tag`` and ``--note`` of the commands that write a run folder
#: (`formctl.results.label.RunLabel`).
NameOption = Annotated[
    str | None,
    typer.Option(
        "--name",
        metavar="TEXT",
        help="name the run: in summary.json, the report and the folder's name "
        "(results/<scenario>/<stamp>-<name>)",
    ),
]
TagOption = Annotated[
    list[str] | None,
    typer.Option("--tag", metavar="TAG", help="tag the run (summary.json, report); repeatable"),
]
NoteOption = Annotated[
    str | None,
    typer.Option("--note", metavar="TEXT", help="a note on the run (summary.json, report)"),
]


def scenario_file(arg: Path | None) -> Path:
    """The file a scenario argument means (`formctl.builtin.resolve`); an InputError naming the
    built-in scenarios when it is neither a file nor a built-in name."""
    path = builtin.resolve(arg)
    if not path.exists():
        raise InputError(f"{arg}: no such file or built-in scenario ({builtin.missing_hint()})")
    return path


def load(path: Path | None, sets: list[str] | None) -> Scenario:
    """The scenario the user means (`scenario_file`) with its ``--set`` overrides."""
    from formctl.scenario import load_scenario

    return load_scenario(scenario_file(path), sets or [])


#: What `compile_notice` says, once, when numba starts compiling.
COMPILE_NOTICE = "compiling the simulation kernels once, about 20 s (cached for later runs)"


@contextlib.contextmanager
def compile_notice(enabled: bool = True) -> Iterator[None]:
    """For a ``with`` block: one line on stderr (`COMPILE_NOTICE`), terminal or not, at the
    moment numba starts compiling a function during the block, at most once; nothing when
    every kernel loads from numba's cache (or was compiled already in this process).

    numba broadcasts its ``"numba:compile"`` event (`numba.core.event`, its event API) when a
    dispatcher compiles a signature, after its cache had no entry for it; a load from the
    cache broadcasts nothing. Kernels compiled in worker processes (a physics sweep, a Dask
    cluster) compile there, unannounced."""
    if not enabled:
        yield
        return
    from numba.core import event

    class Notice(event.Listener):
        said = False

        def on_start(self, ev: event.Event) -> None:
            if not self.said:
                self.said = True
                _say(COMPILE_NOTICE)

        def on_end(self, ev: event.Event) -> None:
            pass

    with event.install_listener("numba:compile", Notice()):
        yield


# --------------------------------------------------------------------------------------------
# a run's results on the terminal


def verdict_text(v: dict[str, Any], poses: str | None = None, why: str | None = None) -> str:
    """PASS | FAIL | DIVERGED at t s | UNVERIFIED (metrics measured on ``poses`` that cannot
    judge, `formctl.results.schema.UNVERIFIED`, or ``why``: ``summary.json`` ``unverified``), of
    one variant of ``summary.json``."""
    from formctl.results.schema import unverified

    if v.get("diverged"):
        return f"DIVERGED at {v['diverged_at_s']:.2f} s"
    if unverified(poses, why):
        return "UNVERIFIED"
    return "PASS" if v.get("pass") else "FAIL"


def measured_text(summary: dict[str, Any]) -> str:
    """``measured on camera poses`` (``, truth udp://…``): what a run's metrics saw."""
    poses = summary.get("poses")
    if poses is None:
        return ""
    truth = summary.get("truth")
    return f"measured on {poses} poses" + (f" (truth {truth})" if truth else "")


def comparison_table(summary: dict[str, Any]) -> Table:
    """metric | one column per variant | criterion, with the verdicts (rows: `schema.TABLE`;
    a row no variant measured, e.g. formation error for a formation of one, is left out)."""
    from rich.table import Table

    from formctl.results.schema import TABLE

    variants = summary["variants"]
    names = list(variants)
    measured = measured_text(summary)
    table = Table(
        title=f"{summary['scenario']} — steady regime t ≥ {summary['parameters']['settle']:g} s"
        + (f", {measured}" if measured else ""),
    )
    table.add_column("metric")
    for n in names:
        table.add_column(n, justify="right")
    table.add_column("criterion", justify="right")
    for m in TABLE:
        if all(variants[n].get(m.key) is None for n in names):
            continue
        crit = f"≤ {summary['criteria'][m.criterion]:g} {m.unit}" if m.criterion else ""
        table.add_row(m.label, *[m.fmt(variants[n].get(m.key)) for n in names], crit)
    poses, why = summary.get("poses"), summary.get("unverified")
    table.add_row("verdict", *[verdict_text(variants[n], poses, why) for n in names], "")
    if summary.get("seeds"):
        seed_rows(table, summary, names)
    return table


def seed_rows(table: Table, summary: dict[str, Any], names: list[str]) -> None:
    """The verdict's spread over `formctl run --seeds`: passes, divergences and the worst case
    of each criterion with its seed."""
    from formctl.results.schema import metric

    spread = summary["seeds"]
    seeds = spread["seeds"]
    by = [spread["variants"].get(n) for n in names]
    span = f"{seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else f"{seeds[0]}"
    table.add_section()
    table.add_row(
        f"passed, seeds {span}",
        *[f"{v['passed']} / {v['runs']}" if v else "—" for v in by],
        "",
    )
    if any(v and v["diverged"] for v in by):
        table.add_row("diverged", *[f"{v['diverged']}" if v else "—" for v in by], "")
    for key in ("formation_error_max_pct", "path_deviation_max_m"):
        m = metric(key)
        cells = []
        for v in by:
            w = (v or {}).get("worst", {}).get(key)
            cells.append(f"{m.fmt(w['value'])} (seed {w['seed']})" if w else "—")
        crit = f"≤ {summary['criteria'][m.criterion]:g} {m.unit}" if m.criterion else ""
        table.add_row(f"worst {m.label}", *cells, crit)


def brief_json(summary: dict[str, Any], folder: Path) -> dict[str, Any]:
    """`formctl run --json`: the folder, the criteria and per variant the `schema.BRIEF`
    metrics with the outcome."""
    from formctl.results.schema import BRIEF, jsonable

    keys = [m.key for m in BRIEF] + ["diverged", "diverged_at_s", "pass"]
    return jsonable(
        {
            "run_dir": str(folder),
            "scenario": summary["scenario"],
            "criteria": summary["criteria"],
            "variants": {n: {k: v.get(k) for k in keys} for n, v in summary["variants"].items()},
            **({"seeds": summary["seeds"]} if summary.get("seeds") else {}),
        }
    )
