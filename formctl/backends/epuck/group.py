"""What the robot backend holds of its N robots besides the real-time loop
(`formctl.backends.epuck.backend.EpuckBackend`): the exchanges with every link at once, the
stops, the pose readings (odometry counters or a pose stream, and the ground truth), and the
figures of a run."""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.backends.epuck.link import EpuckLink, LinkError
from formctl.backends.epuck.linklog import LinkLog
from formctl.backends.epuck.poses import OdometrySource, PoseReading, PoseSource
from formctl.backends.epuck.sanity import PoseSanity
from formctl.backends.epuck.trackers import open_pose_source
from formctl.backends.epuck.truth import TruthStream, measured_on
from formctl.backends.epuck.watchdog import CommandWatchdog
from formctl.backends.epuck.wheels import WheelCommander
from formctl.errors import RunError
from formctl.scenario import DriveConfig


class RobotGroup:
    """The N robots' links, pose sources and figures; `EpuckBackend` sets these attributes
    (documented there) and drives the loop."""

    cfg: DriveConfig
    initial: NDArray[np.float64]
    pose_key: bytes | None
    ids: list[int]
    links: list[EpuckLink]
    source: PoseSource | None
    truth: TruthStream | None
    sanity: PoseSanity
    commander: WheelCommander
    watchdog: CommandWatchdog
    log: LinkLog
    _geometry: dict[str, NDArray[Any]]
    _pool: ThreadPoolExecutor | None
    _lost_since: float | None
    _t0: float

    # -- helpers ------------------------------------------------------------------------------

    def _each(self, fn: Callable[[int, EpuckLink], Any]) -> list[Any]:
        """fn(i, link) for every link, in parallel when N > 1; all link errors in one RunError."""
        if self._pool is None:
            return [fn(i, link) for i, link in enumerate(self.links)]
        futures = [self._pool.submit(fn, i, link) for i, link in enumerate(self.links)]
        results, problems = [], []
        for f in futures:
            try:
                results.append(f.result())
            except RunError as exc:
                problems += exc.problems
        if problems:
            raise LinkError(*problems)
        return results

    def _stop_all(self) -> list[bool]:
        """Zero speeds to every robot, best effort, in parallel; never raises."""
        try:
            acks = self._each(lambda _i, link: link.stop())
        except Exception:  # noqa: BLE001 - e.g. the pool is already shut down
            acks = [link.stop() for link in self.links]
        self.commander.reset()
        return acks

    def _pose_reading(self) -> tuple[PoseReading, float]:
        """Poses now: reads the counters for odometry. Returns (reading, host time [s])."""
        assert self.source is not None
        if isinstance(self.source, OdometrySource):
            counters = self._each(lambda _i, link: link.read_counters())
            now = max(c.t for c in counters)
            self.source.feed([c.left for c in counters], [c.right for c in counters], now)
        else:
            now = time.monotonic()
        if self.truth is not None:
            self.truth.read(now, tick=self.watchdog.armed)
        return self.source.read(now), now

    def _open(self, spec: str) -> PoseSource:
        return open_pose_source(
            spec,
            initial=self.initial,
            ids=self.ids,
            stale_after=self.cfg.stale_after,
            allow=self.cfg.allow,
            sanity=self.sanity,
            key=self.pose_key,
            **self._geometry,
        )

    def _brake(self) -> None:
        """The watchdog's brake (its own thread): zeros on every link, one after the other."""
        for link in self.links:
            link.stop()

    @property
    def expired(self) -> int:
        """Times the watchdog braked: no control output for cmd_timeout."""
        return self.watchdog.expired

    # -- reporting ----------------------------------------------------------------------------

    @property
    def pose_loss(self) -> str | None:
        """Why the robots are stopped for lost poses at the moment (None: poses are fresh)."""
        if self._lost_since is None:
            return None
        return (
            f"poses from {self.source.spec if self.source else '?'} lost at "
            f"t = {self._lost_since - self._t0:.2f} s (stale after {self.cfg.stale_after:g} s); "
            "robots stopped"
        )

    @property
    def measured_on(self) -> str:
        """What the metrics are measured on (`formctl.backends.epuck.truth.measured_on`)."""
        if self.truth is not None:
            return measured_on(self.truth.spec, self.truth.source)
        return measured_on(self.cfg.poses, self.source)

    def link_table(self) -> dict[str, list[Any]]:
        """Per tick and robot: commanded wheels, link latency, counts, battery (link.csv)."""
        return self.log.table()
