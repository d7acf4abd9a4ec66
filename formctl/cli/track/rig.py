"""`formctl track calibrate` and `formctl track check`: the camera's intrinsics from views of a
ChArUco board, and whether the set-up is ready for a run."""

from __future__ import annotations

import glob
from pathlib import Path
from typing import Annotated

import typer

from formctl.cli.common import ForceOption, Interrupts, SetOption, err, handles_errors, out
from formctl.cli.track.options import (
    BoardOption,
    ScenarioOption,
    board_spec,
    need_opencv,
    one_source,
    open_frames,
    out_target,
    track_app,
    write_out,
)
from formctl.errors import InputError
from formctl.scenario import load_scenario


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
    need_opencv()
    import json

    import cv2

    from formctl.tracking.calibrate import MIN_CORNERS, Collector
    from formctl.tracking.frames import to_gray

    one_source(camera=camera, video=video, images=images)
    out_ = out_target(out_, "calibration.json", force)
    collector = Collector(board_spec(board, square, marker, dictionary))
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
        frames = open_frames(camera, video)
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
    write_out(out_, (json.dumps(cal.to_json(), indent=2) + "\n").encode())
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
    need_opencv()
    import cv2

    from formctl.tracking.check import annotate, check_setup
    from formctl.tracking.tracker import TrackerSetup

    s = load_scenario(scenario, set_ or [])
    target = out_target(out_, "check.png", force) if out_ is not None else None
    if camera is None and video is None and stream is None and images is None:
        cam = s.tracking.camera
        camera, video = (int(cam), None) if cam.isdigit() else (None, Path(cam))
    one_source(camera=camera, video=video, images=images, stream=stream)
    setup = TrackerSetup.from_scenario(s, str(calibration) if calibration else None)
    source = open_frames(camera, video, stream, images, s.tracking.rate or 30.0)
    try:
        result = check_setup(source, setup, max(frames, 1))
    finally:
        source.close()
    for line in result.lines:
        out.print(line, markup=False)
    if target is not None and result.gray is not None:
        ok, png = cv2.imencode(".png", annotate(result, setup))
        if ok:
            write_out(target, png.tobytes())
            out.print(f"frame judged → {target}", markup=False)
    if result.ready:
        out.print("ready: `formctl track` will start on this set-up", markup=False)
        return
    for fix in result.fixes:
        out.print(f"fix: {fix}", markup=False)
    raise InputError(f"the set-up is not ready: {len(result.fixes)} things to fix (above)")
