"""The command table and the start-up hold of the garbage collector, which `formctl.cli.main`
and `formctl.cli.lazy.LazyGroup` share (kept apart from both so that neither imports the
other's package)."""

from __future__ import annotations

import gc

#: Every command: (name, module that registers it, the line ``formctl --help`` shows).
COMMANDS: tuple[tuple[str, str, str], ...] = (
    ("run", "formctl.cli.run", "Simulate a scenario with and without the adaptive contour."),
    ("validate", "formctl.cli.check", "Check scenario files without running them."),
    ("sweep", "formctl.cli.sweep", "Sweep scenario fields over a grid; find the stable interval."),
    ("report", "formctl.cli.report", "Build the HTML or Markdown report of runs and sweeps."),
    ("drive", "formctl.cli.robots", "Drive real e-puck robots with the controller of `run`."),
    ("emulate", "formctl.cli.emulate", "Serve emulated e-puck2 robots for `drive` to talk to."),
    ("track", "formctl.cli.track", "Track robots with an overhead camera; send their poses."),
    ("export", "formctl.cli.export", "Export a run to MCAP, rosbag2, Parquet or a wide CSV."),
    (
        "animate",
        "formctl.cli.export",
        "Animate a run: adaptive and baseline side by side (MP4/GIF).",
    ),
    (
        "evaluate",
        "formctl.cli.export",
        "Judge an external recording (rosbag2, MCAP, CSV) by the metrics.",
    ),
    (
        "identify",
        "formctl.cli.identify",
        "Identify a recording's plant: command delay, motor lag, efficiency.",
    ),
    ("list", "formctl.cli.list", "List run, sweep, evaluate and drive folders by name, tag, date."),
    ("init", "formctl.cli.project", "Start a project folder with the built-in scenarios."),
    ("schema", "formctl.cli.check", "Print the JSON Schema of the scenario format (editors)."),
    ("compile", "formctl.cli.run", "Compile the simulation kernels now (the first run would)."),
)


def hold_collector() -> None:
    """Hold Python's cyclic garbage collector off until `resume_collector` (`formctl.cli.main`,
    while a command's module loads)."""
    global _COLLECTOR_HELD
    _COLLECTOR_HELD = True
    gc.disable()


#: Whether `main` holds Python's cyclic garbage collector off until `resume_collector`.
_COLLECTOR_HELD = False


def resume_collector() -> None:
    """Start Python's cyclic garbage collector again, once the command's module is loaded, with
    every object that exists now (the modules, classes and compiled kernels' types of numpy,
    numba, pydantic, formctl) set aside where it never looks again (`gc.freeze`).

    Loading a command creates about 150,000 long-lived objects and little garbage, yet the
    collector searched them at each of its collections, all of them at each full one: 115 ms of
    a 3.4 s 1000-point sweep (253 collections that freed 1,894 objects; 4 ms now) and 225 ms of
    `formctl run column3` (47 ms now), measured with `gc.callbacks`. Later collections see only
    what the command itself creates, so a long sweep or a robot run is collected as before, with
    shorter pauses. Only `main`'s own hold is released: a command run in a test's process, where
    the collector was never held, changes nothing (tests/cli/test_exit.py)."""
    global _COLLECTOR_HELD
    if _COLLECTOR_HELD:
        _COLLECTOR_HELD = False
        gc.freeze()
        gc.enable()
