"""Image sequences as a frame source: `formctl track --images 'frames/*.png'` (a glob),
``--images 'frame%05d.png'`` (a printf pattern, numbered from 0 or 1 up to the first gap) or
``--images frames/`` (every image file in a folder).

Files are taken in natural order (``f2.png`` before ``f10.png``); each is one frame, its stream
time index / fps [s] (``--fps``: a sequence has no frame rate of its own). A file that cannot be
read as an image is a corrupt frame (skipped by the tracker, counted), not the end of the run.
"""

from __future__ import annotations

import glob
import re
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from formctl.errors import InputError
from formctl.tracking.frames import FrameSource

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
"""The files a folder's sequence takes."""
PRINTF = re.compile(r"%0?\d*d")


def _natural(path: str) -> list:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path)]


def _numbered(pattern: str) -> list[str]:
    """``frame%05d.png`` → the files frame00000.png (or …01), … up to the first missing one."""
    try:
        first = next((k for k in (0, 1) if Path(pattern % k).is_file()), None)
    except (TypeError, ValueError):
        raise InputError(f"--images {pattern}: not a printf pattern like frame%05d.png") from None
    paths: list[str] = []
    k = first
    while k is not None and Path(pattern % k).is_file():
        paths.append(pattern % k)
        k += 1
    return paths


def image_paths(spec: str) -> list[str]:
    """The files of an image sequence ``spec`` (folder, printf pattern or glob), in order;
    `InputError` when none."""
    p = Path(spec)
    if p.is_dir():
        paths = [str(f) for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES]
    elif len(PRINTF.findall(spec)) == 1 and spec.count("%") == 1:
        paths = _numbered(spec)
    else:
        paths = [f for f in glob.glob(spec) if Path(f).is_file()]
    if not paths:
        raise InputError(
            f"--images {spec}: no image files (give a folder, a glob like 'frames/*.png' or a "
            "numbered pattern like 'frame%05d.png')"
        )
    return sorted(paths, key=_natural)


def _read(paths: list[str]) -> Iterator[object]:
    for path in paths:
        image = cv2.imread(path, cv2.IMREAD_UNCHANGED)
        yield image if isinstance(image, np.ndarray) else None  # a corrupt frame


def open_images(spec: str, fps: float) -> FrameSource:
    """The frames of an image sequence at ``fps`` frames per second of stream time."""
    if not fps > 0:
        raise InputError(f"--fps {fps:g}: expected a frame rate > 0")
    paths = image_paths(spec)
    return FrameSource(f"images {spec} ({len(paths)} files)", _read(paths), fps, live=False)
