"""The emulator's overhead camera: `formctl emulate --camera tcp://127.0.0.1:PORT` (or
``--camera-video out.avi``) renders the emulated robots' true poses as a camera over the arena
would see them, for `formctl track --stream` — the whole chain emulator → frames → tracker →
UDP → drive → emulator, without hardware.

The arena is the scenario's ``tracking:`` section (its anchors, markers, dictionary); the camera
is `formctl.tracking.render.overhead_camera` at 1280×720 (or ``--camera-size``) framing the
anchors (60° field of view, like a common webcam), its intrinsics written to a calibration
file that `formctl track --calibration FILE` reads. Frames go over loopback TCP: a 900 KB
frame does not fit a datagram. Every refusal is an `InputError` raised before anything is
written or served.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError
from formctl.results.store import ResultFolder
from formctl.scenario import Scenario
from formctl.tracking.floor import MIN_ANCHORS
from formctl.tracking.render import Optics, SyntheticCamera, overhead_camera, scene_for
from formctl.tracking.stream import CameraFeed, FrameServer, VideoSink, parse_stream_url

SIZE = (1280, 720)
"""The synthetic camera's default frame size [px] (the tracker's measured figures are for it)."""
DEFAULT_RATE = 30.0
"""Frames per second when neither ``--camera-rate`` nor ``tracking.rate`` says [Hz]."""


def parse_size(text: str) -> tuple[int, int]:
    """``1280x720`` → (1280, 720); `InputError` otherwise (16 … 4096 px a side)."""
    w, _, h = text.lower().partition("x")
    if not (w.isdigit() and h.isdigit() and 16 <= int(w) <= 4096 and 16 <= int(h) <= 4096):
        raise InputError(f"--camera-size {text!r}: expected WIDTHxHEIGHT in pixels, e.g. 1280x720")
    return int(w), int(h)


def check_camera_options(
    s: Scenario, url: str | None, video: Path | None, calibration: Path | None, rate: float | None
) -> float:
    """Refuse what cannot work, before the emulator starts; the frame rate [Hz] to use."""
    if url is not None and video is not None:
        raise InputError("give --camera or --camera-video, not both")
    if url is not None and url.startswith("udp://"):
        raise InputError(
            f"--camera {url}: frames go over TCP, tcp://127.0.0.1:PORT — a 1280×720 frame is "
            "900 KB, fourteen times the largest UDP datagram (poses go over UDP, from "
            "`formctl track --send`)"
        )
    if url is not None:
        parse_stream_url(url)
    if len(s.tracking.anchors) < MIN_ANCHORS:
        raise InputError(
            f"--camera: the scenario's tracking.anchors has {len(s.tracking.anchors)} anchors, "
            f"need at least {MIN_ANCHORS} around the arena (see docs/how-to/tracking.md)"
        )
    if calibration is None:
        raise InputError(
            "--camera needs --camera-calibration FILE: where to write the synthetic camera's "
            "intrinsics, for `formctl track --calibration FILE`"
        )
    for path, option in ((calibration, "--camera-calibration"), (video, "--camera-video")):
        if path is not None and (path.is_dir() or not _parent(path).is_dir()):
            raise InputError(f"{option} {path}: cannot write there (not a file in a folder)")
    fps = rate if rate is not None else (s.tracking.rate or DEFAULT_RATE)
    if not (math.isfinite(fps) and 0 < fps <= 120):
        raise InputError(f"--camera-rate {fps:g}: expected a rate in (0, 120] Hz")
    return fps


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def emulator_camera(
    s: Scenario,
    ids: list[int],
    poses: Callable[[], NDArray[np.float64]],
    *,
    url: str | None,
    video: Path | None,
    calibration: Path,
    rate: float,
    size: tuple[int, int] = SIZE,
    seed: int = 0,
) -> CameraFeed:
    """A started feed of ``poses()`` (N, 3) [m, m, rad] of the markers ``ids``, into a
        `FrameServer` at ``url`` or a `VideoSink` at ``video``, at ``rate`` [Hz], frames of ``size``
    (width, height) [px]; the camera's
        calibration written to ``calibration`` first. ``feed.sinks[0].url`` is where it serves."""
    scene = scene_for(s.tracking)
    cal, pose = overhead_camera(*size, scene)
    text = json.dumps(cal.to_json(), indent=2) + "\n"
    ResultFolder(_parent(calibration)).write_bytes(calibration.name, text.encode())
    sink = FrameServer(url) if url is not None else VideoSink(video or "", rate, size)
    camera = SyntheticCamera(cal, pose, scene, Optics(noise_bank=True), seed=seed)
    feed = CameraFeed(camera, ids, poses, rate, [sink])
    feed.start()
    return feed
