"""Poses as a recording's readers collect them: per source, in compact arrays, within bounds.

A *source* is what `--map` names: a topic, a TF child frame or a table's ``robot`` value. Each
pose is (t [s], x [m], y [m], ψ [rad]); t must be finite (a NaN or infinite time is an
`InputError`: the recording's clock is broken, not the pose), while a non-finite or far-off x, y
or ψ is kept as NaN: the pose of an occluded marker, which `formctl.experiments.evaluate` counts
as missing.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from typing import Any

import numpy as np

from formctl.errors import InputError
from formctl.experiments.recording.commands import Commands, command_type, source_columns
from formctl.experiments.recording.limits import (
    MAX_COORD,
    MAX_POSES,
    MAX_TIME_S,
)

#: Message types read as poses (by the end of their name).
POSE_TYPES = ("PoseStamped", "Odometry", "TFMessage", "PoseInFrame")
#: One pose of one source: (source, t [s], x [m], y [m], ψ [rad]).
Pose = tuple[str, float, float, float, float]


class Samples:
    """The poses of every source of one recording: (t, x, y, ψ) arrays of float64 per source,
    at most `MAX_POSES` in all and `MAX_SOURCES` sources; with ``commands``, the recording's
    commands too (`formctl.experiments.recording.commands`)."""

    def __init__(self, where: str, commands: bool = False):
        self.where = where
        #: the variant of a formctl table that was read (its rows of other variants left out)
        self.variant: str | None = None
        self.by_source: dict[str, tuple[array[float], ...]] = {}
        self.count = 0
        self.commands = Commands(where) if commands else None

    def wanted(self, msgtype: str) -> bool:
        """Whether messages of ``msgtype`` are read: poses, and commands where they are
        collected."""
        return pose_type(msgtype) or (self.commands is not None and command_type(msgtype))

    def take(self, topic: str, msgtype: str, msg: Any, log_ns: int) -> None:
        """The poses, or the command, of one decoded message of a `wanted` type."""
        if command_type(msgtype):
            if self.commands is not None:
                twist = getattr(msg, "twist", msg)  # a TwistStamped holds its Twist
                header = getattr(msg, "header", None)
                t = _stamp(getattr(header, "stamp", None), log_ns)
                v, omega = float(twist.linear.x), float(twist.angular.z)
                self.commands.add(topic, t, v, omega, topic)
            return
        for src, t, x, y, psi in poses_of(topic, msg, log_ns):
            self.add(src, t, x, y, psi, topic)

    def _source(self, src: str) -> tuple[array[float], ...]:
        return source_columns(self.by_source, src, 4, self.where, "pose")

    def add(self, src: str, t: float, x: float, y: float, psi: float, at: str = "") -> None:
        """One pose; ``at`` locates it for an error (``line 12``, a topic)."""
        if not math.isfinite(t) or abs(t) > MAX_TIME_S:
            where = f"{self.where}: {at}: " if at else f"{self.where}: "
            raise InputError(f"{where}time {t!r} is not a finite time within ±{MAX_TIME_S:g} s")
        cols = self._source(src)
        self.count += 1
        if self.count > MAX_POSES:
            raise InputError(f"{self.where}: more than {MAX_POSES:,} poses (the reader's limit)")
        ok = abs(x) <= MAX_COORD and abs(y) <= MAX_COORD and math.isfinite(psi)
        cols[0].append(t)
        cols[1].append(x if ok else math.nan)
        cols[2].append(y if ok else math.nan)
        cols[3].append(psi if ok else math.nan)

    def extend(self, src: str, t: np.ndarray, x: np.ndarray, y: np.ndarray, psi: np.ndarray,
               lines: np.ndarray | None = None) -> None:  # fmt: skip
        """Many poses of one source: (K,) arrays; ``lines`` (K,) locate a bad time."""
        t = np.asarray(t, float)
        bad = ~(np.abs(t) <= MAX_TIME_S)
        if bad.any():
            k = int(np.argmax(bad))
            self.add(
                src, float(t[k]), 0.0, 0.0, 0.0, f"line {lines[k]}" if lines is not None else ""
            )
        cols = self._source(src)
        self.count += len(t)
        if self.count > MAX_POSES:
            raise InputError(f"{self.where}: more than {MAX_POSES:,} poses (the reader's limit)")
        x, y, psi = (np.asarray(a, float) for a in (x, y, psi))
        ok = (np.abs(x) <= MAX_COORD) & (np.abs(y) <= MAX_COORD) & np.isfinite(psi)
        cols[0].frombytes(t.tobytes())
        for col, a in zip(cols[1:], (x, y, psi), strict=True):
            col.frombytes(np.where(ok, a, np.nan).tobytes())

    def track(self, src: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t, x, y, ψ) of one source, each (K,), sorted by t (stable)."""
        t, x, y, psi = (np.frombuffer(c, float) for c in self.by_source[src])
        order = np.argsort(t, kind="stable")  # t and the poses of one time in file order
        return t[order], x[order], y[order], psi[order]


