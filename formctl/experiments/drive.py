"""One drive, as `formctl drive` performs it: the controller of `formctl run` on real robots.

The scenario's adaptive variant (no baseline: the robots are one group) runs in real time through
`formctl.loop.runner.run_loop` on an `EpuckBackend` and is written to a results folder like a
simulated run (`formctl.experiments.run.write_run`), plus:

    link.csv          per tick and robot: commanded wheels, latency, link counters, battery
    summary.json      with ``backend: robots``, ``poses`` (what the metrics were measured on:
                      the truth stream of ``drive.truth`` if any, else the control poses;
                      on ``odometry`` the verdict is UNVERIFIED, ``pass: null``), ``truth``,
                      the backend's figures under ``robots`` and, when the drive ended early,
                      ``status: failed`` and ``error`` (the link or pose failure) or
                      ``status: interrupted`` and ``signal``
    timeseries.csv    with an ``epoch`` column (Unix time of each tick, µs) after ``t``

`drive_experiment` is the library entry point, symmetric with `run_experiment`: it raises
`InputError` before any port opens for bad input, `RunError` when nothing could be recorded (no
robot answered, the run ended before its first tick), and otherwise returns a `DriveOutcome`,
whose ``failure`` (a `RunError` that ended the drive after the folder was written) and
``interrupted`` the caller turns into exit codes. The robots are stopped on every way out.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from formctl.backends.epuck.backend import EpuckBackend
from formctl.backends.epuck.trackers import parse_pose_spec
from formctl.backends.epuck.truth import check_truth
from formctl.errors import InputError, RunError
from formctl.experiments.run import variants_of, write_run
from formctl.loop.runner import Batch, TickObserver, build_batch, recorder, run_loop, warm_up
from formctl.plant import ki_bound, mu_bound
from formctl.results import provenance
from formctl.results.label import RunLabel
from formctl.results.store import ResultFolder
from formctl.results.table import compile_writer
from formctl.scenario import DriveConfig, Scenario, scenario_with

MAX_SERIAL_RATE = 50.0
"""The highest control rate a serial e-puck sustains (epuck.md: 10–50 Hz) [Hz]."""
SERIAL_RATE = 20.0
"""The rate used when the scenario asks for more than `MAX_SERIAL_RATE` [Hz]."""

Notice = Callable[[str], None]
"""Called with one line for each event worth telling (a note, not an error)."""
DriveProgress = Callable[[int, int, int], None]
"""(ticks done, ticks planned, missed deadlines so far)."""
StopFlag = Callable[[], str | None]
"""Read at each tick: why to stop (e.g. the name of a signal, ``"SIGINT"``), or None to go on."""
MAX_DURATION = 3 * 3600.0
"""The longest drive [s]: beyond an e-puck's battery (epuck.md: 1–3 h); the log is in memory."""
ROW_BYTES = 600
"""Results written per tick and robot (timeseries.csv + link.csv rows), an upper estimate [B]."""
FIGURE_BYTES = 4_000_000
"""The figures and summary of a run, an upper estimate [B]."""


@runtime_checkable
class Pausable(Protocol):
    """A stop flag that also carries Ctrl-Z: `pausing` is read at each tick; when true, the
    robots are stopped and `suspend` is called (it returns when the process is continued)."""

    def pausing(self) -> bool: ...

    def suspend(self) -> None: ...


@contextmanager
def heap_held() -> Iterator[None]:
    """The objects that exist when a drive's loop starts held out of Python's cyclic collector
    until it ends (`gc.freeze`), so a full collection never stops the loop to search them: in a
    process that imported much (a test run, a notebook: 200,000 objects) one took 80-90 ms, a
    missed 20 ms deadline and a late tick. `formctl drive` froze them already (`formctl.cli.main`)
    and keeps them so; a process that had frozen nothing gets them back afterwards."""
    before = gc.get_freeze_count()
    gc.freeze()
    try:
        yield
    finally:
        if before == 0:
            gc.unfreeze()


@dataclass
class DriveOutcome:
    """What a drive recorded and how it ended.

    folder: the results folder (None when nothing was recorded: stopped before the first tick);
    summary: its summary.json (None without a folder); robots: the backend's figures (ticks,
    deadlines, link counters); ticks: control ticks completed; failure: the `RunError` that
    ended the drive (link failure, lost poses), already written to the folder; signal: the stop
    flag's reason when it ended the drive; interrupted: stopped before the planned ticks
    (signal, Ctrl-C) without a failure.
    """

    folder: Path | None
    summary: dict[str, Any] | None
    robots: dict[str, Any]
    ticks: int
    failure: RunError | None = None
    signal: str | None = None
    interrupted: bool = False


def _no_stop() -> AbstractContextManager[StopFlag | None]:
    return nullcontext(None)


