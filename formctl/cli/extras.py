"""The optional stacks a command needs, checked before it does any work.

A command that needs an extra (`EXTRAS`) calls `require` first, before it compiles, simulates
or creates a folder: without the extra it ends with one line naming what to install
(``pip install 'formctl[physics]'``) and exit 2 (an `~formctl.errors.InputError`). The check
imports the modules, which the command then uses: an installation that fails to import is
missing too.
"""

from __future__ import annotations

import importlib

from formctl.errors import InputError

#: what needs an extra → (the modules it imports, the extra that brings them)
EXTRAS: dict[str, tuple[tuple[str, ...], str]] = {
    "physics": (("mujoco",), "physics"),
    "mcap": (("mcap", "foxglove"), "interop"),
    "rosbag2": (("rosbags",), "interop"),
    "parquet": (("pyarrow",), "interop"),
    "csv-wide": ((), "interop"),
    "mp4": (("imageio_ffmpeg",), "video"),
    "gif": (("PIL",), "video"),
    "recording": (("rosbags", "mcap", "mcap_protobuf"), "interop"),
    "live": (("foxglove",), "interop"),
    "camera": (("cv2",), "camera"),
    "scheduler": (("dask", "distributed"), "dask"),
}

#: how the line names what is missing, where the module's name would not say it
NAMED = {
    "physics": "the physics backend needs MuJoCo",
    "scheduler": "--scheduler needs Dask's distributed client",
    "camera": "the camera tracker needs OpenCV",
}


def missing(module: str) -> bool:
    """Whether ``module`` cannot be imported: not installed, broken, or hidden
    (``sys.modules[module] = None``)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return True
    return False


def require(what: str) -> None:
    """An `InputError` naming the extra to install when a module ``what`` needs is missing."""
    modules, extra = EXTRAS[what]
    for m in modules:
        if missing(m):
            needs = NAMED.get(what, f"{what} needs {m}")
            raise InputError(f"{needs}: pip install 'formctl[{extra}]'")
