"""`formctl track`: the overhead camera tracker, its calibration and its printable markers.

    formctl track --scenario S --camera 0 --send udp://127.0.0.1:5005
    formctl track --scenario S --video arena.mp4 --send udp://127.0.0.1:5005
    formctl track --scenario S --images 'frames/frame%05d.png' --fps 30 --send …
    formctl track --scenario S --stream tcp://127.0.0.1:5600 --send …   (a synthetic camera)
    formctl track calibrate --camera 0 --out calibration.json
    formctl track check --scenario S --camera 0 --out check.png   (is the set-up ready?)
    formctl track markers --ids 0-5 --size 0.05 --out markers.pdf
    formctl track board --out board.pdf

OpenCV (the ``camera`` extra) is imported inside the commands only.
"""

from __future__ import annotations

import glob
import importlib.util
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from formctl.backends.epuck.auth import key_for
from formctl.cli.common import (
    ForceOption,
    Interrupts,
    SetOption,
    app,
    err,
    handles_errors,
    out,
)
from formctl.errors import InputError, RunError
from formctl.results.target import claim
from formctl.scenario import load_scenario

track_app = typer.Typer(
    help="The overhead camera tracker: markers on the robots → poses over UDP (see "
    "docs/how-to/tracking.md).",
    no_args_is_help=False,
    invoke_without_command=True,
    rich_markup_mode=None,
)
app.add_typer(track_app, name="track")

INSTALL = "the camera tracker needs OpenCV: pip install 'formctl[camera]'"
PROBLEMS = {
    "corrupt": "corrupt",
    "no-floor": "without ≥ 4 anchors yet",
    "no-robot": "without a robot marker",
    "repeated": "with a robot id seen twice",
    "rejected": "with a marker rejected (bad fit)",
}
NOTE_EVERY = 2.0
"""Seconds between two printings of the same kind of frame problem."""


def _need_opencv() -> None:
    if importlib.util.find_spec("cv2") is None:
        err.print(f"error: {INSTALL}", markup=False)
        raise typer.Exit(2)


def _one_source(**given: object) -> None:
    """`InputError` unless exactly one of the options ``given`` (name → value) is set."""
    if sum(v is not None and v != [] for v in given.values()) != 1:
        names = ", ".join(f"--{k}" for k in given)
        raise InputError(f"give exactly one frame source: {names}")


def _open(
    camera: int | None,
    video: Path | None,
    stream: str | None = None,
    images: str | None = None,
    fps: float = 30.0,
) -> Any:
    from formctl.tracking.frames import open_camera, open_video
    from formctl.tracking.sequence import open_images
    from formctl.tracking.stream import open_stream

    if stream is not None:
        return open_stream(stream)
    if images is None and video is not None and not video.exists() and "%" in str(video):
        images = str(video)  # a numbered image sequence given as a video, OpenCV-style
    if images is not None:
        return open_images(images, fps)
    return open_camera(camera) if camera is not None else open_video(video or "")


ScenarioOption = Annotated[
    Path | None,
    typer.Option("--scenario", "-S", help="scenario with the tracking: section and the robots"),
]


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
    _need_opencv()
    from formctl.tracking.tracker import Tracker, TrackerSetup, TrackLog, UdpSender, run_tracker

    s = load_scenario(scenario, set_ or [])
    log = claim(log, Path("track.csv"), force=force, option="--log")  # before any frame
    if camera is None and video is None and stream is None and images is None:
        cam = s.tracking.camera  # the scenario's tracking.camera
        camera, video = (int(cam), None) if cam.isdigit() else (None, Path(cam))
    _one_source(camera=camera, video=video, images=images, stream=stream)
    setup = TrackerSetup.from_scenario(s, str(calibration) if calibration else None)
    key = key_for(pose_key, lambda line: err.print(f"note: {line}", markup=False)) if send else None
    sender = UdpSender(send, allow_remote, key) if send else None
    frames = _open(camera, video, stream, images, fps or s.tracking.rate or 30.0)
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


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            lo, hi = int(a), int(b or a)
            if lo > hi or lo < 0:
                raise ValueError
            ids += range(lo, hi + 1)
    except ValueError:
        raise InputError(f"--ids {text!r}: expected ids like 0-5 or 1,2,7-9") from None
    return ids


def _target(path: Path, default: str, force: bool) -> Path:
    """The ``--out`` file to write (`formctl.results.target.claim`: a folder gets ``default``
    inside it; an existing file is replaced only with ``force``), checked before any work."""
    return claim(path, Path(default), force=force)


