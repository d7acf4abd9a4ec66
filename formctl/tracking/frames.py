"""Frame sources: a camera index, a video file, or any iterator of images; each frame carries
its capture time (epoch seconds, the pose format's ``t``, and host monotonic seconds for the
latency). A camera's frame is captured when it is read (a frame stream's carries its own
time); a recorded file's (a video, an image sequence) at the time the source was opened plus
its time in the file, so ``t`` advances with the recording, not with how fast it decodes.

What can go wrong, and what it gives:

* a video file that does not exist or cannot be decoded → `InputError` at open;
* a camera that cannot be opened → `RunError` at open;
* a camera that stops delivering frames mid-run (unplugged) → `RunError` when it happens;
* a video that ends → the iteration ends (`FrameSource.ended` says why);
* a stream cut inside a frame → the iteration ends, `FrameSource.fault` says where (the frames
  that came are whole, but the run did not see all the sender sent: ``formctl track`` exits 3);
* a stamped frame whose capture time is not finite, or does not advance past the last good one
  (a frozen or backwards clock) → a frame with ``gray`` None and the ``problem``, counted in
  `FrameSource.fault` (its pose would carry a time that lies);
* a corrupt frame (not an 8-bit grey or colour image) → a `Frame` whose ``gray`` is None and
  whose ``problem`` says what was wrong; the tracker skips it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError, RunError

CAMERA_GRACE = 10
"""Consecutive failed reads after which a camera counts as gone."""


@dataclass
class Frame:
    """One frame: index from 0; t: capture time [s since the epoch]; mono: capture time [s,
    host monotonic]; stream_t: time in the stream [s] (video position; camera: since start);
    gray: (H, W) uint8, or None for a corrupt frame, with ``problem`` saying why."""

    index: int
    t: float
    mono: float
    stream_t: float
    gray: NDArray[np.uint8] | None
    problem: str | None = None


def to_gray(image: Any) -> tuple[NDArray[np.uint8] | None, str | None]:
    """An image as (H, W) uint8 grey, or (None, why) when it is not an 8-bit image."""
    if not isinstance(image, np.ndarray):
        return None, f"not an image array ({type(image).__name__})"
    if image.dtype != np.uint8:
        return None, f"pixels are {image.dtype}, expected 8-bit"
    if image.ndim == 2 and min(image.shape) >= 16:
        return image, None
    if image.ndim == 3 and image.shape[2] in (3, 4) and min(image.shape[:2]) >= 16:
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        return np.asarray(cv2.cvtColor(image, code), np.uint8), None
    return None, f"shape {image.shape} is not an image of at least 16x16 pixels"


class FrameSource:
    """Iterator of `Frame` over an OpenCV capture or a Python iterable. ``stamped``: the
    iterable yields (capture epoch s, image) pairs, from a source that knows when the frame was
    taken (a frame stream); otherwise the time a frame is taken in is its capture time."""

    def __init__(
        self,
        name: str,
        iterator: Iterator[Any],
        fps: float | None,
        live: bool,
        stamped: bool = False,
    ):
        self.name = name
        self.fps = fps
        self.live = live
        self.stamped = stamped
        self.ended: str | None = None
        self.cut: str | None = None  # set by a stream cut inside a frame: where
        self.bad_clock = 0
        self._first_bad_clock: str | None = None
        self._last_captured = -math.inf
        self._it = iterator
        self._index = 0
        self._t0 = time.monotonic()
        self._epoch0 = time.time()

    def __iter__(self) -> Iterator[Frame]:
        return self

    @property
    def fault(self) -> str | None:
        """Why the frames read cannot be all there was, or not all true (one line): a stream
        cut inside a frame, frames skipped for their capture clock; None when all was well."""
        parts = [self.cut] if self.cut else []
        if self.bad_clock:
            parts.append(
                f"{self.name}: {self.bad_clock} frame{'s' * (self.bad_clock != 1)} skipped "
                "for a capture time that lies "
                f"(first: {self._first_bad_clock})"
            )
        return "; ".join(parts) or None

    def _clock_problem(self, index: int, captured: float) -> str | None:
        """Why capture time ``captured`` [epoch s] of frame ``index`` cannot be used, or None."""
        if not math.isfinite(captured):
            return f"frame {index}: capture time {captured} is not a time"
        if captured == self._last_captured:
            return f"frame {index}: capture clock frozen at {captured:.6f} s"
        if captured < self._last_captured:
            back = self._last_captured - captured
            return f"frame {index}: capture clock went back {back:.6g} s, to {captured:.6f} s"
        self._last_captured = captured
        return None

    def __next__(self) -> Frame:
        try:
            item = next(self._it)
        except StopIteration:
            self.ended = self.ended or f"{self.name}: ended after {self._index} frames"
            raise
        mono, t = time.monotonic(), time.time()
        clock = None
        if self.stamped:
            captured, image = item
            clock = self._clock_problem(self._index, captured)
            if clock is None:
                mono, t = mono - max(t - captured, 0.0), captured  # latency from the capture
        else:
            image = item
        stream_t = mono - self._t0 if self.live or not self.fps else self._index / self.fps
        if not (self.live or self.stamped) and self.fps:  # a recording: its own clock
            t = self._epoch0 + stream_t
        gray, problem = to_gray(image)
        if clock is not None:
            self.bad_clock += 1
            self._first_bad_clock = self._first_bad_clock or clock
            gray, problem = None, clock.partition(": ")[2]
        frame = Frame(self._index, t, mono, stream_t, gray, problem)
        self._index += 1
        return frame

    def close(self) -> None:
        close = getattr(self._it, "close", None)
        if close is not None:
            close()


def _capture_frames(cap: cv2.VideoCapture, name: str, live: bool, src: list) -> Iterator[Any]:
    failed = 0
    count = 0
    try:
        while True:
            ok, image = cap.read()
            if ok:
                failed = 0
                count += 1
                yield image
                continue
            if not live:
                expected = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
                short = expected > 0 and count < expected - 1
                src[0].ended = f"{name}: ended after {count} frames" + (
                    f" of {expected} (the file may be truncated)" if short else ""
                )
                return
            failed += 1
            if failed >= CAMERA_GRACE:
                raise RunError(
                    f"{name}: stopped delivering frames after {count} frames "
                    "(unplugged, or taken by another program?)"
                )
            time.sleep(0.01)
    finally:
        cap.release()


def open_camera(index: int) -> FrameSource:
    """Frames of camera ``index`` (0: the first webcam)."""
    cap = cv2.VideoCapture(index)
    if not cap.isOpened():
        cap.release()
        raise RunError(f"camera {index}: cannot open it (no such device, or it is busy)")
    holder: list = []
    src = FrameSource(
        f"camera {index}",
        _capture_frames(cap, f"camera {index}", True, holder),
        cap.get(cv2.CAP_PROP_FPS) or None,
        live=True,
    )
    holder.append(src)
    return src


def open_video(path: str | Path) -> FrameSource:
    """Frames of a video file, as fast as they decode (the tracker paces them)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"video {p}: no such file")
    cap = cv2.VideoCapture(str(p))
    ok = cap.isOpened()
    if ok:
        ok, first = cap.read()
    if not ok:
        cap.release()
        raise InputError(f"video {p}: cannot decode it (not a video OpenCV can read)")
    cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
    fps = cap.get(cv2.CAP_PROP_FPS)
    holder: list = []
    src = FrameSource(
        f"video {p}",
        _capture_frames(cap, f"video {p}", False, holder),
        fps if fps and fps > 0 else None,
        live=False,
    )
    holder.append(src)
    return src


def from_images(images: Iterable[Any], name: str = "frames", fps: float | None = None):
    """Frames from any iterable of images (arrays); ``fps`` for their stream times."""
    return FrameSource(name, iter(images), fps, live=fps is None)
