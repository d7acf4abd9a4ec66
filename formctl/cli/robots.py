"""`formctl drive`: real e-puck robots under the controller of `formctl run` (the emulated ones
are `formctl.cli.emulate`)."""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from pydantic import ValidationError
from rich.table import Table

from formctl import posix
from formctl.backends.epuck.auth import key_for
from formctl.backends.epuck.ports import list_ports
from formctl.backends.epuck.trackers import parse_pose_spec
from formctl.cli.common import (
    SCENARIO_HELP,
    Interrupts,
    NameOption,
    NoteOption,
    SetOption,
    TagOption,
    app,
    brief_json,
    comparison_table,
    err,
    handles_errors,
    load,
    out,
    scenario_file,
    verdict_text,
)
from formctl.cli.complete import MODELS, choices, scenarios
from formctl.cli.live import LiveOriginOption, LivePortOption, live_view
from formctl.cli.verbosity import result
from formctl.errors import InputError
from formctl.experiments.drive import MAX_SERIAL_RATE, SERIAL_RATE, drive_experiment
from formctl.results.label import RunLabel
from formctl.results.schema import unverified
from formctl.scenario import DriveConfig, Scenario, scenario_with

NO_WATCHDOG = (
    "The e-puck firmware has no watchdog: a robot whose link dies, or whose host exits without "
    "a stop, keeps driving at its last speed. formctl sends zero speeds when a port opens, when "
    "the run ends, on Ctrl-C, SIGTERM, SIGHUP and SIGQUIT (exit 130, results kept), on any "
    "error, when poses go stale and when commands expire, and reopens a failed link once to do "
    "so; Ctrl-Z stops the robots before the process is suspended; a guardian process stops them "
    "when formctl dies (kill -9, a crash). A power cut of the host, a pulled cable, SIGSTOP or "
    "a link that cannot be reopened leave the robots driving. Keep a hand near the robots."
)


def _note(line: str) -> None:
    err.print(f"note: {line}", markup=False)


def with_robots(s: Scenario, n: int) -> Scenario:
    """``s`` with ``n`` robots (per-robot disturbances cut to fit, robot entries too)."""
    if n == s.formation.robots:
        return s
    dist = [d.model_dump(mode="json") for d in s.disturbance.robots]
    if len(dist) not in (0, 1, n):
        dist = dist[:n] if len(dist) > n else dist[:1]
    robots = [r.model_dump(mode="json") for r in s.robots[:n]]
    return scenario_with(s, {"formation.robots": n, "disturbance.robots": dist, "robots": robots})


def say_stopping(signum: int) -> None:
    with contextlib.suppress(OSError):  # a closed terminal (SIGHUP) must not stop the stopping
        err.print(f"{signal.Signals(signum).name}: stopping the robots…", markup=False)


def _live_view(s: Scenario, port: int, origins: list[str] | None) -> Any:
    """The live view of a drive's robots (`formctl.cli.live.live_view`)."""
    from formctl.experiments.run import variants_of
    from formctl.trajectory import dense_points

    names, _ = variants_of(s, baseline=False)
    path = dense_points(s.trajectory)[::10]
    what = "the robots are shown as they move"
    return live_view(names, s.formation.robots, path, port, origins or [], what)


def _watch(view: Any) -> Any:
    """The drive's ``watch``: every tick shown on ``view`` (`formctl.live.feed`, not paced:
    the robots' loop runs in real time, and the view returns at once)."""
    from formctl.live import feed

    return lambda batch, epoch: feed(view, batch, epoch)


def _list_ports(as_json: bool) -> None:
    if as_json:
        rows = [
            {
                "device": p.device,
                "vid_pid": p.vid_pid,
                "role": p.role,
                "description": p.description,
                "serial_number": p.serial_number,
            }
            for p in list_ports()
        ]
        sys.stdout.write(json.dumps(rows, indent=2) + "\n")
        return
    table = Table(title="serial ports")
    for col in ("device", "VID:PID", "role", "description"):
        table.add_column(col)
    ports = list_ports()
    for p in ports:
        table.add_row(p.device, p.vid_pid, p.role, p.description)
    out.print(table)
    if not ports:
        out.print("no serial ports found", markup=False)


