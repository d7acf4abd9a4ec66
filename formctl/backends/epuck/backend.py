"""The real-robot backend: e-puck2 (binary) and e-puck1 (ASCII) robots over serial links.

This is the paper's ``/epuck`` driver. Each robot has its own port (a device path,
``/dev/serial/by-id/…``, ``hwgrep://0483:5740``, ``socket://127.0.0.1:7777`` …), opened with
``serial.serial_for_url`` at 115200 8N1, exclusive where the port type supports it.

Safety — **the firmware has no command timeout; a robot keeps its last speed** — so zero speeds
are sent when a port opens, when the run ends, on any exception (Ctrl-C and SIGTERM included,
once the CLI has turned them into an exception or a stop), when poses go stale, when commands
expire (no fresh control output within ``cmd_timeout``), and, best effort, when a link fails
(the port is reopened once to deliver them). `EpuckBackend.close` is idempotent and always ends
in zeros on every link that can still be reached.

Timing: the loop is deadline-driven. Tick k's poses are taken at ``t0 + k·dt`` (an absolute
deadline, not a sleep of dt); a tick whose work ends past its deadline is counted as missed and
the schedule skips ahead rather than bursting. `Observation.t` is the measured time of the pose
reading, so consumers can use the real tick interval.

The links, the pose readings and the run's figures are `formctl.backends.epuck.group`.

Ground truth (``drive.truth``, `formctl.backends.epuck.truth`): a second pose source read with
the control poses, returned as `Observation.true_poses` (NaN where stale) for the metrics only.

Per tick and robot the link exchanges are: the 22-byte actuator frame (answered by the 103-byte
sensor block: counters, battery, latency) when the command is sent, and, for odometry, a sensor
request ``F8 00`` at the deadline. Exchanges with different robots run in parallel threads.
"""

from __future__ import annotations

import atexit
import contextlib
import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formctl.backends.base import NotRunningError, Observation
from formctl.backends.epuck import protocol as proto
from formctl.backends.epuck.group import RobotGroup
from formctl.backends.epuck.guardian import GuardedLink, Guardian
from formctl.backends.epuck.link import EpuckLink, LinkError
from formctl.backends.epuck.linklog import LinkLog, robots_summary
from formctl.backends.epuck.poses import PoseSource
from formctl.backends.epuck.sanity import PoseSanity
from formctl.backends.epuck.truth import TruthStream
from formctl.backends.epuck.watchdog import CommandWatchdog
from formctl.backends.epuck.wheels import WheelCommander
from formctl.errors import InputError, RunError
from formctl.kinematics import step_length, wheels_to_unicycle
from formctl.scenario import DriveConfig, RobotConfig

Array = NDArray[np.float64]


