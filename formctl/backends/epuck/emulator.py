"""N emulated e-puck2s served on loopback sockets or pseudo-terminals, and an emulated overhead
tracker: for tests and rehearsals of ``formctl drive`` without hardware.

Each robot (`formctl.backends.epuck.firmware`: the body, the parser, the firmware's answers) is
served on its own endpoint, a loopback TCP socket (``socket://127.0.0.1:PORT``, consecutive
ports) or a pseudo-terminal (its slave path, e.g. ``/dev/pts/7``). A socket robot whose
connection drops accepts a new one; a dropped pty is gone. Like the real firmware, a robot keeps
its last speed when its link drops.

Faults (`Fault`) act on the answers: ``silence``, ``short``, ``garbage``, ``delay`` and ``drop``
after a number of answered requests of a robot, ``tracker-off`` after ``after`` publications
counted from the first robot connection.

The optional tracker publishes the true poses (which see the disturbance, unlike odometry), with
Gaussian noise, as UDP JSON datagrams to a loopback address, like an overhead camera would.

Time is host monotonic seconds. Every thread stops when `Emulator.stop` is called (also through
the context manager) and is a daemon, so a forgotten emulator never keeps a process alive.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from formctl.backends.epuck import protocol as proto
from formctl.backends.epuck.auth import Signer
from formctl.backends.epuck.emulated_links import Conn, PtyConn, SockConn
from formctl.backends.epuck.firmware import (
    Disturbance,
    EmulatedRobot,
    Fault,
    FirmwareParser,
    parse_fault,
    respond,
)
from formctl.errors import InputError
from formctl.plant import RobotPlant

__all__ = ["Emulator", "EmulatedRobot", "Fault", "FirmwareParser", "TrackerConfig", "parse_fault"]


# ----------------------------------------------------------------------------------------------
# The emulator


@dataclass
class TrackerConfig:
    """Where and how the emulated overhead tracker publishes the true poses.

    host, port: UDP destination (loopback only); rate [Hz]; noise_xy [m], noise_psi [rad]: std of
    Gaussian noise; batch: one datagram for all robots instead of one per robot; ids: tracker id
    per robot (default the robot index); seed of the noise generator; delay [s]: each
    publication carries the poses of ``delay`` ago (a camera's latency, ``plant.pose_delay``);
    key: sign every datagram (`formctl.backends.epuck.auth`, ``"src": "emulator"``).
    """

    host: str = "127.0.0.1"
    port: int = 5005
    rate: float = 50.0
    noise_xy: float = 0.0005
    noise_psi: float = 0.003
    batch: bool = False
    ids: list[int] | None = None
    seed: int = 0
    delay: float = 0.0
    key: bytes | None = None


def _is_loopback(host: str) -> bool:
    try:
        return socket.gethostbyname(host).startswith("127.")
    except OSError:
        return False


@dataclass
class _Endpoint:
    url: str
    listener: socket.socket | None = None
    master: int | None = None
    slave: int | None = None
    dropped: bool = False
    threads: list[threading.Thread] = field(default_factory=list)


class Emulator:
    """N emulated e-puck2s on loopback sockets or pseudo-terminals.

    plants: one `formctl.plant.RobotPlant` per robot (None: the ideal plant, model (1)).

    robots: N; transport: "socket" (ports ``port``, ``port + 1``, …; 0: free ports chosen by the
    system) or "pty"; poses: (N, 3) initial true poses [m, m, rad]; wheel_radius, axle [m] and
    steps_per_rev: the emulated bodies' geometry; disturbance: m(t) → (N, 2); faults: injected
    faults; tracker: publish the true poses over UDP; seed: garbage bytes generator.
    """

    def __init__(
        self,
        robots: int = 1,
        *,
        transport: Literal["socket", "pty"] = "socket",
        port: int = 0,
        poses: ArrayLike | None = None,
        wheel_radius: float = 0.0205,
        axle: float = 0.053,
        steps_per_rev: int = 1000,
        disturbance: Disturbance | None = None,
        faults: Sequence[Fault] = (),
        tracker: TrackerConfig | None = None,
        seed: int = 0,
        plants: Sequence[RobotPlant] | None = None,
    ) -> None:
        if robots < 1:
            raise InputError(f"robots must be at least 1, got {robots}")
        if tracker is not None and not _is_loopback(tracker.host):
            raise InputError(f"the emulated tracker publishes to loopback only, not {tracker.host}")
        if tracker is not None and not 0 < tracker.rate <= 1000:
            raise InputError(f"tracker rate {tracker.rate:g} Hz: expected (0, 1000] Hz")
        self.n = robots
        self.transport = transport
        self.port = port
        self.start_time = time.monotonic()
        init = np.zeros((robots, 3)) if poses is None else np.array(poses, float).reshape(robots, 3)
        self.robots = [
            EmulatedRobot(
                i,
                init[i],
                wheel_radius,
                axle,
                steps_per_rev,
                self.start_time,
                disturbance,
                None if plants is None else plants[i],
            )
            for i in range(robots)
        ]
        self.faults = list(faults)
        self.tracker = tracker
        self.published = 0
        self._rng = np.random.default_rng(seed)
        self._stop = threading.Event()
        self._endpoints: list[_Endpoint] = []
        self._threads: list[threading.Thread] = []
        self.failure: str | None = None
        """Why a serving or publishing thread ended on an error (None: none did)."""

    # -- lifecycle ----------------------------------------------------------------------------

    @property
    def urls(self) -> list[str]:
        """The port (pyserial URL or pty path) of each robot, for ``formctl drive --port``."""
        return [e.url for e in self._endpoints]

    def start(self) -> Emulator:
        """Open the endpoints and start serving (and publishing)."""
        try:
            for i in range(self.n):
                self._endpoints.append(self._open_endpoint(i))
        except OSError as exc:
            self.stop()
            raise InputError(f"cannot open the emulator's endpoints: {exc}") from None
        for i in range(self.n):
            self._spawn(self._serve, i)
        if self.tracker is not None:
            self._spawn(self._publish)
        return self

    def _open_endpoint(self, i: int) -> _Endpoint:
        if self.transport == "pty":
            import pty  # POSIX only (`formctl.posix`): imported where a pty is opened
            import tty

            master, slave = pty.openpty()
            tty.setraw(slave)  # no echo, no line discipline: bytes as they are
            return _Endpoint(os.ttyname(slave), master=master, slave=slave)
        lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            lsock.bind(("127.0.0.1", self.port + i if self.port else 0))
        except OSError:
            lsock.close()
            raise
        lsock.listen(1)
        port = lsock.getsockname()[1]
        return _Endpoint(f"socket://127.0.0.1:{port}", listener=lsock)

    def _spawn(self, target: Callable[..., None], *args: Any) -> None:
        def guarded() -> None:
            try:
                target(*args)
            except Exception as exc:  # noqa: BLE001 - reported through `failure`, not lost
                self.failure = f"{target.__name__.strip('_')}: {type(exc).__name__}: {exc}"
                self._stop.set()

        t = threading.Thread(target=guarded, daemon=True, name="formctl-emulator")
        self._threads.append(t)
        t.start()

    def stop(self) -> None:
        """Stop serving: close the endpoints and join every thread. Idempotent."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5)
        self._threads.clear()
        for e in self._endpoints:
            if e.listener is not None:
                e.listener.close()
            for fd in (e.master, e.slave):
                if fd is not None:
                    os.close(fd)
            e.listener = None
            e.master = e.slave = None

    def __enter__(self) -> Emulator:
        return self if self._endpoints else self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self, seconds: float | None = None) -> None:
        """Block until `stop` (from another thread) or ``seconds`` have passed."""
        self._stop.wait(seconds)

    # -- serving ------------------------------------------------------------------------------

    def _serve(self, i: int) -> None:
        e = self._endpoints[i]
        while not self._stop.is_set():
            conn: Conn | None
            if e.master is not None:
                conn = PtyConn(e.master)
            elif e.listener is not None:
                if not select.select([e.listener], [], [], 0.05)[0]:
                    continue
                try:
                    sock, _ = e.listener.accept()
                except OSError:
                    return
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn = SockConn(sock)
            else:
                return
            self.robots[i].connections += 1
            try:
                self._session(i, conn)
            finally:
                if isinstance(conn, SockConn):
                    conn.close()
            if isinstance(conn, PtyConn) and conn.closed:  # the pty was dropped: it is gone
                e.master = None
                return

    def _session(self, i: int, conn: Conn) -> None:
        robot = self.robots[i]
        parser = FirmwareParser()
        late: deque[tuple[float, bytes]] = deque()  # delayed answers, in order: (due, bytes)
        while not self._stop.is_set():
            now = time.monotonic()
            while late and late[0][0] <= now:
                conn.send(late.popleft()[1])
            wait = 0.05 if not late else min(0.05, max(0.0, late[0][0] - now))
            data = conn.recv(wait)
            if data is None:
                return
            robot.raw += data
            del robot.raw[: max(0, len(robot.raw) - 65536)]
            for event in parser.feed(data):
                reply = respond(robot, event)
                if reply is None:
                    continue
                n = robot.requests
                robot.requests += 1
                if not self._answer(i, n, conn, reply, late):
                    return

    def _answer(
        self, i: int, n: int, conn: Conn, reply: bytes, late: deque[tuple[float, bytes]]
    ) -> bool:
        """Send ``reply`` to request ``n`` through the active faults; False when dropped.

        A delayed answer is queued in ``late``; the robot keeps obeying commands meanwhile, and
        answers leave in order (a later one waits for a delayed one before it)."""
        for f in self.faults:
            if f.kind == "tracker-off" or not f.active(i, n):
                continue
            if f.kind == "drop":
                self._endpoints[i].dropped = True
                conn.close()
                return False
            if f.kind == "silence":
                return True
            if f.kind == "short":
                reply = reply[: max(1, len(reply) // 2)]
            elif f.kind == "garbage":
                size = int(self._rng.integers(1, 2 * proto.REPLY_LEN))
                reply = self._rng.integers(0, 256, size).astype(np.uint8).tobytes()
            elif f.kind == "delay":
                late.append((time.monotonic() + f.seconds, reply))
                return True
        if late:
            late.append((late[-1][0], reply))
        else:
            conn.send(reply)
        return True

    # -- tracker ------------------------------------------------------------------------------

    def _publish(self) -> None:
        cfg = self.tracker
        assert cfg is not None
        ids = cfg.ids or list(range(self.n))
        rng = np.random.default_rng(cfg.seed)
        off = [f for f in self.faults if f.kind == "tracker-off"]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        signer = Signer(cfg.key, "emulator") if cfg.key is not None else None
        period = 1.0 / cfg.rate
        next_t = time.monotonic()
        since_connect = 0  # tracker-off faults count from the host's first connection
        past: deque[tuple[float, list[tuple[float, float, float]]]] = deque()
        try:
            while not self._stop.wait(max(0.0, next_t - time.monotonic())):
                next_t += period
                now = time.monotonic()
                past.append((now, [robot.pose(now) for robot in self.robots]))
                while len(past) > 1 and past[1][0] <= now - cfg.delay + 1e-9:
                    past.popleft()  # past[0]: the newest frame at least cfg.delay old
                entries = []
                for i, _robot in enumerate(self.robots):
                    if any(f.active(i, since_connect) for f in off):
                        continue
                    x, y, psi = past[0][1][i]
                    nx, ny, npsi = rng.normal(0.0, [cfg.noise_xy, cfg.noise_xy, cfg.noise_psi])
                    entries.append({"id": ids[i], "x": x + nx, "y": y + ny, "theta": psi + npsi})
                self.published += 1
                if any(r.connections for r in self.robots):
                    since_connect += 1
                stamp = time.time()
                messages = (
                    [{"t": stamp, "src": "emulator", "robots": entries}]
                    if cfg.batch and entries
                    else [{"t": stamp, "src": "emulator", **e} for e in entries]
                )
                for msg in messages:
                    data = signer.sign(msg) if signer else json.dumps(msg).encode()
                    with contextlib.suppress(OSError):
                        sock.sendto(data, (cfg.host, cfg.port))
        finally:
            sock.close()

    # -- reporting ----------------------------------------------------------------------------

    def status(self) -> list[dict[str, Any]]:
        """Per robot: endpoint, last received wheel speeds, counts, true pose."""
        out = []
        for robot in self.robots:
            e = self._endpoints[robot.index] if robot.index < len(self._endpoints) else None
            x, y, psi = robot.pose()
            out.append(
                {
                    "robot": robot.index,
                    "port": e.url if e else None,
                    "speeds": list(robot.speeds),
                    "frames": robot.frames,
                    "requests": robot.requests,
                    "connections": robot.connections,
                    "dropped": bool(e and e.dropped),
                    "pose": [x, y, psi],
                }
            )
        return out