def drive_timing(
    s: Scenario, rate: float | None, duration: float | None, notice: Notice
) -> Scenario:
    """The scenario at the drive's rate [Hz] and duration [s] (settle kept inside the run)."""
    changes: dict[str, Any] = {}
    if rate is not None:
        if not 0 < rate <= 200:
            raise InputError(f"--rate {rate:g}: expected a rate in (0, 200] Hz")
        changes["time.dt"] = 1.0 / rate
    elif 1.0 / s.time.dt > MAX_SERIAL_RATE:
        notice(
            f"{s.name} runs at {1 / s.time.dt:g} Hz, beyond what a serial e-puck sustains; "
            f"driving at {SERIAL_RATE:g} Hz (--rate to change)"
        )
        changes["time.dt"] = 1.0 / SERIAL_RATE
    if duration is not None:
        if not (math.isfinite(duration) and 0 < duration <= MAX_DURATION):
            raise InputError(
                f"--duration {duration:g}: expected a finite run length in (0, {MAX_DURATION:g}] s"
            )
        changes["time.duration"] = duration
    total = changes.get("time.duration", s.time.duration)
    if not total <= MAX_DURATION:
        raise InputError(
            f"time.duration {total:g} s: a drive lasts at most {MAX_DURATION:g} s (--duration)"
        )
    if s.time.settle >= total:
        changes["time.settle"] = total / 2
        notice(f"settle time cut to {total / 2:g} s to fit the {total:g} s run")
    return scenario_with(s, changes) if changes else s


def check_mu(s: Scenario, notice: Notice) -> None:
    """A notice when μ leaves little margin over the fast contour's bound with the plant's
    command and pose delays (at least one tick of link delay), motor lag and the scenario's
    sensor noise (`formctl.plant.mu_bound`); for the integral law, when k_i leaves little
    margin below its edge (`_check_ki`)."""
    c = s.controller
    if c.law == "integral":
        _check_ki(s, notice)
    if not c.adaptive:
        return
    dc, dp = s.plant.delay_ticks(s.time.dt)
    if not c.predict and dc + dp < 1:
        s = scenario_with(s, {"plant.command_delay": s.time.dt})
        dc = 1
    bound = mu_bound(s)
    if not math.isfinite(bound):
        notice(
            "no controller.mu keeps |Theta| inside controller.theta_limit: the scenario's "
            "disturbance peak |m| reaches it (see docs/explanation/stability.md)"
        )
        return
    if c.mu < 1.5 * bound:
        what = "with latency compensation" if c.predict else f"with {dc + dp} tick(s) of delay"
        what += " and the scenario's sensing noise"
        notice(
            f"controller.mu = {c.mu:g} s leaves little margin at {1 / s.time.dt:g} Hz: {what} "
            f"the fast contour is unstable below mu = {bound:.3g} s "
            f"(try --set controller.mu={3 * bound:.2g})"
        )


def _check_ki(s: Scenario, notice: Notice) -> None:
    """The integral law's notice: k_i at or past 2/3 of its edge (`formctl.plant.ki_bound`)
    with the plant's delays, at least one tick of link delay."""
    dc, dp = s.plant.delay_ticks(s.time.dt)
    if not s.controller.predict and dc + dp < 1:
        s = scenario_with(s, {"plant.command_delay": s.time.dt})
        dc = 1
    bound = ki_bound(s)
    if s.controller.ki > bound / 1.5:
        notice(
            f"controller.ki = {s.controller.ki:g} 1/s^2 leaves little margin at "
            f"{1 / s.time.dt:g} Hz: with {dc + dp} tick(s) of delay the integral law is "
            f"unstable above ki = {bound:.3g} 1/s^2 (try --set controller.ki={bound / 3:.2g})"
        )


def robot_ports(s: Scenario, given: Sequence[str] | None) -> list[str]:
    """One port per robot: those given, in order, else each robot's ``port`` in the scenario."""
    n = s.formation.robots
    if given:
        if len(given) != n:
            raise InputError(f"{len(given)} --port for {n} robots: give one per robot, in order")
        return list(given)
    missing = [i for i in range(n) if s.robot(i).port is None]
    if missing:
        raise InputError(
            *[
                f"robot {i} has no port: set robots[{i}].port in the scenario or give --port"
                for i in missing
            ]
        )
    return [str(s.robot(i).port) for i in range(n)]


