"""What the `formctl track` commands share: their typer app, the OpenCV check, the frame source
from the options, and the ``--out`` file each writes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from formctl.cli.common import app
from formctl.cli.complete import scenarios
from formctl.cli.extras import missing
from formctl.cli.verbosity import error
from formctl.errors import InputError
from formctl.results.target import claim

track_app = typer.Typer(
    help="The overhead camera tracker: markers on the robots → poses over UDP (see "
    "docs/how-to/tracking.md).",
    no_args_is_help=False,
    invoke_without_command=True,
    rich_markup_mode=None,
)


app.add_typer(track_app, name="track")


INSTALL = "the camera tracker needs OpenCV: pip install 'formctl[camera]'"


def need_opencv() -> None:
    if missing("cv2"):
        error(f"error: {INSTALL}")
        raise typer.Exit(2)


def one_source(**given: object) -> None:
    """`InputError` unless exactly one of the options ``given`` (name → value) is set."""
    if sum(v is not None and v != [] for v in given.values()) != 1:
        names = ", ".join(f"--{k}" for k in given)
        raise InputError(f"give exactly one frame source: {names}")


def open_frames(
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
    typer.Option(
        "--scenario",
        "-S",
        help="scenario with the tracking: section and the robots",
        autocompletion=scenarios,
    ),
]


def out_target(path: Path, default: str, force: bool) -> Path:
    """The ``--out`` file to write (`formctl.results.target.claim`: a folder gets ``default``
    inside it; an existing file is replaced only with ``force``), checked before any work."""
    return claim(path, Path(default), force=force)


def write_out(target: Path, data: bytes) -> None:
    from formctl.results.store import ResultFolder

    ResultFolder(target.parent).write_bytes(target.name, data)


BoardOption = Annotated[str, typer.Option(help="ChArUco squares across x down, e.g. 7x5")]


def board_spec(board: str, square: float, marker: float, dictionary: str) -> Any:
    from formctl.tracking.calibrate import BoardSpec

    try:
        nx, ny = (int(v) for v in board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board {board!r}: expected SQUARESxSQUARES, e.g. 7x5") from None
    return BoardSpec(nx, ny, square, marker, dictionary)
