"""Tracker poses as JSON lines: read live from a pipe (``-``, `StreamSource`) or replayed from a
file at the pace of their ``t`` (``file:PATH``, `FileSource`).

Both read within the bounds of `formctl.backends.epuck.intake` (`READ_BYTES`, `READ_DATAGRAMS`
per read), so an endless input (``/dev/urandom``, a line that never ends) costs a bounded part
of each tick and the run's stop flag is read between ticks. A line longer than `MAX_MESSAGE`
is counted as oversized and skipped, in bounded pieces. A NUL byte means the input is not JSON
lines at all (``/dev/zero``, a binary file): `InputError` naming the line.
"""

from __future__ import annotations

import math
import os
import select
from typing import BinaryIO

import numpy as np

from formctl.backends.epuck.intake import READ_BYTES, READ_DATAGRAMS, MessageIntake
from formctl.backends.epuck.messages import MAX_MESSAGE, MessageError, parse_message
from formctl.backends.epuck.poses import STALE_AFTER
from formctl.backends.epuck.sanity import PoseSanity
from formctl.errors import InputError


def _no_nul(spec: str, line: int, data: bytes) -> None:
    """`InputError` when ``data``, which starts on line number ``line``, holds a NUL byte."""
    at = data.find(b"\0")
    if at >= 0:
        line += data.count(b"\n", 0, at)
        raise InputError(f"{spec}: line {line}: a NUL byte; expected JSON lines (one pose each)")


class StreamSource(MessageIntake):
    """Poses from JSON lines on a pipe or terminal (``-``: standard input), read as they come.

    fd: the file descriptor to read (non-blocking reads through ``select``).
    """

    def __init__(
        self,
        fd: int,
        ids: list[int],
        stale_after: float = STALE_AFTER,
        spec: str = "-",
        sanity: PoseSanity | None = None,
    ):
        super().__init__(spec, ids, stale_after, sanity)
        self._fd = fd
        self._buf = b""
        self._skipping = False  # inside a line too long to keep
        self._line = 1
        self.eof = False

    def _drain(self, now: float) -> bool:
        spent = 0
        while not self.eof and spent < READ_BYTES:
            if not select.select([self._fd], [], [], 0)[0]:
                return False
            chunk = os.read(self._fd, 65536)
            if not chunk:
                self.eof = True
                break
            spent += len(chunk)
            self._feed(chunk, now)
        if self.eof and self._buf:
            self._feed(b"\n", now)
        if spent >= READ_BYTES:
            self.stats.throttled += 1
            return True
        return False

    def _feed(self, chunk: bytes, now: float) -> None:
        _no_nul(self.spec, self._line, chunk)
        if self._skipping:
            end = chunk.find(b"\n")
            if end < 0:
                return
            self._skipping = False
            self._line += 1
            chunk = chunk[end + 1 :]
        *lines, self._buf = (self._buf + chunk).split(b"\n")
        for line in lines:
            if line.strip():
                self._take(line, now, self.spec)
            self._line += 1
        if len(self._buf) > MAX_MESSAGE:  # a runaway line: count it, skip to its end
            self.stats.received += 1
            self.stats.oversized += 1
            self._buf = b""
            self._skipping = True


class FileSource(MessageIntake):
    """Poses replayed from a JSON-lines file at the pace of their ``t`` fields.

    The first line with a ``t`` is played at `start`; a line without ``t`` plays with the line
    before it.
    """

    wall_clock = False

    def __init__(
        self,
        path: str,
        ids: list[int],
        stale_after: float = STALE_AFTER,
        sanity: PoseSanity | None = None,
    ) -> None:
        super().__init__(f"file:{path}", ids, stale_after, sanity)
        try:
            self._file: BinaryIO = open(path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise InputError(f"{self.spec}: {exc.strerror or exc}") from None
        self._t0: float | None = None
        self._start = 0.0
        self._pending: tuple[bytes, float | None] | None = None
        self._last_t: float | None = None
        self._line = 0
        self._skipping = False  # inside a line longer than MAX_MESSAGE
        self._spent = 0  # bytes read by the current drain

    def start(self, now: float) -> None:
        self._start = now

    def _readline(self, size: int) -> bytes:
        line = self._file.readline(size)
        self._spent += len(line)
        _no_nul(self.spec, self._line + 1, line)
        if line.endswith(b"\n"):
            self._line += 1
        return line

    def _next(self) -> tuple[bytes, float | None] | None:
        """The next line to play and its time; None at the end of the file or of this read's
        budget (a long line's rest is skipped over several reads)."""
        while self._skipping:
            if self._spent >= READ_BYTES:
                return None
            piece = self._readline(65536)
            if not piece:
                self._skipping = False
                return None
            self._skipping = not piece.endswith(b"\n")
        line = self._readline(MAX_MESSAGE + 1)
        if not line:
            return None
        if len(line) > MAX_MESSAGE:
            self._skipping = not line.endswith(b"\n")
            return b"x" * (MAX_MESSAGE + 1), self._last_t
        t: float | None = self._last_t
        try:
            records = parse_message(line)
        except MessageError:  # _take counts it; it plays with the line before it
            return line, t
        stamps = [r[1] for r in records if r[1] is not None]
        if stamps:
            t = min(stamps)
            window = self.sanity.clock_window if self.sanity is not None else math.inf
            if self._last_t is not None and t - self._last_t > window:
                # the file's clock jumps ahead: playing it would hold every later line back
                return _BAD_TIME, self._last_t
        self._last_t = t
        return line, t

    def _drain(self, now: float) -> bool:
        self._spent = 0
        for _ in range(READ_DATAGRAMS):
            if self._spent >= READ_BYTES:
                break
            if self._pending is None:
                self._pending = self._next()
                if self._pending is None:
                    return self._skipping
            line, t = self._pending
            if t is not None:
                if self._t0 is None:
                    self._t0 = t
                if t - self._t0 > now - self._start:
                    return False
            self._pending = None
            if line is _BAD_TIME:
                self.stats.received += 1
                self.stats.bad_time += 1
            elif line.strip():
                self._take(line.rstrip(b"\n"), now, self.spec)
        self.stats.throttled += 1
        return True

    def forget(self, paused_at: float, now: float) -> None:
        """After a suspension: the replay resumes where it was (its clock shifted), poses lost
        until the next line plays."""
        self._start += now - paused_at
        self._table.received[:] = -np.inf

    def close(self) -> None:
        self._file.close()


_BAD_TIME = b"\0bad-time"
"""Stands for a file line whose t jumps ahead (`FileSource._next`)."""
