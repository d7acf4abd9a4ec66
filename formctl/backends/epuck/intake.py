"""What a tracker source does with each message it receives (`MessageIntake`, the common part of
`formctl.backends.epuck.trackers.UdpSource` and the line sources of
`formctl.backends.epuck.linesources`): check its signature, parse it within bounds, order it
per source, test each pose's sanity, and keep the latest pose per robot.

In the order a message meets them, each refusal counted in `PoseStats`:

1. ``oversized``: longer than `MAX_MESSAGE` bytes (dropped unread);
2. with a pose key (`formctl.backends.epuck.auth`): ``unsigned`` — not in the signed form;
   ``bad_mac`` — the MAC does not match (both found without parsing the payload);
3. ``malformed``: not a pose message (a signed one must carry ``src`` and ``seq``);
   ``unknown_id``: an entry whose id is no robot's, skipped before its numbers are read;
4. ``replayed``: signed, with a ``seq`` not greater than the last accepted from its ``src``;
5. the sanity rejections (`formctl.backends.epuck.sanity`: bad_time, outside_arena, too_fast)
   and ``out_of_order``: a pose whose ``t`` is older than the last accepted for that robot from
   the *same source*.

A *source* is the ``src`` of a signed message (only a key holder can claim one), else the
sender (a UDP address and port, the file, standard input). Ordering is kept per source, so a
datagram stamped in the future holds back only later poses of its own sender, never the
tracker's. At most `MAX_SOURCES` sources are remembered: the least recently heard is forgotten
first when messages are not signed; new signed ones beyond that are refused
(``rejected_sender``).

Cost per read is bounded: at most `READ_DATAGRAMS` messages and `READ_BYTES` bytes checked or
parsed (what is left waits for the next read; ``throttled`` counts reads that hit a bound),
so a flood takes a bounded part of a control tick, and poses that stop coming through make the
robots stop by the staleness rule.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from formctl.backends.epuck.auth import MAX_SRC, mac_ok, split_signed
from formctl.backends.epuck.messages import MAX_MESSAGE, SOURCES, MessageError, parse_pose
from formctl.backends.epuck.poses import PoseReading, PoseStats, PoseTable
from formctl.backends.epuck.sanity import PoseSanity
from formctl.errors import InputError

READ_DATAGRAMS = 1024
"""Messages taken in by one read at most."""
READ_BYTES = 64 * 1024
"""Bytes of messages MAC-checked or parsed by one read at most (4 of the largest messages,
a few ms of parsing; a tracker of 50 robots at 100 Hz sends 25 KB per 20 Hz tick)."""
MAX_SOURCES = 16
"""Sources whose ordering state is kept."""


class _Origin:
    """What is remembered of one source: the last ``seq`` accepted and, per robot, the ``t`` of
    the last pose accepted from it (N,) [s]."""

    def __init__(self, robots: int) -> None:
        self.seq = -1
        self.stamp = np.full(robots, -np.inf)


class MessageIntake:
    """Common part of the tracker sources: id mapping, message acceptance, the table.

    spec: the source's name in messages; ids: tracker id per robot (N,); stale_after [s];
    sanity: the limits a pose must respect (None: none); key: the pose key (None: messages are
    not authenticated, a signed one is read without checking its MAC).
    """

    needs_counters = False
    wall_clock = True
    """Whether ``t`` is Unix time, checked against the host's clock (not in a replayed file)."""

    def __init__(
        self,
        spec: str,
        ids: list[int],
        stale_after: float,
        sanity: PoseSanity | None = None,
        key: bytes | None = None,
    ) -> None:
        if len(set(ids)) != len(ids):
            raise InputError(f"{spec}: tracker ids must be distinct, got {ids}")
        self.spec = spec
        self.key = key
        self._index = {rid: i for i, rid in enumerate(ids)}
        self._table = PoseTable(len(ids), stale_after)
        self._seen = np.full(len(ids), -np.inf)  # when the last accepted pose came (jump check)
        self._origins: OrderedDict[str, _Origin] = OrderedDict()
        self.sanity = sanity
        self.stats = PoseStats()

    @property
    def authenticated(self) -> bool:
        """Whether only signed messages are accepted."""
        return self.key is not None

    def _origin(self, name: str, signed: bool) -> _Origin | None:
        origin = self._origins.get(name)
        if origin is not None:
            self._origins.move_to_end(name)
            return origin
        if len(self._origins) >= MAX_SOURCES:
            if signed:
                return None
            self._origins.popitem(last=False)
        origin = self._origins[name] = _Origin(len(self._index))
        return origin

    def _take(self, data: bytes, now: float, sender: str) -> int:
        """Take in one message from ``sender`` (its address, or the source's name) received at
        ``now``; returns the bytes it cost to check and parse (0: refused unread)."""
        st = self.stats
        st.received += 1
        if len(data) > MAX_MESSAGE:
            st.oversized += 1
            return 0
        if self.key is not None:
            signed = split_signed(data)
            if signed is None:
                st.unsigned += 1
                return 0
            if not mac_ok(self.key, *signed):
                st.bad_mac += 1
                return len(data)
        try:
            msg = parse_pose(data, self._index)
        except MessageError:
            st.malformed += 1
            return len(data)
        st.unknown_id += msg.unknown
        if self.key is not None:
            if msg.src is None or msg.seq is None or len(msg.src) > MAX_SRC:
                st.malformed += 1
                return len(data)
            origin = self._origin(msg.src, signed=True)
            if origin is None:
                st.rejected_sender += 1
                return len(data)
            if msg.seq <= origin.seq:
                st.replayed += 1
                return len(data)
            origin.seq = msg.seq
        else:
            origin = self._origin(sender, signed=False)
            assert origin is not None
        if msg.src == SOURCES[0]:
            st.from_camera += 1
        elif msg.src == SOURCES[1]:
            st.from_emulator += 1
        wall = self.sanity.clock() if self.sanity is not None and self.wall_clock else None
        for rid, t, x, y, theta in msg.records:
            i = self._index[rid]
            if self.sanity is not None and not self._sane(i, origin, t, x, y, now, wall):
                continue
            stamp = -np.inf if t is None else t
            if stamp < origin.stamp[i]:
                st.out_of_order += 1
                continue
            self._table.poses[i] = (x, y, theta)
            self._table.received[i] = self._seen[i] = now
            self._table.stamp[i] = origin.stamp[i] = stamp
            st.accepted += 1
        return len(data)

    def _sane(
        self,
        i: int,
        origin: _Origin,
        t: float | None,
        x: float,
        y: float,
        now: float,
        wall: float | None,
    ) -> bool:
        """Whether robot i's pose passes `PoseSanity` (each rejection counted)."""
        san = self.sanity
        assert san is not None
        if wall is not None and not san.stamp_ok(t, wall):
            self.stats.bad_time += 1
            return False
        if not san.inside(x, y):
            self.stats.outside_arena += 1
            return False
        if math.isfinite(self._seen[i]):
            elapsed = now - self._seen[i]
            if t is not None and math.isfinite(origin.stamp[i]):
                elapsed = max(elapsed, t - origin.stamp[i])
            px, py = self._table.poses[i, :2]
            if not san.reachable(i, math.hypot(x - px, y - py), elapsed):
                self.stats.too_fast += 1
                return False
        return True

    def forget(self, paused_at: float, now: float) -> None:
        """After a suspension from ``paused_at`` to ``now``: what arrived meanwhile is old —
        drop it, and count every robot's pose as lost until a fresh one comes."""
        before = self.stats.accepted
        for _ in range(64):  # a backlog larger than 64 reads' worth is still a flood
            if not self._drain(now):
                break
        self.stats.discarded += self.stats.accepted - before
        self.stats.accepted = before
        self._table.received[:] = -np.inf

    def start(self, now: float) -> None:
        """Ready from construction."""

    def read(self, now: float) -> PoseReading:
        self._drain(now)
        return self._table.reading(now)

    def _drain(self, now: float) -> bool:
        """Take in what has arrived by ``now``; True when a bound left some for later."""
        raise NotImplementedError

    def close(self) -> None:
        """Nothing to release."""