def _write(target: Path, data: bytes) -> None:
    from formctl.results.store import ResultFolder

    ResultFolder(target.parent).write_bytes(target.name, data)


@track_app.command()
@handles_errors
def markers(
    scenario: ScenarioOption = None,
    set_: SetOption = None,
    ids: Annotated[
        str | None, typer.Option(help="robot marker ids, e.g. 0-5 (default: the scenario's)")
    ] = None,
    size: Annotated[
        float | None, typer.Option(help="black square side [m] (default: tracking.marker_size)")
    ] = None,
    dictionary: Annotated[str | None, typer.Option(help="e.g. DICT_4X4_50")] = None,
    anchors: Annotated[
        bool, typer.Option("--anchors/--no-anchors", help="add the scenario's anchors")
    ] = True,
    out_: Annotated[Path, typer.Option("--out", help="PDF to write")] = Path("markers.pdf"),
    force: ForceOption = False,
) -> None:
    """A ready-to-cut PDF of robot (and anchor) markers at true scale."""
    _need_opencv()
    out_ = _target(out_, "markers.pdf", force)
    from formctl.figures.markers import Tile, pdf_bytes, sheet
    from formctl.tracking.markers import marker_bitmap, marker_cells

    s = load_scenario(scenario, set_ or [])
    tr = s.tracking
    name = dictionary or tr.dictionary
    side = size if size is not None else tr.marker_size
    if not 0.005 <= side <= 0.18:
        raise InputError(f"--size {side}: expected a marker side between 0.005 and 0.18 m")
    robot_ids = (
        _parse_ids(ids)
        if ids
        else [
            i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
            for i in range(s.formation.robots)
        ]
    )
    cells = marker_cells(name)
    full_mm = side * 1000 * (cells + 2) / cells
    tiles = [
        Tile(
            marker_bitmap(name, i, 20),
            full_mm,
            f"robot id {i} · {side * 1000:g} mm · {name}",
            front=True,
        )
        for i in robot_ids
    ]
    if anchors:
        a_side = tr.anchor_size or tr.marker_size
        a_mm = a_side * 1000 * (cells + 2) / cells
        tiles += [
            Tile(
                marker_bitmap(name, a.id, 20),
                a_mm,
                f"anchor id {a.id} at ({a.position[0]:g}, {a.position[1]:g}) m, yaw {a.yaw:g}°",
            )
            for a in tr.anchors
        ]
    _write(out_, pdf_bytes(sheet(tiles, f"formctl markers — {name}; cut on the dashed lines")))
    out.print(f"{len(tiles)} markers → {out_}", markup=False)


BoardOption = Annotated[str, typer.Option(help="ChArUco squares across x down, e.g. 7x5")]


