"""Progress of long work on stderr: a rich bar on a terminal; off a terminal (a log, CI) one
plain line each `LINE_EVERY_S` seconds of work, and the last one, so that work shorter than
that says nothing; nothing with ``-q``.

`Steps` is the ``progress(done, total)`` callable the library takes (`formctl.experiments.
animate.animate_run`, `formctl.results.export.write.export_run`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from formctl.cli.common import err
from formctl.cli.verbosity import quiet

LINE_EVERY_S = 3.0  # off a terminal, progress lines at most this often [s]


class Steps:
    """``with Steps("animate", "frames") as step: … step(done, total) …``.

    ``terminal``: whether stderr is a terminal (default: asked of the console); ``clock``: the
    monotonic clock [s] the off-terminal lines are spaced by."""

    def __init__(
        self,
        label: str,
        unit: str,
        enabled: bool = True,
        terminal: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label, self.unit = label, unit
        self.enabled = enabled and not quiet()
        self.terminal = err.is_terminal if terminal is None else terminal
        self.clock = clock
        self.bar: Progress | None = None
        self.last_time = clock()  # the first line comes LINE_EVERY_S after the start
        self.said = self.said_last = False

    def __enter__(self) -> Steps:
        if self.enabled and self.terminal:
            self.bar = Progress(
                TextColumn(self.label),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(self.unit),
                TimeRemainingColumn(),
                console=err,
                transient=True,
            )
            self.bar.__enter__()
            self.task = self.bar.add_task(self.label, total=None)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(self.task, completed=done, total=total)
            return
        now = self.clock()
        last = done >= total
        if last and (self.said_last or not self.said):
            return
        if not last and now - self.last_time < LINE_EVERY_S:
            return
        self.last_time, self.said, self.said_last = now, True, last
        pct = 100 * done / max(total, 1)
        err.print(f"{self.label}: {done}/{total} {self.unit} ({pct:.0f} %)", markup=False)
