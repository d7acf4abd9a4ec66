"""External pose sources (trackers: an overhead camera …) and the ``--poses`` value naming a source.

* ``udp://HOST:PORT`` — one JSON object per datagram from a tracker (an overhead camera),
  ``{"t": 1718000000.123, "id": 3, "x": 0.412, "y": -0.075, "theta": 1.571}`` or the batch form
  ``{"t": …, "robots": [{"id": …, "x": …, "y": …, "theta": …}, …]}``; metres and radians in
  the world frame. ``udp://:PORT`` (no host) listens on loopback; any other interface must be
  named (``udp://0.0.0.0:5005``). Senders can be limited to an allow-list of addresses; with
  a pose key only datagrams signed with it count (`formctl.backends.epuck.auth`);
* ``file:PATH`` — the same JSON objects, one per line, replayed at the pace of their ``t``
  (`formctl.backends.epuck.linesources`);
* ``-`` — the same JSON lines read live from standard input;
* ``odom`` — odometry (`formctl.backends.epuck.poses.OdometrySource`), which
  `open_pose_source` builds too.

A pose is *fresh* when it was received no longer than ``stale_after`` seconds ago (default 0.3 s);
the backend stops the robots when one is not. Malformed, oversized, unsigned, unknown-id,
out-of-order and disallowed messages are counted in `PoseStats` and ignored
(`formctl.backends.epuck.intake`): nothing a sender can put in a datagram raises.

External sources are polled without threads: each `PoseSource.read` drains what has arrived
(within the bounds of `formctl.backends.epuck.intake`), and
the reception time of a message is the time of the read that took it in, so a pose is declared
lost at most one control tick after ``stale_after``.

Tracker ids map to robots through each robot's ``tracker_id`` (default: the robot's index).
All times are host monotonic seconds (``time.monotonic()``) passed in by the caller.
"""

from __future__ import annotations

__all__ = [
    "MAX_MESSAGE",
    "FileSource",
    "StreamSource",
    "UdpSource",
    "open_pose_source",
    "parse_message",
    "parse_pose_spec",
]

import socket
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from numpy.typing import ArrayLike

from formctl.backends.epuck.intake import READ_BYTES, READ_DATAGRAMS, MessageIntake
from formctl.backends.epuck.linesources import FileSource, StreamSource
from formctl.backends.epuck.messages import MAX_MESSAGE, parse_message
from formctl.backends.epuck.poses import STALE_AFTER, OdometrySource, PoseSource
from formctl.backends.epuck.sanity import PoseSanity
from formctl.errors import InputError, RunError


class UdpSource(MessageIntake):
    """Poses from UDP datagrams, drained (non-blocking) at each read.

    host: address to bind ("" or None → 127.0.0.1); port: UDP port (0 → any free one, see
    `address`); allow: sender IP addresses accepted (None: any sender); key: the pose key
    (`formctl.backends.epuck.auth`; None: datagrams are not authenticated).
    """

    def __init__(
        self,
        host: str | None,
        port: int,
        ids: list[int],
        stale_after: float = STALE_AFTER,
        allow: list[str] | None = None,
        sanity: PoseSanity | None = None,
        key: bytes | None = None,
    ) -> None:
        bind_host = host or "127.0.0.1"
        super().__init__(f"udp://{bind_host}:{port}", ids, stale_after, sanity, key)
        self._allow = None if allow is None else set(allow)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((bind_host, port))
        except OSError as exc:
            self._sock.close()
            raise RunError(f"{self.spec}: cannot listen: {exc}") from None
        self._sock.setblocking(False)
        self.address: tuple[str, int] = self._sock.getsockname()[:2]

    def _drain(self, now: float) -> bool:
        spent = 0
        for _ in range(READ_DATAGRAMS):
            if spent >= READ_BYTES:
                break
            try:
                data, sender = self._sock.recvfrom(MAX_MESSAGE + 1)
            except (BlockingIOError, InterruptedError):
                return False
            except OSError:  # e.g. an ICMP error queued on the socket: not ours to crash on
                continue
            if self._allow is not None and sender[0] not in self._allow:
                self.stats.received += 1
                self.stats.rejected_sender += 1
                continue
            spent += self._take(data, now, f"{sender[0]}:{sender[1]}")
        self.stats.throttled += 1
        return True

    def close(self) -> None:
        self._sock.close()


# ----------------------------------------------------------------------------------------------


@dataclass
class PoseSpec:
    """A parsed ``--poses`` value: kind in {"odom", "udp", "file", "stdin"}."""

    kind: str
    host: str | None = None
    port: int = 0
    path: str | None = None
    allow: list[str] | None = field(default=None)


def parse_pose_spec(spec: str) -> PoseSpec:
    """``odom`` | ``udp://[HOST]:PORT`` | ``file:PATH`` | ``-``; `InputError` otherwise."""
    if spec == "odom":
        return PoseSpec("odom")
    if spec == "-":
        return PoseSpec("stdin")
    if spec.startswith("file:"):
        if not spec[5:]:
            raise InputError("--poses file: needs a path, e.g. file:poses.jsonl")
        return PoseSpec("file", path=spec[5:])
    if spec.startswith("udp://"):
        parts = urlsplit(spec)
        try:
            port = parts.port
        except ValueError:
            port = None
        if port is None or parts.path not in ("", "/"):
            raise InputError(f"--poses {spec}: expected udp://HOST:PORT, e.g. udp://127.0.0.1:5005")
        allow = None
        if parts.query:
            key, _, value = parts.query.partition("=")
            if key != "allow" or not value:
                raise InputError(f"--poses {spec}: the only option is ?allow=ADDR[,ADDR…]")
            allow = value.split(",")
        return PoseSpec("udp", host=parts.hostname or None, port=port, allow=allow)
    raise InputError(
        f"--poses {spec!r}: expected odom, udp://HOST:PORT, file:PATH or - (standard input)"
    )


def open_pose_source(
    spec: str,
    *,
    initial: ArrayLike,
    wheel_radius: ArrayLike,
    axle: ArrayLike,
    steps_per_rev: ArrayLike,
    ids: list[int],
    stale_after: float = STALE_AFTER,
    allow: list[str] | None = None,
    sanity: PoseSanity | None = None,
    key: bytes | None = None,
) -> PoseSource:
    """Build the source named by ``spec`` for N robots (geometry and ids given per robot).

    ``allow`` adds to an allow-list given in the spec (``udp://:5005?allow=10.0.0.7``); ``key``
    authenticates UDP datagrams (`formctl.backends.epuck.auth`).
    """
    p = parse_pose_spec(spec)
    if p.kind == "odom":
        return OdometrySource(initial, wheel_radius, axle, steps_per_rev, stale_after)
    if p.kind == "udp":
        senders = None if p.allow is None and allow is None else (p.allow or []) + (allow or [])
        return UdpSource(p.host, p.port, ids, stale_after, senders, sanity, key)
    if p.kind == "file":
        assert p.path is not None
        return FileSource(p.path, ids, stale_after, sanity)
    return StreamSource(0, ids, stale_after, sanity=sanity)