def drive_experiment(
    scenario: Scenario,
    config: DriveConfig,
    ports: Sequence[str] | None = None,
    root: str | Path = "results",
    *,
    rate: float | None = None,
    duration: float | None = None,
    plots: bool = True,
    notice: Notice | None = None,
    announce: Callable[[Scenario, DriveConfig], None] | None = None,
    progress: DriveProgress | None = None,
    stopping: Callable[[], AbstractContextManager[StopFlag | None]] | None = None,
    pose_key: bytes | None = None,
    watch: Callable[[Batch, float], TickObserver] | None = None,
    label: RunLabel | None = None,
    source: str | Path | None = None,
) -> DriveOutcome:
    """Drive the robots of ``scenario`` with ``config`` and write the results under ``root``.

    ports: one per robot (default: the scenario's); rate [Hz], duration [s]: override the
    scenario's; notice: notes (timing changes, μ margin, backend events); announce: called with
    the resolved scenario just before the robots start; stopping: entered around the real-time
    loop, gives the stop flag read at each tick (the CLI's holds Ctrl-C, SIGTERM, SIGHUP and
    SIGQUIT meanwhile, and, being `Pausable`, Ctrl-Z); pose_key: only UDP datagrams signed
    with it are taken (`formctl.backends.epuck.auth`; None: a notice says UDP poses are not
    authenticated); watch: given the batch and the Unix time [s] of the drive's t = 0 (known
    once the robots start), makes an observer of every tick (a live view, `formctl.live.feed`;
    it must return at once: the loop is real time). The results root is checked writable,
    with room for the run, before any port opens. Raises `InputError` (before any port opens)
    and `RunError` (nothing recorded, or nowhere to record it). ``label``: the run's name
    (also in its folder's name), tags and note; ``source``: the scenario's file, whose
    repository's commit the provenance records.
    """
    note = notice or (lambda _line: None)
    started = provenance.now()
    specs = [parse_pose_spec(p) for p in (config.poses, config.truth) if p is not None]
    check_truth(config.truth, config.poses)
    if pose_key is None and any(p.kind == "udp" for p in specs):
        note(
            "UDP poses are not authenticated: any process on this host (or the network it "
            "listens on) can steer the robots; see docs/how-to/real-robots.md, Threat model"
        )
    s = drive_timing(scenario, rate, duration, note)
    port_list = robot_ports(s, ports)
    check_mu(s, note)
    names, scenarios = variants_of(s, baseline=False)
    # before a robot moves: a run that could not be recorded must not be driven
    ResultFolder.preflight(
        root, s.time.ticks * s.formation.robots * ROW_BYTES + FIGURE_BYTES, "the drive's results"
    )
    batch = build_batch(scenarios)
    warm_up()  # compile (or load) the kernels now, not during the first real-time tick
    compile_writer()  # and the CSV writer's, not after the robots stopped
    backend = EpuckBackend(
        [s.robot(i) for i in range(s.formation.robots)],
        port_list,
        batch.initial[0],
        s.time.dt,
        config,
        notice=note,
        pose_key=pose_key,
    )
    rec = recorder(batch, keep=True)
    if announce is not None:
        announce(s, config)

    def ticked(k: int, total: int) -> None:
        if progress is not None:
            progress(k, total, backend.missed)

    with (stopping or _no_stop)() as flag:
        backend.should_stop = lambda: flag is not None and flag() is not None

        def stop() -> bool:
            if isinstance(flag, Pausable) and flag.pausing():
                backend.pause(flag.suspend)  # Ctrl-Z: robots stopped first, then suspended
            return flag is not None and flag() is not None

        observer: list[TickObserver] = []

        def on_tick(*tick: Any) -> None:
            if not observer:  # the robots' clock started at the first tick (backend.reset)
                assert watch is not None
                observer.append(watch(batch, backend.epoch0))
            observer[0](*tick)

        try:
            with heap_held():
                result = run_loop(
                    batch, backend, rec, s.time.ticks, ticked, stop, keep_errors=True,
                    on_tick=None if watch is None else on_tick,
                )  # fmt: skip
        finally:
            backend.close()
    signal = flag() if flag is not None else None
    failure = result.error
    if failure is None and backend.pose_loss is not None:
        # the loop ended (the controller gave up) while the robots stood still for lost poses
        failure = RunError(backend.pose_loss)
    interrupted = signal is not None or result.interrupted
    if result.ticks == 0:
        if failure is not None:
            raise failure
        if interrupted:
            return DriveOutcome(None, None, backend.summary(), 0, None, signal, True)
        raise RunError("the run ended before its first tick; nothing was recorded")
    folder = ResultFolder.create(root, s.name, name=None if label is None else label.name)
    folder.write_csv("link.csv", backend.link_table())
    extra: dict[str, Any] = {
        "poses": backend.measured_on,
        "truth": config.truth,
        "robots": backend.summary(),
        **({} if label is None else label.fields()),
    }
    if failure is not None:
        extra.update(status="failed", error=failure.problems)
    elif signal is not None:
        extra.update(status="interrupted", signal=signal)
    summary = write_run(
        folder, s, result, names, backend="robots", plots=plots, extra=extra,
        epoch0=backend.epoch0, started=started, source=source,
    )  # fmt: skip
    return DriveOutcome(
        folder.path,
        summary,
        extra["robots"],
        result.ticks,
        failure,
        signal,
        interrupted and failure is None,
    )
