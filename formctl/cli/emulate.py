"""`formctl emulate`: emulated e-puck2 robots (the firmware's bytes) on loopback sockets or
ptys, with the scenario's start poses, disturbances and plant, for rehearsing `formctl drive`
without hardware."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from formctl import posix
from formctl.backends.epuck.auth import key_for
from formctl.backends.epuck.emulator import Emulator, TrackerConfig, parse_fault
from formctl.backends.epuck.trackers import parse_pose_spec
from formctl.cli.common import (
    Interrupts,
    SetOption,
    app,
    err,
    handles_errors,
    out,
    scenario_file,
)
from formctl.cli.robots import say_stopping, with_robots
from formctl.disturbance import Disturbance
from formctl.errors import InputError, RunError
from formctl.loop.runner import build_batch
from formctl.plant import RobotPlant
from formctl.scenario import Scenario, load_scenario


def load_robot_scenario(path: Path | None, sets: list[str] | None, robots: int | None) -> Scenario:
    """The scenario to emulate: a file or a built-in name, or column3 cut to ``robots``
    (default 1)."""
    s = load_scenario(scenario_file(path), sets or [])
    if path is None:
        s = with_robots(s, robots or 1)
    elif robots is not None and robots != s.formation.robots:
        s = with_robots(s, robots)
    return s


@app.command(
    help="Serve emulated e-puck2 robots (the firmware's bytes) on loopback sockets or ptys, "
    "for rehearsing `formctl drive` without hardware. Like the real firmware, an emulated robot "
    "keeps its last speed when its link drops."
)
@handles_errors
def emulate(
    scenario: Annotated[
        Path | None,
        typer.Argument(
            help="scenario whose robots, start poses and disturbances to emulate "
            "(default: scenarios/column3.yaml)"
        ),
    ] = None,
    set_: SetOption = None,
    robots: Annotated[int | None, typer.Option("--robots", "-n", help="number of robots")] = None,
    listen: Annotated[
        str, typer.Option(help="first robot's socket://127.0.0.1:PORT; robot i gets PORT+i")
    ] = "socket://127.0.0.1:7777",
    pty_: Annotated[bool, typer.Option("--pty", help="serve on pseudo-terminals instead")] = False,
    tracker: Annotated[
        str | None,
        typer.Option(
            help="publish true poses (with the scenario's sensing noise) as UDP JSON to "
            "udp://127.0.0.1:PORT, like a camera tracker"
        ),
    ] = None,
    tracker_rate: Annotated[float, typer.Option(help="tracker rate [Hz]")] = 50.0,
    pose_key: Annotated[
        str | None,
        typer.Option(
            "--pose-key",
            metavar="FILE|none",
            help="sign the tracker's poses with the key in FILE (made if missing), as drive "
            "expects; none: unsigned. Default: $FORMCTL_POSE_KEY, else ~/.config/formctl/pose.key",
        ),
    ] = None,
    batch_form: Annotated[
        bool, typer.Option("--batch", help="one datagram for all robots instead of one each")
    ] = False,
    disturb: Annotated[
        bool, typer.Option("--disturb/--no-disturb", help="apply the scenario's disturbances")
    ] = True,
    fault: Annotated[
        list[str] | None,
        typer.Option(
            help="inject a fault: KIND[:robot=I][:after=N][:count=N][:seconds=S], KIND "
            "one of silence, short, garbage, delay, drop, tracker-off"
        ),
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="stop after this long [s] (default: until Ctrl-C)")
    ] = None,
    status: Annotated[
        Path | None, typer.Option(help="write each robot's final state as JSON to this file")
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option(help="seed of the tracker noise and garbage bytes (default: the scenario's)"),
    ] = None,
    camera: Annotated[
        str | None,
        typer.Option(
            help="serve a synthetic overhead camera's frames of the true poses on "
            "tcp://127.0.0.1:PORT, for `formctl track --stream` (needs tracking.anchors)"
        ),
    ] = None,
    camera_video: Annotated[
        Path | None, typer.Option(help="write the synthetic camera's frames to a video file")
    ] = None,
    camera_calibration: Annotated[
        Path | None,
        typer.Option(help="write the synthetic camera's intrinsics here (for track --calibration)"),
    ] = None,
    camera_rate: Annotated[
        float | None, typer.Option(help="camera frames per second (default: tracking.rate or 30)")
    ] = None,
    camera_size: Annotated[str, typer.Option(help="camera frame size [px]")] = "1280x720",
) -> None:
    posix.require("emulate")
    s = load_robot_scenario(scenario, set_, robots)
    n = s.formation.robots
    seed = s.seed if seed is None else seed
    faults = [parse_fault(f, n) for f in fault or []]
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise InputError(
            f"--duration {duration:g}: expected a finite time > 0 s (omit: until Ctrl-C)"
        )
    if not (math.isfinite(tracker_rate) and 0 < tracker_rate <= 1000):
        raise InputError(f"--tracker-rate {tracker_rate:g}: expected a rate in (0, 1000] Hz")
    if status is not None:
        _check_writable(status, "--status")
    filming = camera is not None or camera_video is not None
    if filming:
        if importlib.util.find_spec("cv2") is None:
            raise InputError("the synthetic camera needs OpenCV: pip install 'formctl[camera]'")
        from formctl.tracking.emulated import check_camera_options, emulator_camera, parse_size

        fps = check_camera_options(s, camera, camera_video, camera_calibration, camera_rate)
        size = parse_size(camera_size)
    port = 0
    if not pty_:
        if not listen.startswith("socket://"):
            raise InputError(f"--listen {listen}: expected socket://127.0.0.1:PORT")
        host, _, port_s = listen.removeprefix("socket://").rpartition(":")
        if host not in ("127.0.0.1", "localhost") or not port_s.isdigit():
            raise InputError(f"--listen {listen}: the emulator listens on 127.0.0.1 only")
        port = int(port_s)
        if not 1 <= port <= 65536 - n:
            raise InputError(
                f"--listen {listen}: port {port} out of range; {n} robot(s) need ports "
                f"PORT … PORT+{n - 1} within 1 … 65535"
            )
    track = None
    if tracker is not None:
        spec = parse_pose_spec(tracker)
        if spec.kind != "udp" or not spec.port:
            raise InputError(f"--tracker {tracker}: expected udp://127.0.0.1:PORT")
        track = TrackerConfig(
            host=spec.host or "127.0.0.1",
            port=spec.port,
            rate=tracker_rate,
            noise_xy=s.sensing.noise_xy,
            noise_psi=s.sensing.noise_psi,
            batch=batch_form,
            ids=[
                i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
                for i in range(n)
            ],
            seed=seed,
            delay=s.plant.pose_delay,
            key=key_for(pose_key, lambda line: err.print(f"note: {line}", markup=False)),
        )
    disturbance = None
    if disturb and s.disturbance.robots:
        dist = Disturbance.build([s.disturbance], n)

        def disturbance(t: float) -> Any:
            return dist(np.asarray(t))[0]

    initial = build_batch([s]).initial[0]
    r0 = s.robot(0)
    emu = Emulator(
        n,
        transport="pty" if pty_ else "socket",
        port=port,
        poses=initial,
        wheel_radius=r0.wheel_radius,
        axle=r0.axle,
        steps_per_rev=r0.steps_per_rev,
        disturbance=disturbance,
        faults=faults,
        tracker=track,
        seed=seed,
        plants=None if s.plant.ideal() else [RobotPlant(s, i, seed) for i in range(n)],
    )
    emu.start()
    feed = None
    try:
        if filming:
            ids = [i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
                   for i in range(n)]  # fmt: skip

            def true_poses() -> Any:
                now = time.monotonic()
                return np.array([r.pose(now) for r in emu.robots])

            assert camera_calibration is not None  # checked above
            feed = emulator_camera(
                s, ids, true_poses, url=camera, video=camera_video,
                calibration=camera_calibration, rate=fps, size=size, seed=seed,
            )  # fmt: skip
        for i, url in enumerate(emu.urls):
            out.print(f"robot {i}: {url}", markup=False)
        if track is not None:
            out.print(
                f"tracker: udp://{track.host}:{track.port} at {track.rate:g} Hz", markup=False
            )
        if feed is not None:
            where = getattr(feed.sinks[0], "url", None) or f"video {camera_video}"
            out.print(
                f"camera: {where} at {fps:g} Hz, calibration {camera_calibration}", markup=False
            )
        sys.stdout.flush()
        with Interrupts(first=say_stopping) as stop:
            deadline = None if duration is None else time.monotonic() + duration
            while not stop() and (deadline is None or time.monotonic() < deadline):
                emu.wait(0.1)
                if emu.failure is not None or (feed is not None and feed.error is not None):
                    break
    finally:
        if feed is not None:
            feed.stop()
        emu.stop()
    failure = emu.failure
    if failure is None and feed is not None and feed.error is not None:
        failure = f"the synthetic camera failed: {feed.error}"
    states = emu.status()
    for st in states:
        x, y, psi = st["pose"]
        out.print(
            f"robot {st['robot']}: last speeds {st['speeds'][0]} {st['speeds'][1]} steps/s, "
            f"{st['frames']} frames, {st['requests']} requests, {st['connections']} connection(s)"
            f"{', link dropped' if st['dropped'] else ''}, pose ({x:.3f}, {y:.3f}, {psi:.3f})",
            markup=False,
        )
    if status is not None:
        _write_status(status, states)
    if failure is not None:
        raise RunError(f"the emulator stopped: {failure}")


def _check_writable(path: Path, option: str) -> None:
    """Exit 2 now, before serving, when ``path`` could not be written at the end."""
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir() or not parent.is_dir() or not os.access(parent, os.W_OK):
        raise InputError(f"{option} {path}: cannot write there (not a file in a writable folder)")


def _write_status(path: Path, states: list[dict[str, Any]]) -> None:
    """The status file whole or not at all (written aside, then renamed)."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(json.dumps(states, indent=2) + "\n")
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise RunError(f"--status {path}: cannot write: {exc.strerror}") from None
