"""A lock on a results folder: one formctl process writes a folder at a time.

The lock is the file ``<folder>/.lock``, held with the operating system's advisory lock on the
open file (``fcntl.flock`` on POSIX, ``msvcrt.locking`` on Windows) and holding its holder's PID
as text. The system drops the lock when the holder's process ends, however it ends (SIGKILL
included), so a file a killed process left is no lock: the next writer takes it over. A system
with neither takes the lock by creating ``.lock.held`` exclusively, holding the PID too, and
takes over one whose PID names no live process (`_exclusive_lock`). The holder
removes the file when it lets go (`FolderLock.__exit__`, which an interrupt runs too); a second
writer is refused at once with a `RunError` naming the holder's PID, it never waits.
"""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path
from types import TracebackType

from formctl.errors import RunError

LOCK = ".lock"
#: Windows locks a byte range and forbids reading it: the lock is on one byte past the PID text.
_WINDOWS_BYTE = 1 << 20

#: The lock of the fallback (`_exclusive_lock`): created exclusively, holding the holder's PID.
HELD = ".lock.held"


def _exclusive_lock(fd: int, path: Path) -> bool:
    """Take the lock by creating `HELD` beside ``path`` (``O_CREAT | O_EXCL``: one creator
    wins) with this process's PID; a file whose PID names no live process is taken over. For a
    system with neither ``fcntl`` nor ``msvcrt``. Unlike the system's locks it can be fooled by
    a reused PID, and two writers taking over the same dead holder's file at the same instant
    may both win: the price of needing nothing but the file system."""
    held = path.with_name(HELD)
    for _ in range(2):
        try:
            h = os.open(held, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            pid = _pid_of(held)
            if pid is None or _alive(pid):  # being written, or held: refused
                return False
            _remove(held)  # left by a process that ended
            continue
        with os.fdopen(h, "w") as f:
            f.write(f"{os.getpid()}\n")
        return True
    return False


def _exclusive_unlock(fd: int, path: Path) -> None:
    _remove(path.with_name(HELD))


def _pid_of(path: Path) -> int | None:
    try:
        text = path.read_text("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists (POSIX's signal 0; elsewhere assumed alive)."""
    if os.name != "posix":
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, another user's
        return True
    return True


if sys.platform == "win32":
    import msvcrt

    def _try_lock(fd: int, path: Path) -> bool:
        os.lseek(fd, _WINDOWS_BYTE, os.SEEK_SET)
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True

    def _unlock(fd: int, path: Path) -> None:
        os.lseek(fd, _WINDOWS_BYTE, os.SEEK_SET)
        with contextlib.suppress(OSError):
            msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)

else:
    try:
        import fcntl
    except ImportError:  # a POSIX-like system without flock
        _try_lock, _unlock = _exclusive_lock, _exclusive_unlock
    else:

        def _try_lock(fd: int, path: Path) -> bool:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return False
            return True

        def _unlock(fd: int, path: Path) -> None:
            fcntl.flock(fd, fcntl.LOCK_UN)


class FolderLock:
    """``with FolderLock(folder):`` — hold ``folder``'s lock for the block, or raise a
    `RunError` (exit 3) ``<folder>: in use by another formctl (PID n) …`` when a live process
    holds it. Re-entering one FolderLock while it is held is an error of the caller."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        assert self._fd is None, "FolderLock is not re-entrant"
        # A holder letting go removes the file between our open and our lock now and then: the
        # lock we got is then on a removed file, and we open the new one (or create it) again.
        for _ in range(100):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise RunError(f"{self.folder}: cannot lock the folder: {exc.strerror}") from None
            if not _try_lock(fd, self.path):
                holder = _read_pid(fd)
                os.close(fd)
                raise RunError(
                    f"{self.folder}: in use by another formctl (PID {holder or 'unknown'}); "
                    "wait for it to end or stop it"
                )
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            _unlock(fd, self.path)
            os.close(fd)
        else:
            raise RunError(f"{self.folder}: cannot lock the folder: its lock file keeps changing")
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.ftruncate(fd, len(f"{os.getpid()}\n"))
        self._fd = fd
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        fd, self._fd = self._fd, None
        if fd is None:
            return
        # Removed while still locked (POSIX), so a waiter that opened it sees a removed file.
        removed = _remove(self.path)
        _unlock(fd, self.path)
        os.close(fd)
        if not removed:  # Windows removes no open file
            _remove(self.path)


def _read_pid(fd: int) -> int | None:
    """The PID the lock file holds, or None (not written yet, or not a number)."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        text = os.read(fd, 32).decode("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


def _remove(path: Path) -> bool:
    try:
        path.unlink()
    except FileNotFoundError:
        return True
    except OSError:
        return False
    return True