def _board(board: str, square: float, marker: float, dictionary: str) -> Any:
    from formctl.tracking.calibrate import BoardSpec

    try:
        nx, ny = (int(v) for v in board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board {board!r}: expected SQUARESxSQUARES, e.g. 7x5") from None
    return BoardSpec(nx, ny, square, marker, dictionary)


@track_app.command()
@handles_errors
def board(
    board: BoardOption = "7x5",
    square: Annotated[float, typer.Option(help="square side [m]")] = 0.035,
    marker: Annotated[float, typer.Option(help="marker side [m]")] = 0.026,
    dictionary: Annotated[str, typer.Option()] = "DICT_4X4_50",
    out_: Annotated[Path, typer.Option("--out", help="PDF to write")] = Path("board.pdf"),
    force: ForceOption = False,
) -> None:
    """A ChArUco calibration board at true scale, to print and glue on something flat."""
    _need_opencv()
    out_ = _target(out_, "board.pdf", force)
    from formctl.figures.markers import Tile, pdf_bytes, sheet

    spec = _board(board, square, marker, dictionary)
    w, _ = spec.extent
    label = f"ChArUco {board}, squares {square * 1000:g} mm, markers {marker * 1000:g} mm"
    _write(out_, pdf_bytes(sheet([Tile(spec.image(100), w * 1000, label)], label)))
    out.print(f"board → {out_}", markup=False)


@track_app.command()
@handles_errors
def calibrate(
    camera: Annotated[int | None, typer.Option(help="camera index")] = None,
    video: Annotated[Path | None, typer.Option(help="a video of the board")] = None,
    images: Annotated[
        list[str] | None, typer.Option(help="image files or globs of the board")
    ] = None,
    board: BoardOption = "7x5",
    square: Annotated[float, typer.Option(help="square side [m]")] = 0.035,
    marker: Annotated[float, typer.Option(help="marker side [m]")] = 0.026,
    dictionary: Annotated[str, typer.Option()] = "DICT_4X4_50",
    views: Annotated[int, typer.Option(help="views to collect from a camera or video")] = 25,
    every: Annotated[float, typer.Option(help="seconds of stream between two views kept")] = 1.0,
    out_: Annotated[Path, typer.Option("--out", help="calibration file to write")] = Path(
        "calibration.json"
    ),
    force: ForceOption = False,
) -> None:
    """Camera intrinsics from views of a ChArUco board (`formctl track board` prints one)."""
    _need_opencv()
    import json

    import cv2

    from formctl.tracking.calibrate import MIN_CORNERS, Collector
    from formctl.tracking.frames import to_gray

    _one_source(camera=camera, video=video, images=images)
    out_ = _target(out_, "calibration.json", force)
    collector = Collector(_board(board, square, marker, dictionary))
    if images:
        paths = sorted({p for g in images for p in (glob.glob(g) or [g])})
        for p in paths:
            if not Path(p).is_file():
                raise InputError(f"--images {p}: no such file")
            gray, problem = to_gray(cv2.imread(p, cv2.IMREAD_GRAYSCALE))
            if gray is None:
                raise InputError(f"{p}: cannot read it as an image ({problem})")
            n = collector.add(gray)
            err.print(f"{p}: {n} board corners", markup=False)
    else:
        frames = _open(camera, video)
        last = -float("inf")
        try:
            with Interrupts(first=lambda _: None) as stop:
                for f in frames:
                    if stop() or len(collector.objects) >= views:
                        break
                    if f.gray is None or f.stream_t - last < every:
                        continue
                    if collector.add(f.gray) >= MIN_CORNERS:
                        last = f.stream_t
                        err.print(f"view {len(collector.objects)}/{views}", markup=False)
        finally:
            frames.close()
    cal = collector.calibrate()
    _write(out_, (json.dumps(cal.to_json(), indent=2) + "\n").encode())
    out.print(
        f"calibration from {cal.views} views: RMS {cal.rms_px:.3f} px, "
        f"f = {cal.camera_matrix[0, 0]:.1f} px → {out_}",
        markup=False,
    )


@track_app.command()
@handles_errors
def check(
    scenario: ScenarioOption = None,
    set_: SetOption = None,
    camera: Annotated[int | None, typer.Option(help="camera index")] = None,
    video: Annotated[Path | None, typer.Option(help="a recorded video file")] = None,
    images: Annotated[
        str | None, typer.Option(help="an image sequence: folder, glob or 'frame%05d.png'")
    ] = None,
    stream: Annotated[str | None, typer.Option(help="tcp://127.0.0.1:PORT")] = None,
    calibration: Annotated[
        Path | None, typer.Option(help="intrinsics file (default: tracking.calibration)")
    ] = None,
    frames: Annotated[int, typer.Option(help="frames to look at")] = 10,
    out_: Annotated[
        Path | None, typer.Option("--out", help="write the frame judged, markers outlined (PNG)")
    ] = None,
    force: ForceOption = False,
) -> None:
    """Judge the set-up before a run: anchors and robots found, the floor fit, what to fix."""
    _need_opencv()
    import cv2

    from formctl.tracking.check import annotate, check_setup
    from formctl.tracking.tracker import TrackerSetup

    s = load_scenario(scenario, set_ or [])
    target = _target(out_, "check.png", force) if out_ is not None else None
    if camera is None and video is None and stream is None and images is None:
        cam = s.tracking.camera
        camera, video = (int(cam), None) if cam.isdigit() else (None, Path(cam))
    _one_source(camera=camera, video=video, images=images, stream=stream)
    setup = TrackerSetup.from_scenario(s, str(calibration) if calibration else None)
    source = _open(camera, video, stream, images, s.tracking.rate or 30.0)
    try:
        result = check_setup(source, setup, max(frames, 1))
    finally:
        source.close()
    for line in result.lines:
        out.print(line, markup=False)
    if target is not None and result.gray is not None:
        ok, png = cv2.imencode(".png", annotate(result, setup))
        if ok:
            _write(target, png.tobytes())
            out.print(f"frame judged → {target}", markup=False)
    if result.ready:
        out.print("ready: `formctl track` will start on this set-up", markup=False)
        return
    for fix in result.fixes:
        out.print(f"fix: {fix}", markup=False)
    raise InputError(f"the set-up is not ready: {len(result.fixes)} things to fix (above)")
