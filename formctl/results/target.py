"""Where a command may write: the one rule every output path given by the user follows.

formctl replaces freely only what it owns: the files it names inside the folders it creates (a
run's ``<scenario>.mcap`` or ``animation.mp4``, a report folder holding its marker). A path the
user names is *claimed* by `claim`:

* a path that does not exist is written there (its parent folder must exist);
* an existing folder receives the output *inside* it, under the output's default name — the
  folder itself is never emptied, renamed or replaced;
* an existing file (or an existing default name inside the folder) is refused with one line
  unless ``force``; with ``force`` a file is replaced atomically, and a folder output (a rosbag2)
  replaces only a folder that holds nothing but what formctl writes there (``owned_folder``).

Replacement itself stays atomic (`formctl.results.store.ResultFolder` for files,
`replace_folder` for folder outputs): a failed write leaves the old output as it was.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from formctl.errors import InputError, RunError


def claim(
    out: str | Path | None,
    default: Path,
    *,
    force: bool = False,
    folder_output: bool = False,
    owned_folder: Callable[[Path], bool] | None = None,
    option: str = "--out",
) -> Path:
    """The path to write for ``option`` = ``out`` (None: ``default``, a name formctl owns in a
    folder it made). ``folder_output``: the output is a directory (a rosbag2), replaced only
    where ``owned_folder(path)`` holds. InputError for a path that would replace what formctl
    did not write, or whose parent folder does not exist."""
    if out is None:
        target = default
        owned = True
    else:
        target = Path(out)
        owned = False
        if target.is_dir() and not (folder_output and owned_folder and owned_folder(target)):
            target = target / default.name
    if not target.parent.is_dir():
        raise InputError(f"{option} {target}: the folder {target.parent} does not exist")
    if not (target.exists() or target.is_symlink()):
        return target
    if folder_output:
        if (
            target.is_symlink()
            or not target.is_dir()
            or not (owned_folder and owned_folder(target))
        ):
            raise InputError(
                f"{option} {target}: exists and is not a folder formctl writes; "
                "not replaced (choose another path)"
            )
    elif target.is_symlink() or not target.is_file():
        raise InputError(f"{option} {target}: exists and is not a file; not replaced")
    if not (owned or force):
        raise InputError(
            f"{option} {target}: exists; formctl does not replace what it may not have written "
            "— choose another path, or pass --force to replace it"
        )
    return target


def replace_folder(target: Path, write: Callable[[Path], object]) -> object:
    """Build a folder output with ``write(path)`` under a temporary name beside ``target``, then
    put it in place of ``target`` (which `claim` allowed to be replaced): the old folder is moved
    aside first and removed only once the new one is in place, so a failure at any point leaves
    the old output or none, never half of one. Returns what ``write`` returned."""
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    except OSError as exc:
        raise RunError(f"{target.parent}: cannot write: {exc.strerror}") from None
    try:
        result = write(tmp / target.name)
        if target.exists():
            os.replace(target, tmp / "replaced")
        os.replace(tmp / target.name, target)
    except OSError as exc:
        raise RunError(f"{target}: cannot write: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return result