def _link_lines(summary: dict[str, Any]) -> list[str]:
    s = summary
    lines = [
        f"{s['ticks']} ticks at {s['rate_hz']:g} Hz, missed deadlines {s['missed_deadlines']}, "
        f"commands expired {s['commands_expired']}, stale-pose stops {s['stale_pose_stops']}"
    ]
    for i, link in enumerate(s["links"]):
        lines.append(
            f"robot {i} {link['port']}: {link['requests']} requests, {link['timeouts']} timeouts, "
            f"{link['corrupt']} corrupt, {link['retries']} retries, battery {link['battery']}"
        )
    if s["latency_ms_median"] is not None:
        lines.append(
            f"latency median {s['latency_ms_median']:.2f} ms, max {s['latency_ms_max']:.2f} ms"
        )
    return lines


@app.command(help=f"Drive real e-puck robots with the controller of `formctl run`. {NO_WATCHDOG}")
@handles_errors
def drive(
    scenario: Annotated[
        Path | None,
        typer.Argument(
            metavar="SCENARIO", help=SCENARIO_HELP, show_default=False, autocompletion=scenarios
        ),
    ] = None,
    set_: SetOption = None,
    robots: Annotated[
        int | None,
        typer.Option(
            "--robots",
            "-n",
            min=1,
            help="drive only the first N robots of the scenario (one --port each)",
        ),
    ] = None,
    port: Annotated[
        list[str] | None,
        typer.Option(
            "--port",
            "-p",
            help="serial port or pyserial URL, once per robot in order: /dev/ttyACM0 "
            "(Linux), /dev/cu.usbmodem1411 (macOS), COM3 (Windows), socket://HOST:PORT "
            "(default: robots[i].port of the scenario)",
        ),
    ] = None,
    poses: Annotated[
        str | None,
        typer.Option(
            "--poses",
            help="pose source: odom, udp://HOST:PORT (loopback unless HOST is given), "
            "file:PATH or - (JSON lines on stdin); default: the scenario's drive.poses (odom)",
        ),
    ] = None,
    allow: Annotated[
        list[str] | None, typer.Option("--allow", help="accept UDP poses only from this address")
    ] = None,
    pose_key: Annotated[
        str | None,
        typer.Option(
            "--pose-key",
            metavar="FILE|none",
            help="accept only UDP poses signed with the key in FILE (made if missing); none: "
            "unsigned poses too. Default: $FORMCTL_POSE_KEY, else ~/.config/formctl/pose.key",
        ),
    ] = None,
    truth: Annotated[
        str | None,
        typer.Option(
            "--truth",
            help="ground truth for the metrics only (control keeps --poses): udp://HOST:PORT "
            "(a camera tracker, motion capture, `formctl emulate --tracker`), file:PATH or -; "
            "without it, metrics on odometry are UNVERIFIED",
        ),
    ] = None,
    check: Annotated[
        bool,
        typer.Option("--check", help="exit 1 unless the verdict is PASS (UNVERIFIED fails)"),
    ] = False,
    duration: Annotated[float | None, typer.Option("--duration", help="run length [s]")] = None,
    rate: Annotated[
        float | None,
        typer.Option(
            "--rate",
            help=f"control rate [Hz] (default: the scenario's, at most "
            f"{MAX_SERIAL_RATE:g}; else {SERIAL_RATE:g})",
        ),
    ] = None,
    model: Annotated[
        str | None,
        typer.Option(
            "--model",
            help="epuck2 (binary, default) or epuck1 (ASCII)",
            autocompletion=choices(MODELS),
        ),
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="run the loop but send no motor command (zeros only)")
    ] = False,
    cmd_timeout: Annotated[
        float | None, typer.Option(help="brake when no control output came for this long [s]")
    ] = None,
    stale_after: Annotated[
        float | None, typer.Option(help="a pose older than this is lost [s] (default 0.3)")
    ] = None,
    lost_abort: Annotated[
        float | None, typer.Option(help="stop the run when poses stay lost this long [s]")
    ] = None,
    link_timeout: Annotated[float | None, typer.Option(help="wait for one reply [s]")] = None,
    retries: Annotated[int | None, typer.Option(help="extra attempts after a bad reply")] = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="write the PNG figures")] = True,
    out_dir: Annotated[Path, typer.Option("--out", help="results root")] = Path("results"),
    list_ports_: Annotated[
        bool, typer.Option("--list-ports", help="list serial ports with VID:PID and exit")
    ] = False,
    as_json: Annotated[
        bool,
        typer.Option("--json", help="print the summary (or the --list-ports list) as JSON"),
    ] = False,
    live: Annotated[
        bool,
        typer.Option(
            "--live", help="show the robots in Foxglove as they move (ws://127.0.0.1:--live-port)"
        ),
    ] = False,
    live_port: LivePortOption = 8765,
    live_origin: LiveOriginOption = None,
    name: NameOption = None,
    tag: TagOption = None,
    note: NoteOption = None,
) -> None:
    posix.require("drive")
    label = RunLabel.of(name, tag, note)
    if list_ports_:
        _list_ports(as_json)
        return
    given: dict[str, Any] = {
        "poses": poses,
        "truth": truth,
        "allow": allow,
        "model": model,
        "cmd_timeout": cmd_timeout,
        "stale_after": stale_after,
        "lost_abort": lost_abort,
        "link_timeout": link_timeout,
        "retries": retries,
    }
    s = load(scenario, set_)
    if robots is not None:
        if robots > s.formation.robots:
            raise InputError(
                f"--robots {robots}: {s.name} has {s.formation.robots} robots; "
                "raise formation.robots in the scenario instead"
            )
        s = with_robots(s, robots)
    elif port and len(port) != s.formation.robots:
        raise InputError(
            f"{len(port)} --port for the {s.formation.robots} robots of {s.name}: give one "
            f"--port per robot, or --robots {len(port)} to drive the first {len(port)}"
        )
    # The scenario's drive section holds the defaults; options given here override them.
    options = {k: v for k, v in given.items() if v is not None}
    if dry_run:
        options["dry_run"] = True
    try:
        cfg = DriveConfig.model_validate({**s.drive.model_dump(), **options})
    except ValidationError as exc:
        raise InputError(
            *[f"--{str(e['loc'][0]).replace('_', '-')}: {e['msg']}" for e in exc.errors()]
        ) from None
    udp = [p for p in (cfg.poses, cfg.truth) if p and parse_pose_spec(p).kind == "udp"]
    key = key_for(pose_key, _note) if udp else None
    last = [time.monotonic()]

    def announce(s: Scenario, cfg: DriveConfig) -> None:
        last[0] = time.monotonic()
        err.print(
            f"driving {s.formation.robots} robot(s) for {s.time.duration:g} s at "
            f"{1 / s.time.dt:g} Hz, poses: {cfg.poses}"
            f"{f', truth: {cfg.truth}' if cfg.truth else ''}{' (dry run)' if dry_run else ''}; "
            "Ctrl-C stops the robots",
            markup=False,
        )

    def progress(k: int, total: int, missed: int) -> None:
        now = time.monotonic()
        if now - last[0] >= 5.0:
            last[0] = now
            err.print(f"tick {k}/{total}, missed deadlines {missed}", markup=False)

    with contextlib.ExitStack() as stack:
        watch = None
        if live:
            watch = _watch(stack.enter_context(_live_view(s, live_port, live_origin)))
        outcome = drive_experiment(
            s,
            cfg,
            port,
            out_dir,
            rate=rate,
            duration=duration,
            plots=plots,
            notice=_note,
            announce=announce,
            progress=progress,
            stopping=lambda: Interrupts(first=say_stopping, pause=True),
            pose_key=key,
            watch=watch,
            label=label,
            source=scenario_file(scenario),
        )
    if outcome.summary is None or outcome.folder is None:
        err.print("interrupted before the first tick: robots stopped", markup=False)
        raise typer.Exit(130)
    if as_json:
        brief = brief_json(outcome.summary, outcome.folder) | {"robots": outcome.robots}
        sys.stdout.write(json.dumps(brief, indent=2, allow_nan=False) + "\n")
    else:
        out.print(comparison_table(outcome.summary))
        why = unverified(outcome.summary.get("poses"))
        if why:
            out.print(f"UNVERIFIED: {why}", markup=False)
        for line in _link_lines(outcome.robots):
            out.print(line, markup=False)
        result(outcome.folder, f"results: {outcome.folder}")
    if outcome.failure is not None:
        raise outcome.failure
    if outcome.interrupted:
        err.print("interrupted: robots stopped, results up to the interrupt kept", markup=False)
        raise typer.Exit(130)
    main = next(iter(outcome.summary["variants"].values()))
    if check and verdict_text(main, outcome.summary.get("poses")) != "PASS":
        raise typer.Exit(1)
