"""`formctl track` itself: the robots' markers in camera, video, image or stream frames → their
poses over UDP and in a per-frame log."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from formctl.backends.epuck.auth import key_for
from formctl.cli.common import (
    ForceOption,
    Interrupts,
    SetOption,
    err,
    handles_errors,
    out,
)
from formctl.cli.track.options import (
    ScenarioOption,
    need_opencv,
    one_source,
    open_frames,
    track_app,
)
from formctl.errors import RunError
from formctl.results.target import claim
from formctl.scenario import load_scenario

PROBLEMS = {
    "corrupt": "corrupt",
    "no-floor": "without ≥ 4 anchors yet",
    "no-robot": "without a robot marker",
    "repeated": "with a robot id seen twice",
    "rejected": "with a marker rejected (bad fit)",
}


NOTE_EVERY = 2.0
"""Seconds between two printings of the same kind of frame problem."""


@track_app.callback()
@handles_errors
def track(
    ctx: typer.Context,
    scenario: ScenarioOption = None,
    set_: SetOption = None,
    camera: Annotated[
        int | None, typer.Option(help="camera index (default: tracking.camera)")
    ] = None,
    video: Annotated[Path | None, typer.Option(help="a recorded video file")] = None,
    images: Annotated[
        str | None,
        typer.Option(help="an image sequence: a folder, 'frames/*.png' or 'frame%05d.png'"),
    ] = None,
    fps: Annotated[
        float | None,
        typer.Option(help="frame rate of --images [Hz] (default: tracking.rate, else 30)"),
    ] = None,
    stream: Annotated[
        str | None, typer.Option(help="a synthetic camera's frames, tcp://127.0.0.1:PORT")
    ] = None,
    send: Annotated[
        str | None,
        typer.Option(help="send poses to udp://HOST:PORT (loopback unless --allow-remote)"),
    ] = None,
    allow_remote: Annotated[
        bool, typer.Option("--allow-remote", help="allow --send to another machine")
    ] = False,
    pose_key: Annotated[
        str | None,
        typer.Option(
            "--pose-key",
            metavar="FILE|none",
            help="sign the poses with the key in FILE (made if missing), as drive expects; "
            "none: unsigned. Default: $FORMCTL_POSE_KEY, else ~/.config/formctl/pose.key",
        ),
    ] = None,
    calibration: Annotated[
        Path | None, typer.Option(help="intrinsics file (default: tracking.calibration)")
    ] = None,
    log: Annotated[
        Path, typer.Option(help="per-frame pose log (CSV), or a folder to write track.csv in")
    ] = Path("track.csv"),
    force: ForceOption = False,
    pace: Annotated[
        bool, typer.Option("--pace/--no-pace", help="play a video at its frame rate")
    ] = True,
    duration: Annotated[
        float | None,
        typer.Option(help="stop after this much stream time [s] (a file's own time)"),
    ] = None,
) -> None:
    """Track the robots' markers in camera or video frames; send their poses over UDP."""
    if ctx.invoked_subcommand is not None:
        return
    need_opencv()
    from formctl.tracking.outputs import TrackLog, UdpSender
    from formctl.tracking.run import run_tracker
    from formctl.tracking.tracker import Tracker, TrackerSetup

    s = load_scenario(scenario, set_ or [])
    log = claim(log, Path("track.csv"), force=force, option="--log")  # before any frame
    if camera is None and video is None and stream is None and images is None:
        cam = s.tracking.camera  # the scenario's tracking.camera
        camera, video = (int(cam), None) if cam.isdigit() else (None, Path(cam))
    one_source(camera=camera, video=video, images=images, stream=stream)
    setup = TrackerSetup.from_scenario(s, str(calibration) if calibration else None)
    key = key_for(pose_key, lambda line: err.print(f"note: {line}", markup=False)) if send else None
    sender = UdpSender(send, allow_remote, key) if send else None
    frames = open_frames(camera, video, stream, images, fps or s.tracking.rate or 30.0)
    tracker = Tracker(setup)
    track_log = TrackLog(log, replace=force)
    notes: dict[str, float] = {}
    # A live source's stream time is wall time; a silent one must stop too.
    deadline = None if duration is None or not frames.live else time.monotonic() + duration

    def on_frame(tf: Any) -> None:
        for note in tf.notes:  # the floor frame's self-check: said once each
            err.print(f"note: {note}", markup=False)
        if tf.problem is None:
            return
        kind = tf.kind or "other"
        now = time.monotonic()
        if now - notes.get(kind, -NOTE_EVERY) >= NOTE_EVERY:
            notes[kind] = now
            err.print(f"note: {tf.problem}", markup=False)

    pace_fps = frames.fps if (pace and not frames.live and frames.fps) else None
    err.print(
        f"tracking {len(setup.robot_ids)} robots (ids {setup.robot_ids}) in {frames.name}"
        + (f" at {frames.fps:g} fps" if frames.name.startswith("images") else "")
        + (f" → {sender.spec}" if sender else " (no --send: log only)"),
        markup=False,
    )
    t0 = time.monotonic()
    try:
        with Interrupts(first=lambda _: None) as stop:

            def stopped() -> object:
                return stop() or (deadline is not None and time.monotonic() >= deadline)

            stats = run_tracker(
                frames,
                tracker,
                sender.send if sender else None,
                track_log,
                rate=setup.rate,
                pace=pace_fps,
                stop=stopped,
                on_frame=on_frame,
                duration=duration,
            )
    finally:
        frames.close()
        track_log.close()
        if sender is not None:
            sender.close()
    wall = max(time.monotonic() - t0, 1e-9)
    if frames.ended:
        err.print(frames.ended, markup=False)
    lat = sorted(stats.latency)
    p99 = (
        f", latency p99 {lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1000:.1f} ms" if lat else ""
    )
    out.print(
        f"{stats.processed} frames tracked ({stats.processed / wall:.1f}/s), {stats.poses} poses"
        + (f" and {stats.predicted} predicted" if stats.predicted else "")
        + p99
        + (f"; {stats.degraded} frames degraded (floor fit)" if stats.degraded else "")
        + "".join(f"; {n} frames {PROBLEMS.get(k, k)}" for k, n in stats.problems.items())
        + (f"; log: {log}" if stats.processed else ""),
        markup=False,
    )
    if frames.fault:  # a cut stream, a capture clock that lies: not a clean run
        raise RunError(frames.fault)
