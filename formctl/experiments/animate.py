"""`animate_run`: a run folder → an MP4 or GIF of the robots moving (`formctl.figures.animation`),
written atomically into the run folder (``animation.mp4`` / ``animation.gif``) or to ``out``
(claimed by `formctl.results.target.claim`: an existing folder gets the video inside it, an
existing file is replaced only with ``force``)."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from formctl.errors import InputError
from formctl.results.export.run_data import read_run
from formctl.results.store import ResultFolder
from formctl.results.target import claim

KINDS = ("mp4", "gif")


@dataclass
class Animation:
    """Where the animation was written, its frame count and size [px]."""

    path: Path
    frames: int
    width: int
    height: int


def animate_run(
    run_dir: str | Path,
    kind: str = "mp4",
    fps: float = 20.0,
    speed: float = 1.0,
    width: int = 960,
    out: str | Path | None = None,
    force: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> Animation:
    """Render the run at ``fps`` frames per second of video, ``speed`` simulated seconds per
    second (1: real time), ``width`` pixels wide; ``progress(done, total)`` after each frame."""
    from formctl.figures.animation import frame_ticks, frames, write_gif, write_mp4

    if kind not in KINDS:
        raise InputError(f"unknown animation kind {kind!r} (mp4 or gif)")
    if not (0 < fps <= 120):
        raise InputError(f"--fps: {fps:g} is not in (0, 120]")
    if not (0 < speed <= 1000):
        raise InputError(f"--speed: {speed:g} is not in (0, 1000]")
    if not (64 <= width <= 3840):
        raise InputError(f"--width: {width} is not in [64, 3840] px")
    data = read_run(run_dir)
    target = claim(out, data.folder / f"animation.{kind}", force=force)
    folder = ResultFolder(target.parent)
    total = len(frame_ticks(data, fps, speed))
    it = frames(data, fps, speed, width)
    first = next(it)
    h, w = first.shape[:2]

    def chained() -> Iterator[Any]:
        yield first
        for j, frame in enumerate(it, start=1):
            if progress is not None:
                progress(j, total)
            yield frame
        if progress is not None:
            progress(total, total)

    if kind == "gif":
        counted: list[int] = []
        folder.write_file(target.name, lambda f: counted.append(write_gif(chained(), f, fps)),
                          binary=True)  # fmt: skip
        return Animation(target, counted[0], w, h)
    with tempfile.TemporaryDirectory(prefix=".formctl-video.", dir=target.parent) as tmp:
        video = Path(tmp) / "v.mp4"
        n = write_mp4(chained(), video, fps)
        folder.write_bytes(target.name, video.read_bytes())
    return Animation(target, n, w, h)
