"""``--live`` of `formctl run` and `formctl drive`: the options, and the view opened before the
loop starts (`formctl.live`), printing where to look."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Annotated, Any

import typer

from formctl.cli.common import err
from formctl.errors import InputError

if TYPE_CHECKING:
    from formctl.live import LiveView

#: How long a run waits for a client to subscribe before it starts anyway [s] (``--live-wait``).
WAIT_S = 30.0

LiveWaitOption = Annotated[
    float,
    typer.Option(
        "--live-wait",
        metavar="SECONDS",
        help="--live: wait this long for a client to subscribe before starting (0: start at once)",
    ),
]
LivePortOption = Annotated[int, typer.Option("--live-port", help="port of --live")]
LiveOriginOption = Annotated[
    list[str] | None,
    typer.Option(
        "--live-origin",
        metavar="ORIGIN",
        help="a web origin besides the Foxglove app and localhost that may read --live, "
        "e.g. https://foxglove.example.org; repeatable",
    ),
]


def live_speed(text: str) -> float:
    """``--live-speed``: a factor of real time (> 0), or ``max`` / ``0`` for as fast as the
    simulation runs (inf); anything else an `InputError`."""
    word = text.strip().lower()
    if word in ("max", "0"):
        return math.inf
    try:
        speed = float(word)
    except ValueError:
        speed = math.nan
    if not (math.isfinite(speed) and speed > 0):
        raise InputError(
            f"--live-speed {text!r}: a factor of real time above 0 (1: real time), or max "
            "(also 0: as fast as the simulation runs)"
        )
    return speed


@contextmanager
def live_view(
    variants: list[str],
    robots: int,
    path_xy: Any,
    port: int,
    origins: Sequence[str],
    what: str,
    quiet: bool = False,
) -> Iterator[LiveView]:
    """The live view of ``variants`` × ``robots`` on ``path_xy`` (P, 2) [m], open for the block;
    one line on stderr says where it is and ``what`` it shows (not with ``quiet``), one at the
    end how many updates it published."""
    from formctl.cli.export import needs

    needs("live")
    from formctl.live import LiveView

    view = LiveView(variants, robots, path_xy, port, origins=origins)
    try:
        if not quiet:
            err.print(
                f"live view on {view.url} — open it in Foxglove (Open connection → Foxglove "
                f"WebSocket); {what}",
                markup=False,
            )
        yield view
        if not quiet:
            err.print(f"live view: {view.published} updates published", markup=False)
    finally:
        view.close()


def wait_for_client(view: LiveView, wait: float, stop: Callable[[], object]) -> bool:
    """Wait up to ``wait`` s for a client to subscribe (True), or until ``stop`` is truthy."""
    end = time.monotonic() + wait
    while (left := end - time.monotonic()) > 0:
        if stop():
            return False
        if view.wait_for_client(min(left, 0.1)):
            return True
    return False
