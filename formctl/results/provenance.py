"""What produced a result: the ``provenance`` block of every ``summary.json`` and ``sweep.yaml``.

`collect` gathers, at the end of a run or sweep (`Provenance` is its schema, in
`formctl.results.schema`):

* ``formctl``: the version; ``git``: the commit and whether the work tree had changes
  (``dirty``), when formctl runs from a git checkout (None for an installed wheel);
* ``scenario_git``: the same of the git repository holding the scenario file (the lab's own
  repository: the commit a reader of the results asks for), None when it is in none (a run
  and a sweep record it: their scenario is a file);
* ``python`` and the versions of the libraries the numbers depend on (`LIBRARIES`, read from
  the installed distributions' metadata: nothing is imported for it);
* ``command``: the command line as typed (``shlex.join`` of ``sys.argv``), ``host`` and
  ``platform``;
* ``started`` and ``finished``: ISO 8601 local times with their UTC offset
  (``2026-12-15T11:23:32+01:00``).

formctl's own checkout and the libraries' versions are read once per process (the code a
process runs is the code it loaded; each read cost 5-10 ms, which a process running many
runs, a test suite or a notebook, paid every time); the scenario's repository is asked anew
for every result, since a lab commits its scenarios between runs.

Git is asked with a 2 s limit and a missing git, a non-checkout or a timeout give ``git: null``:
provenance never stops a run.
"""

from __future__ import annotations

import functools
import platform
import shlex
import socket
import subprocess
import sys
from datetime import datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import formctl

#: The distributions whose versions are recorded: the numerics, the models and the outputs.
LIBRARIES = ("numpy", "numba", "scipy", "pandas", "matplotlib", "pydantic", "pyyaml", "pyserial")

_SOURCE = Path(formctl.__file__).resolve().parent.parent


def now() -> str:
    """The local time with its UTC offset, to the second (ISO 8601)."""
    return datetime.now().astimezone().isoformat(timespec="seconds")


def epoch(stamp: str) -> float:
    """The Unix time [s] of a `now` stamp (``started``, ``created``): the wall-clock time of a
    run's t = 0 as its folder records it. ValueError when it is not ISO 8601."""
    return datetime.fromisoformat(stamp).timestamp()


def library_versions() -> dict[str, str | None]:
    """Installed version of each of `LIBRARIES` (None: not installed), read once per process."""
    return dict(_library_versions())


@functools.cache
def _library_versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _git(*args: str, where: Path = _SOURCE) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(where), *args],
            capture_output=True,
            text=True,
            timeout=2,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def git_state(where: Path | None = None) -> dict[str, Any] | None:
    """``{"commit": sha, "dirty": bool}`` of the checkout formctl runs from (read once per
    process), or of the repository holding the folder ``where`` (git looks up from it); None
    outside one."""
    if where is None:
        state = _own_git_state()
        return None if state is None else dict(state)
    return _git_state(where)


@functools.cache
def _own_git_state() -> dict[str, Any] | None:
    if not (_SOURCE / ".git").exists():  # an installed package: site-packages is no checkout
        return None
    return _git_state(_SOURCE)


def _git_state(where: Path) -> dict[str, Any] | None:
    """One ``git status`` (porcelain v2, git 2.11 on): its ``# branch.oid`` header is the
    commit, any other line a change to a tracked file."""
    status = _git("status", "--porcelain=v2", "--branch", "--untracked-files=no", where=where)
    if status is None:
        return None
    lines = status.splitlines()
    commit = next((x.split()[2] for x in lines if x.startswith("# branch.oid ")), None)
    if commit is None or commit == "(initial)":  # a repository without a commit yet
        return None
    return {"commit": commit, "dirty": any(not x.startswith("#") for x in lines)}


def command_line() -> str:
    """The command line as typed: ``formctl run column3 --no-plots`` (the script's or
    ``python -m formctl``'s path shortened to ``formctl``)."""
    argv = list(sys.argv) or [""]
    if Path(argv[0]).name in ("formctl", "__main__.py"):
        argv[0] = "formctl"
    return shlex.join(argv)


def collect(started: str, scenario: str | Path | None = None) -> dict[str, Any]:
    """The provenance of a result that began at ``started`` (`now`) and ends now; with
    ``scenario`` (its file), the state of the repository holding it."""
    found: dict[str, Any] = {"formctl": formctl.__version__, "git": git_state()}
    if scenario is not None:
        where = Path(scenario).resolve().parent
        found["scenario_git"] = git_state(where) if where.is_dir() else None
    return found | {
        "python": platform.python_version(),
        "libraries": library_versions(),
        "command": command_line(),
        "host": socket.gethostname(),
        "platform": platform.platform(terse=True),
        "started": started,
        "finished": now(),
    }
