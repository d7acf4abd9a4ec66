"""The scenarios that ship with formctl, and how a scenario argument finds its file.

The files are ``formctl/scenarios/*.yaml``, package data (pyproject ``package-data``) that the
wheel carries; ``scenarios`` at the top of a checkout is a link to that folder, for the project
layout the examples use (``formctl run scenarios/column3.yaml``). `resolve` turns what a user
typed into a file:

1. an existing file wins (``formctl run ./my.yaml``, ``formctl run scenarios/column3.yaml``);
2. a bare name (no folder, ``.yaml`` optional) is a built-in scenario (``formctl run column3``);
3. no argument: ``scenarios/column3.yaml`` under the current folder when there is one (a project
   started by ``formctl init``), else the built-in column3.

Anything else is returned unchanged, and the loader reports it missing (with the built-in names
as a hint, `missing_hint`).
"""

from __future__ import annotations

from pathlib import Path

#: Folder of the built-in scenarios (inside the installed package).
BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
#: The scenario a command uses when none is given.
DEFAULT_NAME = "column3"
#: The project-local default, relative to the current folder.
LOCAL_DEFAULT = Path("scenarios") / f"{DEFAULT_NAME}.yaml"


def names() -> list[str]:
    """The built-in scenario names, sorted (``["column3", "epuck3", …]``)."""
    if not BUILTIN_DIR.is_dir():
        return []
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))


def files() -> list[Path]:
    """The built-in scenario files, sorted by name."""
    return [BUILTIN_DIR / f"{n}.yaml" for n in names()]


def builtin(name: str) -> Path | None:
    """The file of the built-in scenario ``name`` (``.yaml`` optional), or None."""
    stem = name[:-5] if name.endswith(".yaml") else name
    path = BUILTIN_DIR / f"{stem}.yaml"
    return path if stem and "/" not in stem and path.is_file() else None


def resolve(arg: str | Path | None) -> Path:
    """The file a scenario argument means (rules in the module docstring)."""
    if arg is None:
        return LOCAL_DEFAULT if LOCAL_DEFAULT.is_file() else BUILTIN_DIR / f"{DEFAULT_NAME}.yaml"
    path = Path(arg)
    if path.exists() or len(path.parts) != 1:
        return path
    return builtin(path.name) or path


def missing_hint() -> str:
    """``built-in scenarios: column3, epuck3, …`` for a not-found message."""
    return "built-in scenarios: " + ", ".join(names()) if names() else ""