def yaw(q: Any) -> float:
    """The heading [rad] of a quaternion (x, y, z, w attributes)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Attr:
    """Attribute access to a decoded JSON object (nested dicts)."""

    def __init__(self, d: dict[str, Any]):
        if not isinstance(d, dict):
            raise InputError(f"expected a JSON object, got {type(d).__name__}")
        self.__dict__.update({k: Attr(v) if isinstance(v, dict) else v for k, v in d.items()})


#: The names a stamp's seconds and its nanoseconds go by, first found first: ROS 2 (sec,
#: nanosec), ROS 1 and Foxglove JSON (sec, nsec), protobuf's Timestamp (seconds, nanos).
_SECONDS = ("sec", "seconds")
_NANOSECONDS = ("nanosec", "nsec", "nanos")


def _name_of(obj: Any, names: tuple[str, ...]) -> str | None:
    """The first of ``names`` that ``obj`` has, or None."""
    return next((n for n in names if hasattr(obj, n)), None)


def _stamp_time(stamp: Any, sec: str | None, nsec: str | None, log_ns: int) -> float:
    """The time [s] of ``stamp`` from its fields ``sec`` and ``nsec`` (None: 0), or the log
    time [ns] where it is not positive."""
    t = (float(getattr(stamp, sec)) if sec else 0.0) + (
        float(getattr(stamp, nsec)) if nsec else 0.0
    ) * 1e-9
    return t if t > 0 else log_ns * 1e-9


def _stamp(header_stamp: Any, log_ns: int) -> float:
    """The time [s] of a message's stamp (None: its log time [ns])."""
    if header_stamp is None:
        return log_ns * 1e-9
    sec, nsec = _name_of(header_stamp, _SECONDS), _name_of(header_stamp, _NANOSECONDS)
    return _stamp_time(header_stamp, sec, nsec, log_ns)


def poses_of(topic: str, msg: Any, log_ns: int) -> list[Pose]:
    """(source, t, x, y, ψ) of each pose in one message (a TF message has several).

    A message's time is its header stamp, or the log time [ns] when the stamp is zero. A
    decoded message of a class (ROS 2, ROS 1, protobuf: every message of a class has the same
    fields) is read by a reader made for its class at its first message (`_reader_of`); a JSON
    message, whose fields are its own, and a TF message are read field by field here."""
    kind = type(msg)
    if kind is not Attr:
        if kind not in _READERS:
            if len(_READERS) >= _READERS_KEPT:  # a process that reads many files of many types
                _READERS.clear()
            _READERS[kind] = _reader_of(msg)
        read = _READERS[kind]
        if read is not None:
            return read(topic, msg, log_ns)
    return poses_by_field(topic, msg, log_ns)


def poses_by_field(topic: str, msg: Any, log_ns: int) -> list[Pose]:
    """`poses_of` read field by field, whatever the message's class."""
    if hasattr(msg, "transforms"):  # tf2_msgs/TFMessage
        out = []
        for tr in msg.transforms:
            p = tr.transform.translation
            t = _stamp(getattr(tr.header, "stamp", None), log_ns)
            out.append(
                (str(tr.child_frame_id), t, float(p.x), float(p.y), yaw(tr.transform.rotation))
            )
        return out
    pose = msg.pose
    if hasattr(pose, "pose"):  # nav_msgs/Odometry: pose is a PoseWithCovariance
        pose = pose.pose
    header = getattr(msg, "header", None)
    st = getattr(header, "stamp", None) if header is not None else getattr(msg, "timestamp", None)
    p = pose.position
    return [(topic, _stamp(st, log_ns), float(p.x), float(p.y), yaw(pose.orientation))]


#: message class -> its pose reader (`_reader_of`; None: read field by field), made at the
#: class's first message; at most `_READERS_KEPT` of them (a decoder makes a class per schema)
_READERS: dict[type, Callable[[str, Any, int], list[Pose]] | None] = {}
_READERS_KEPT = 256


#: stamp class -> the names of its second and nanosecond fields (`_typed_stamp`)
_STAMPS: dict[type, tuple[str | None, str | None]] = {}


def _typed_stamp(stamp: Any, log_ns: int) -> float:
    """`_stamp` of a decoded stamp, its fields' names looked up once per class."""
    if stamp is None:
        return log_ns * 1e-9
    names = _STAMPS.get(type(stamp))
    if names is None:
        if len(_STAMPS) >= _READERS_KEPT:
            _STAMPS.clear()
        names = _STAMPS[type(stamp)] = (_name_of(stamp, _SECONDS), _name_of(stamp, _NANOSECONDS))
    return _stamp_time(stamp, *names, log_ns)


def _reader_of(msg: Any) -> Callable[[str, Any, int], list[Pose]] | None:
    """`poses_of` for the class of ``msg``, with the choices it makes by the fields a message
    has (an Odometry's pose inside a PoseWithCovariance, a header's stamp or a Foxglove
    timestamp, the stamp's field names) made once, not at every message: the same numbers."""
    if hasattr(msg, "transforms"):  # several poses, each with its own stamp
        return None
    odometry = hasattr(msg.pose, "pose")
    stamped = getattr(msg, "header", None) is not None

    def read(topic: str, msg: Any, log_ns: int) -> list[Pose]:
        pose = msg.pose.pose if odometry else msg.pose
        st = getattr(msg.header, "stamp", None) if stamped else getattr(msg, "timestamp", None)
        p = pose.position
        return [(topic, _typed_stamp(st, log_ns), float(p.x), float(p.y), yaw(pose.orientation))]

    return read


def ros2_types() -> Any:
    """The ROS 2 (Humble) message types of `rosbags`, which decode the CDR messages."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def pose_type(msgtype: str) -> bool:
    """Whether messages of ``msgtype`` are read as poses."""
    return any(msgtype.endswith(k) for k in POSE_TYPES)
