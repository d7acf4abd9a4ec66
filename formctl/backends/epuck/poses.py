"""Pose sources for real robots, behind one interface (`PoseSource`), and odometry.

* ``odom`` — dead reckoning from the wheels' step counters (epuck.md's equations); each robot
  starts at its scenario pose and keeps its own drifting frame (`OdometrySource`, here);
* ``udp://HOST:PORT``, ``file:PATH``, ``-`` — an external tracker's JSON messages
  (`formctl.backends.epuck.trackers`, which also parses a ``--poses`` value and opens the source
  it names: `parse_pose_spec`, `open_pose_source`).

A pose is *fresh* when it was received no longer than ``stale_after`` seconds ago (default 0.3 s);
the backend stops the robots when one is not. What a source takes in and throws away is counted
in `PoseStats`.

All times are host monotonic seconds (``time.monotonic()``) passed in by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formctl.backends.epuck.protocol import Unwrapper
from formctl.errors import InputError
from formctl.kinematics import step_length
from formctl.scenario import DriveConfig

Array = NDArray[np.float64]

STALE_AFTER: float = DriveConfig.model_fields["stale_after"].default
"""Default age [s] beyond which a pose is lost (the scenario's ``drive.stale_after``)."""


@dataclass
class PoseStats:
    """Counters of what a source took in and what it threw away (each rejection is explained in
    `formctl.backends.epuck.intake`, the sanity ones — bad_time, outside_arena, too_fast — in
    `formctl.backends.epuck.sanity`; throttled: reads that left messages for the next read;
    discarded: messages that arrived while the process was suspended; from_camera,
    from_emulator: parsed messages tagged ``"src": "camera"`` / ``"emulator"``, which tell what
    measured the poses, `formctl.backends.epuck.messages.SOURCES`)."""

    received: int = 0
    accepted: int = 0
    malformed: int = 0
    oversized: int = 0
    unknown_id: int = 0
    rejected_sender: int = 0
    unsigned: int = 0
    bad_mac: int = 0
    replayed: int = 0
    out_of_order: int = 0
    bad_time: int = 0
    outside_arena: int = 0
    too_fast: int = 0
    discarded: int = 0
    throttled: int = 0
    from_camera: int = 0
    from_emulator: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)

    def measured_by(self, kind: str) -> str:
        """What measured the poses of a source of transport ``kind`` (udp, file, stdin):
        ``camera`` or ``emulator`` when its messages said so (all that parsed), else ``kind``."""
        tagged = self.from_camera + self.from_emulator
        refused = self.malformed + self.oversized + self.rejected_sender + self.unsigned
        parsed = self.received - refused - self.bad_mac - self.replayed
        if tagged and tagged == parsed:
            return "camera" if self.from_camera >= self.from_emulator else "emulator"
        return kind


@dataclass
class PoseReading:
    """Poses of the N robots at one read.

    poses: (N, 3) [m, m, rad], the last known pose (NaN until a first one arrives);
    fresh: (N,) bool, age ≤ stale_after; age: (N,) seconds since reception (inf: never seen).
    """

    poses: Array
    fresh: NDArray[np.bool_]
    age: Array


class PoseSource(Protocol):
    """What the robot backend asks of a pose source."""

    spec: str
    needs_counters: bool
    stats: PoseStats

    def start(self, now: float) -> None: ...

    def read(self, now: float) -> PoseReading: ...

    def forget(self, paused_at: float, now: float) -> None:
        """The process was suspended from ``paused_at`` to ``now``: what came meanwhile is old."""

    def close(self) -> None: ...


class PoseTable:
    """Latest pose per robot with its reception time and tracker time."""

    def __init__(self, robots: int, stale_after: float) -> None:
        if not stale_after > 0:
            raise InputError(f"stale_after must be > 0 s, got {stale_after}")
        self.poses = np.full((robots, 3), np.nan)
        self.received = np.full(robots, -np.inf)
        self.stamp = np.full(robots, -np.inf)
        self.stale_after = stale_after

    def reading(self, now: float) -> PoseReading:
        age = now - self.received
        return PoseReading(self.poses.copy(), age <= self.stale_after, age)


# ----------------------------------------------------------------------------------------------
# Odometry


class OdometrySource:
    """Dead reckoning from unwrapped step counters, vectorised over the N robots.

    initial: (N, 3) start poses [m, m, rad]; wheel_radius, axle: (N,) [m]; steps_per_rev: (N,).
    Feed raw int16 counters with `feed`; the first feed is the origin.
    """

    spec = "odom"
    needs_counters = True

    def __init__(
        self,
        initial: ArrayLike,
        wheel_radius: ArrayLike,
        axle: ArrayLike,
        steps_per_rev: ArrayLike = 1000,
        stale_after: float = STALE_AFTER,
    ) -> None:
        init = np.array(initial, float).reshape(-1, 3)
        n = len(init)
        self._table = PoseTable(n, stale_after)
        self._table.poses[:] = init
        self._d = np.broadcast_to(step_length(wheel_radius, steps_per_rev), (n,)).astype(float)
        self._axle = np.broadcast_to(np.asarray(axle, float), (n,)).astype(float)
        self._left = [Unwrapper() for _ in range(n)]
        self._right = [Unwrapper() for _ in range(n)]
        self._counts = np.zeros((n, 2))
        self.stats = PoseStats()

    def start(self, now: float) -> None:
        """Nothing to open: poses are fresh once the first counters are fed."""

    def feed(self, left_raw: ArrayLike, right_raw: ArrayLike, now: float) -> None:
        """Integrate new raw int16 counter readings (N,) of all robots taken at ``now``."""
        lr = np.asarray(left_raw).reshape(-1)
        rr = np.asarray(right_raw).reshape(-1)
        counts = np.array(
            [
                [self._left[i].update(int(lr[i])), self._right[i].update(int(rr[i]))]
                for i in range(len(self._left))
            ],
            float,
        )
        ds_l, ds_r = ((counts - self._counts) * self._d[:, None]).T
        self._counts = counts
        p = self._table.poses
        dtheta = (ds_r - ds_l) / self._axle
        ds = (ds_r + ds_l) / 2.0
        mid = p[:, 2] + dtheta / 2.0
        p[:, 0] += ds * np.cos(mid)
        p[:, 1] += ds * np.sin(mid)
        p[:, 2] += dtheta
        self._table.received[:] = now
        self.stats.received += len(lr)
        self.stats.accepted += len(lr)

    def read(self, now: float) -> PoseReading:
        return self._table.reading(now)

    def forget(self, paused_at: float, now: float) -> None:
        """Counters are read live: nothing received meanwhile to drop."""

    def close(self) -> None:
        """Nothing to close."""