class EpuckBackend(RobotGroup):
    """One group (B = 1) of N serial robots driven in real time; implements `Backend`.

    robots: N robot configurations (geometry, wheel limit, tracker id); ports: N port URLs;
    initial: (N, 3) start poses [m, m, rad] (the odometry origin); dt: control period [s];
    notice: called (from the caller's thread) with one line for each event worth telling;
    pose_key: authenticates UDP poses (`formctl.backends.epuck.auth`; None: not authenticated).
    `should_stop` is read while waiting for the first poses (true: KeyboardInterrupt).
    """

    batch = 1
    realtime = True

    def __init__(
        self,
        robots: Sequence[RobotConfig],
        ports: Sequence[str],
        initial: ArrayLike,
        dt: float,
        config: DriveConfig | None = None,
        notice: Callable[[str], None] | None = None,
        pose_key: bytes | None = None,
    ) -> None:
        cfg = config or DriveConfig()
        n = len(ports)
        if n == 0 or len(robots) != n:
            raise InputError(f"{len(robots)} robot configurations for {n} ports")
        if not dt > 0 or cfg.cmd_timeout <= dt:
            raise InputError(
                f"cmd_timeout ({cfg.cmd_timeout} s) must be longer than the control period ({dt} s)"
            )
        self.cfg = cfg
        self.robots = n
        self.dt = float(dt)
        self.ports = list(ports)
        self.initial = np.array(initial, float).reshape(n, 3)
        self._notice = notice or (lambda _line: None)
        self.pose_key = pose_key
        self.should_stop: Callable[[], bool] = lambda: False
        firmware = proto.FIRMWARE_SPEED_LIMIT if cfg.model == "epuck2" else proto.EPUCK1_SPEED_LIMIT
        for i, r in enumerate(robots):
            if r.wheel_limit > firmware:
                self._notice(
                    f"robot {i}: wheel_limit {r.wheel_limit:g} steps/s is above the firmware's "
                    f"{firmware}; using {firmware}"
                )
        self._geometry = {
            "wheel_radius": np.array([r.wheel_radius for r in robots]),
            "axle": np.array([r.axle for r in robots]),
            "steps_per_rev": np.array([r.steps_per_rev for r in robots]),
        }
        limits = np.minimum([r.wheel_limit for r in robots], firmware)
        # the fastest a robot can move [m/s]: both wheels at their limit
        top = limits * step_length(self._geometry["wheel_radius"], self._geometry["steps_per_rev"])
        self.sanity = PoseSanity.of(cfg, top)
        self.commander = WheelCommander(
            **self._geometry, limit=limits, accel_v=cfg.accel_v, accel_omega=cfg.accel_omega, dt=dt
        )
        self.ids = [i if r.tracker_id is None else r.tracker_id for i, r in enumerate(robots)]
        self.links = [
            EpuckLink(
                p, name=f"robot {i}", model=cfg.model, timeout=cfg.link_timeout, retries=cfg.retries
            )
            for i, p in enumerate(ports)
        ]
        self.source: PoseSource | None = None
        self.truth: TruthStream | None = None
        self.epoch0 = 0.0  # Unix time of t = 0 [s]
        self._pool: ThreadPoolExecutor | None = None
        self.watchdog = CommandWatchdog(cfg.cmd_timeout, self._brake)
        self.guardian: Guardian | None = None
        self._closed = False
        self._t0 = 0.0
        self._next_deadline = 0.0
        self._last_t = 0.0
        self._lost_since: float | None = None
        self.tick = 0
        self.missed = 0
        self.stale_stops = 0
        self.pauses = 0
        self.intervals: list[float] = []
        self.log = LinkLog()

    # -- Backend ------------------------------------------------------------------------------

    def reset(self) -> Observation:
        """Open and handshake every port, send zeros, start the pose source, wait for poses.

        Returns the poses at t = 0. Any failure stops every robot reached and raises RunError.
        """
        if self._closed:
            raise RunError("the robot backend is closed")
        try:
            return self._reset()
        except BaseException:
            self._stop_all()
            raise

    def _reset(self) -> Observation:
        if self._pool is None and self.robots > 1:
            self._pool = ThreadPoolExecutor(self.robots, thread_name_prefix="formctl-link")
        self.watchdog.disarm()

        def connect(_i: int, link: EpuckLink) -> None:
            if not link.is_open:
                for warning in link.open():
                    self._notice(warning)
                link._dirty = True  # a previous host may have died mid-frame
            link.handshake()
            link.command(0, 0)

        self._each(connect)
        if self.guardian is None and not self.cfg.dry_run:
            # before the first non-zero command: whatever ends this process, robots stop
            self.guardian = Guardian([GuardedLink(p, self.cfg.model) for p in self.ports]).start()
        for src in (self.source, self.truth):
            if src is not None:
                src.close()
        self.source = self._open(self.cfg.poses)
        self.source.start(time.monotonic())
        if self.cfg.truth is not None:
            self.truth = TruthStream(self.cfg.truth, self._open(self.cfg.truth))
            self.truth.start(time.monotonic())
        reading, now = self._pose_reading()
        give_up = now + self.cfg.first_pose_timeout
        while True:  # every robot's first pose, and its first truth
            lost = [(self.source.spec, ~reading.fresh)]
            if self.truth is not None:
                lost.append((self.truth.spec, ~self.truth.fresh))
            lost = [(spec, which) for spec, which in lost if which.any()]
            if not lost:
                break
            if self.should_stop():
                raise KeyboardInterrupt
            if now > give_up:
                spec, which = lost[0]
                missing = [self.ids[i] for i in np.flatnonzero(which)]
                raise RunError(
                    f"no pose from {spec} for tracker id(s) {missing} within "
                    f"{self.cfg.first_pose_timeout:g} s"
                )
            time.sleep(0.02)
            reading, now = self._pose_reading()
        self.commander.reset()
        self._t0 = self._last_t = now
        self.epoch0 = time.time() - (time.monotonic() - now)
        self._next_deadline = now + self.dt
        self.tick = 0
        self._lost_since = None
        self.watchdog.arm(now)
        atexit.register(self.close)  # a caller that forgets close() still stops the robots
        truth = None if self.truth is None else self.truth.poses()
        return Observation(0.0, reading.poses[None], reading.fresh[None], true_poses=truth)

    def step(self, u: NDArray[np.float64]) -> Observation:
        """Send u (1, N, 2) [m/s, rad/s] now, wait for the next deadline, return the poses.

        Robots are stopped (and the error re-raised) on any exception; the backend then needs
        a new `reset`.
        """
        if not self.watchdog.armed or self._closed:
            raise NotRunningError("the robot backend is not running (reset() first)")
        try:
            return self._step(np.asarray(u, float))
        except BaseException:
            self.watchdog.disarm()  # stopping now; the watchdog has nothing left to do
            self._stop_all()
            raise

    def _step(self, u: Array) -> Observation:
        u = u.reshape(self.robots, 2)
        if self.guardian is not None:
            self.guardian.check()  # no driving on without the stop that outlives us
        braked = self.watchdog.take_braked()
        if braked:
            self.commander.reset()
            self._notice(
                f"tick {self.tick}: no control output for over {self.cfg.cmd_timeout:g} s, "
                "robots were braked"
            )
        lost = self._lost_since is not None
        if lost:
            left = right = np.zeros(self.robots, np.int64)
            sat = np.zeros(self.robots, bool)
        else:
            left, right, sat = self.commander(u)
        self.watchdog.fed(time.monotonic())
        if self.cfg.dry_run:
            self._each(lambda _i, link: link.read_counters())
        else:
            self._each(lambda i, link: link.command(int(left[i]), int(right[i])))
        latency = [link.stats.latency for link in self.links]

        deadline = self._next_deadline
        now = time.monotonic()
        late = now - deadline
        if late > 0:
            self.missed += 1
            self._next_deadline = deadline + (math.floor(late / self.dt) + 1) * self.dt
        else:
            time.sleep(-late)
            self._next_deadline = deadline + self.dt
        reading, now = self._pose_reading()
        self.tick += 1
        self.intervals.append(now - self._last_t)
        self._last_t = now

        if not reading.fresh.all():
            which = [i for i in range(self.robots) if not reading.fresh[i]]
            if self._lost_since is None:
                self._lost_since = now
                self.stale_stops += 1
                self._stop_all()
                self._notice(
                    f"tick {self.tick}: pose of robot(s) {which} older than "
                    f"{self.cfg.stale_after:g} s, robots stopped"
                )
            elif now - self._lost_since > self.cfg.lost_abort:
                raise RunError(
                    f"poses of robot(s) {which} from {self.source.spec if self.source else '?'} "
                    f"lost for {now - self._lost_since:.1f} s (stale after "
                    f"{self.cfg.stale_after:g} s); robots stopped"
                )
        elif lost:
            self._lost_since = None
            self._notice(f"tick {self.tick}: poses back, driving again")
        self.log.record(
            self.tick, now - self._t0, self.links, left, right, sat, lost or braked, latency,
            late, self.missed,
        )  # fmt: skip
        # What the robots were actually asked to do (zero when stopped or dry), for (12).
        if self.cfg.dry_run:
            applied = np.zeros((self.robots, 2))
        else:
            applied = np.column_stack(wheels_to_unicycle(left, right, **self._geometry))
        truth = None if self.truth is None else self.truth.poses()
        return Observation(
            now - self._t0,
            reading.poses[None],
            reading.fresh[None],
            true_poses=truth,
            applied=applied[None],
        )

    def pause(self, suspend: Callable[[], None]) -> None:
        """Ctrl-Z: stop every robot (zeros sent and acknowledged), call ``suspend`` (returns when
        the process is continued), then go on only through the staleness rules.

        A robot that does not acknowledge its stop ends the run (`LinkError`) instead: a
        suspended process could not brake it. On resumption nothing sent before is replayed
        (the commander restarts from standstill), the schedule restarts from now, and tracker
        poses that arrived meanwhile are dropped: the robots wait, stopped, for fresh ones.
        """
        self.watchdog.disarm()
        acks = self._stop_all()
        if not all(acks):
            acks = self._stop_all()
        if not all(acks):
            which = [i for i, ack in enumerate(acks) if not ack]
            raise LinkError(f"robot(s) {which} did not acknowledge the stop; not suspending")
        self.pauses += 1
        self._notice("SIGTSTP: robots stopped; suspending (fg or kill -CONT resumes)")
        paused_at = time.monotonic()
        suspend()
        now = time.monotonic()
        for src in (self.source, self.truth):
            if src is not None:
                src.forget(paused_at, now)
        self.commander.reset()
        self._next_deadline = now + self.dt
        self.watchdog.arm(now)
        self._notice(f"resumed after {now - paused_at:.1f} s; driving once poses are fresh")

    def close(self) -> None:
        """Stop every robot (zeros, best effort) and release ports, threads and the pose source.

        The guardian is disarmed when every robot acknowledged its stop; otherwise it is let
        loose once the ports are free (it reopens each link and sends zeros). Idempotent.
        """
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self.close)
        self.watchdog.close()
        acks = self._stop_all()
        with contextlib.suppress(Exception):
            self._each(lambda _i, link: link.close(stop=False))
        for link in self.links:  # whatever the pool could not do
            link.close(stop=False)
        if self.guardian is not None:
            if all(acks):
                self.guardian.disarm()
            else:
                self.guardian.release()
        for src in (self.source, self.truth):
            if src is not None:
                src.close()
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    # -- reporting ----------------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """Figures of the run for summary.json (`formctl.backends.epuck.linklog.robots_summary`)."""
        return robots_summary(self)
