"""What this platform offers of POSIX, for the few parts of formctl that need it.

Simulation, sweeps, reports, exports and evaluation need nothing POSIX-only; they run on
Linux, macOS and Windows alike (docs/reference/platforms.md). What is POSIX-only:

* the terminal's signals: SIGHUP (a closed terminal or ssh session), SIGQUIT (Ctrl-\\), SIGTSTP
  and SIGCONT (Ctrl-Z, ``fg``). `signals` gives those of a list this platform has, so a stop
  handler installs what exists (Windows has SIGINT and SIGTERM; Ctrl-Z does not pause there);
* the path separator: a scenario written on Windows may name ``calib\\camera.json``;
  `native_path` reads such a relative path with ``/`` where ``\\`` is no separator;
* the robot link and its emulator: pyserial's POSIX port (``termios``, ``fcntl``), the
  emulator's pseudo-terminals (``pty``, ``tty``) and ``select`` on pipes. `require` names what
  is missing, so ``formctl drive`` and ``formctl emulate`` refuse in one line instead of failing
  halfway.
"""

from __future__ import annotations

import importlib
import os
import signal
from pathlib import PureWindowsPath

from formctl.errors import InputError

#: The modules ``formctl drive`` and ``formctl emulate`` need beyond the standard library's
#: portable part (pyserial's POSIX backend, the emulator's pseudo-terminals).
LINK_MODULES = ("termios", "fcntl", "pty", "tty")


def signals(*names: str) -> tuple[signal.Signals, ...]:
    """The signals among ``names`` (``"SIGHUP"``, …) that this platform defines, in order."""
    return tuple(getattr(signal, n) for n in names if isinstance(getattr(signal, n, None), int))


def missing(modules: tuple[str, ...] = LINK_MODULES) -> list[str]:
    """Which of ``modules`` this Python cannot import."""
    gone = []
    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            gone.append(name)
    return gone


def require(command: str, modules: tuple[str, ...] = LINK_MODULES) -> None:
    """An `InputError` (exit 2) naming ``command`` when this is no POSIX system with
    ``modules``: ``formctl drive needs a POSIX system (Linux or macOS): no termios, fcntl here``."""
    gone = missing(modules)
    if os.name != "posix" and not gone:
        gone = ["os.name == 'posix'"]
    if gone:
        raise InputError(
            f"formctl {command} needs a POSIX system (Linux or macOS): no {', '.join(gone)} "
            "here; simulation, sweeps, reports and exports run on this system"
        )


def native_path(text: str) -> str:
    """A path of a scenario field as this system writes it: a relative Windows path
    (``calib\\camera.json``, ``..\\logs\\poses.jsonl``) with ``/`` on POSIX; anything else — a
    POSIX path, an absolute Windows path (``C:\\…``, meaningless here), a URL, on Windows every
    path — unchanged. ``file:PATH`` (a pose source) has its PATH so read."""
    if text.startswith("file:"):
        return "file:" + native_path(text[len("file:") :])
    if os.sep == "\\" or "\\" not in text or "://" in text:
        return text
    windows = PureWindowsPath(text)
    if windows.drive or windows.root:
        return text
    return windows.as_posix()
