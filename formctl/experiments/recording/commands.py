"""Commanded body velocities of a recording, per source, as `formctl identify` reads them.

A command is (t [s], v [m/s], ω [rad/s]): a ``geometry_msgs/Twist`` (``linear.x``,
``angular.z``; its time is the log time, a Twist has no header) or a
``geometry_msgs/TwistStamped`` (its header stamp, or the log time when the stamp is zero) in a
bag or MCAP, keyed by its topic; a table's ``v`` and ``omega`` columns, keyed by its ``robot``
value. Unlike a pose, a command cannot be missing (a robot applies whatever it was last sent):
a command that is not finite, or beyond ±`MAX_COMMAND`, is an `InputError`.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from formctl.errors import InputError
from formctl.experiments.recording.limits import (
    MAX_COMMAND,
    MAX_COMMANDS,
    MAX_NAME,
    MAX_SOURCES,
    MAX_TIME_S,
)

#: Message types read as commands (ROS 2 and ROS 1 spellings).
COMMAND_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped",
                 "geometry_msgs/Twist", "geometry_msgs/TwistStamped")  # fmt: skip


def command_type(msgtype: str) -> bool:
    """Whether messages of ``msgtype`` are read as commands."""
    return msgtype in COMMAND_TYPES


def source_columns(
    by_source: dict[str, tuple[array[float], ...]], src: str, n: int, where: str, what: str
) -> tuple[array[float], ...]:
    """The ``n`` float64 columns of source ``src`` in ``by_source``, made on its first use: an
    `InputError` (``where``, a name over `MAX_NAME` characters or more than `MAX_SOURCES`
    ``what`` sources) before anything is allocated for a source that breaks the bounds."""
    cols = by_source.get(src)
    if cols is None:
        if len(src) > MAX_NAME:
            raise InputError(f"{where}: a source name longer than {MAX_NAME} characters")
        if len(by_source) >= MAX_SOURCES:
            raise InputError(f"{where}: more than {MAX_SOURCES} {what} sources")
        cols = by_source[src] = tuple(array("d") for _ in range(n))
    return cols


class Commands:
    """The commands of every source of one recording: (t, v, ω) arrays of float64 per source,
    at most `MAX_COMMANDS` in all and `MAX_SOURCES` sources."""

    def __init__(self, where: str):
        self.where = where
        self.by_source: dict[str, tuple[array[float], ...]] = {}
        self.count = 0

    def _source(self, src: str) -> tuple[array[float], ...]:
        return source_columns(self.by_source, src, 3, self.where, "command")

    def _take(self, n: int) -> None:
        self.count += n
        if self.count > MAX_COMMANDS:
            raise InputError(
                f"{self.where}: more than {MAX_COMMANDS:,} commands (the reader's limit)"
            )

    def add(self, src: str, t: float, v: float, omega: float, at: str = "") -> None:
        """One command; ``at`` locates it for an error (``line 12``, a topic)."""
        where = f"{self.where}: {at}: " if at else f"{self.where}: "
        if not math.isfinite(t) or abs(t) > MAX_TIME_S:
            raise InputError(f"{where}time {t!r} is not a finite time within ±{MAX_TIME_S:g} s")
        for name, value in (("v", v), ("omega", omega)):
            if not abs(value) <= MAX_COMMAND:
                raise InputError(
                    f"{where}command {name} = {value!r}: not a finite number within "
                    f"±{MAX_COMMAND:g}"
                )
        cols = self._source(src)
        self._take(1)
        for col, value in zip(cols, (t, v, omega), strict=True):
            col.append(value)

    def extend(self, src: str, t: np.ndarray, v: np.ndarray, omega: np.ndarray,
               lines: np.ndarray) -> None:  # fmt: skip
        """Many commands of one source: (K,) arrays; ``lines`` (K,) locate a bad one."""
        t, v, omega = (np.asarray(a, float) for a in (t, v, omega))
        bad = ~((np.abs(t) <= MAX_TIME_S) & (np.abs(v) <= MAX_COMMAND)
                & (np.abs(omega) <= MAX_COMMAND))  # fmt: skip
        if bad.any():
            k = int(np.argmax(bad))
            self.add(src, float(t[k]), float(v[k]), float(omega[k]), f"line {lines[k]}")
        cols = self._source(src)
        self._take(len(t))
        for col, a in zip(cols, (t, v, omega), strict=True):
            col.frombytes(a.tobytes())

    def track(self, src: str) -> tuple[np.ndarray, np.ndarray]:
        """(t (K,) [s], u (K, 2) [m/s, rad/s]) of one source, sorted by t (stable: of two
        commands at one time the later in the file holds)."""
        t, v, omega = (np.frombuffer(c, float) for c in self.by_source[src])
        order = np.argsort(t, kind="stable")
        return t[order], np.stack([v[order], omega[order]], axis=1)
