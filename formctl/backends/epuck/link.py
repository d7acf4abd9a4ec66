"""The serial link to one e-puck: handshake, request/reply with bounded retries, safety stops.

An `EpuckLink` speaks either protocol of `formctl.backends.epuck.protocol` to one robot: the
e-puck2's binary frames (a 22-byte actuator frame or a ``F8 00`` sensor request, each answered by
the 103-byte sensor block: step counters, battery) or the e-puck1's ASCII lines (``D,l,r`` then
``Q``). Every exchange is retried a bounded number of times; a timeout (no reply within
``timeout`` seconds) and a corrupt reply (short, trailing bytes, implausible counters) are
counted apart in `LinkStats`, and a link that cannot be repaired raises `LinkError`.

Safety: the firmware has no command timeout, so `EpuckLink.stop` never raises and reopens a
failed port once to deliver zero speeds; a write cut short (Ctrl-C, a previous host that died
mid-frame) is completed with zeros before the next frame (`_resync`). Each link has its own lock:
the backend's threads and its watchdog may call it concurrently.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from formctl.backends.epuck import protocol as proto
from formctl.backends.epuck.ports import open_port, programmer_warning
from formctl.errors import RunError


class LinkError(RunError):
    """A robot's link failed: no valid reply within the retries, or the port went away."""


@dataclass
class LinkStats:
    """Counters of one link (cumulative) and its last reply."""

    requests: int = 0
    timeouts: int = 0
    corrupt: int = 0
    retries: int = 0
    latency: float = math.nan
    battery: int = -1


@dataclass(frozen=True)
class Counters:
    """Raw int16 step counters (left, right) [steps] read at host time ``t`` [s, monotonic]."""

    left: int
    right: int
    t: float


class EpuckLink:
    """The serial link to one robot.

    url: port or pyserial URL; model: "epuck2" | "epuck1"; timeout: reply wait [s];
    retries: extra attempts after a timeout or corrupt reply before `LinkError`.
    """

    def __init__(
        self,
        url: str,
        *,
        name: str = "robot 0",
        model: str = "epuck2",
        timeout: float = 0.1,
        retries: int = 2,
    ) -> None:
        self.url = url
        self.name = name
        self.model = model
        self.timeout = timeout
        self.retries = retries
        self.stats = LinkStats()
        self.version = ""
        self.lock = threading.RLock()
        self._ser: Any = None
        self._failed = False
        self._dirty = False  # a write may have been cut short: resynchronise before the next frame
        self._last: Counters | None = None
        self._last_sent = 0.0  # when the request of the last counters was sent [s, monotonic]

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def open(self) -> list[str]:
        """Open the port (115200 8N1, exclusive); returns warnings (programmer port)."""
        with self.lock:
            try:
                ser = open_port(self.url, self.timeout)
            except (OSError, ValueError) as exc:  # pyserial's SerialException is an OSError
                raise LinkError(f"{self.name} ({self.url}): cannot open: {exc}") from None
            self._ser = ser
            self._failed = False
            warning = programmer_warning(getattr(ser, "portstr", "") or self.url)
            return [warning] if warning else []

    def _fail(self, what: str) -> LinkError:
        self._failed = True
        return LinkError(f"{self.name} ({self.url}): {what}")

    def _write(self, data: bytes) -> None:
        self._dirty = True
        self._ser.write(data)
        self._dirty = False

    def _readline(self) -> bytes:
        """One reply line (ended by \\r or \\n, leading ones skipped); b"" on timeout."""
        out = bytearray()
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline and len(out) < 256:
            c = self._ser.read(1)
            if not c:
                break
            if c in b"\r\n":
                if out:
                    return bytes(out)
                continue
            out += c
        return bytes(out) if len(out) >= 256 else b""

    def _attempts(self, what: str, attempt: Callable[[], Any]) -> Any:
        """Run ``attempt`` (which raises TimeoutError or CorruptReplyError) with bounded retries."""
        timeouts = corrupt = 0
        last = ""
        for n in range(1 + self.retries):
            if n:
                self.stats.retries += 1
            self.stats.requests += 1
            try:
                return attempt()
            except TimeoutError:
                timeouts += 1
                self.stats.timeouts += 1
                last = f"no reply within {self.timeout:g} s"
            except proto.CorruptReplyError as exc:
                corrupt += 1
                self.stats.corrupt += 1
                last = f"corrupt reply ({exc})"
            except OSError as exc:  # pyserial's SerialException among them
                raise self._fail(f"link lost during {what}: {exc}") from None
        raise self._fail(
            f"{what} failed {1 + self.retries} times ({timeouts} timeouts, {corrupt} corrupt "
            f"replies); last: {last}"
        )

    def handshake(self) -> str:
        """Flush, ``\\r``, discard, ``V\\r``: returns the version line; `LinkError` on silence."""

        def attempt() -> str:
            ser = self._ser
            ser.reset_input_buffer()
            self._write(b"\r")
            time.sleep(0.02)
            ser.reset_input_buffer()
            self._write(proto.ASCII_VERSION)
            for _ in range(4):  # skip a "z,Command not found" answering the lone \r
                line = self._readline()
                if not line:
                    raise TimeoutError
                if line.startswith(b"v,"):
                    self._readline()  # "HW version: …" (absent on old firmware)
                    return line.decode("ascii", "replace")
            raise proto.CorruptReplyError(f"unexpected answer {line[:40]!r} to V")

        with self.lock:
            if self._ser is None:
                raise self._fail("port is not open")
            self._resync()  # before any ASCII byte can be read as a half frame's payload
            try:
                self.version = self._attempts("handshake", attempt)
            except LinkError as exc:
                raise LinkError(
                    f"{exc.problems[0]}; is the selector at 8 (e-puck2 over USB), is this the "
                    f"robot's port and not the programmer's?"
                ) from None
            return self.version

    def _plausible(self, left: int, right: int, now: float) -> None:
        """Reject counters that moved more than the wheels can between two readings. The robot
        read the last counters after that request was sent (``_last_sent``) and these before
        ``now``: the widest the two readings can be apart. (Bounding by the replies' arrival
        times instead rejected good counters whenever the host stalled on a reply: the last
        one late, this one on time.)"""
        if self._last is not None:
            bound = proto.FIRMWARE_SPEED_LIMIT * (now - self._last_sent) * 1.5 + 50
            if (
                max(
                    abs(proto.delta16(self._last.left, left)),
                    abs(proto.delta16(self._last.right, right)),
                )
                > bound
            ):
                raise proto.CorruptReplyError(
                    f"step counters jumped from {self._last.left},{self._last.right} "
                    f"to {left},{right}"
                )

    def _binary(self, request: bytes, reply_len: int) -> bytes:
        ser = self._ser
        ser.reset_input_buffer()
        t0 = time.perf_counter()
        self._write(request)
        data = ser.read(reply_len)
        if not data:
            raise TimeoutError
        if len(data) < reply_len:
            raise proto.CorruptReplyError(f"short reply, {len(data)} of {reply_len} bytes")
        if ser.in_waiting:
            raise proto.CorruptReplyError("bytes beyond the reply")
        self.stats.latency = time.perf_counter() - t0
        return bytes(data)

    def _sensor_exchange(self, request: bytes) -> Counters:
        def attempt() -> Counters:
            sent = time.monotonic()
            if self.model == "epuck2":
                reply = proto.decode_sensors(self._binary(request, proto.REPLY_LEN))
                left, right, battery = reply.left_steps, reply.right_steps, reply.battery
            else:
                ser = self._ser
                ser.reset_input_buffer()
                t0 = time.perf_counter()
                if request:
                    self._write(request)
                    line = self._readline()
                    if not line:
                        raise TimeoutError
                    if line.strip() != b"d" and line.strip() != b"s":
                        raise proto.CorruptReplyError(f"unexpected answer {line[:40]!r}")
                self._write(proto.ASCII_GET_STEPS)
                line = self._readline()
                if not line:
                    raise TimeoutError
                left, right = proto.parse_ascii_steps(line)
                battery = -1
                self.stats.latency = time.perf_counter() - t0
            now = time.monotonic()
            self._plausible(left, right, now)
            self.stats.battery = battery
            self._last = Counters(left, right, now)
            self._last_sent = sent
            return self._last

        return self._attempts("sensor exchange", attempt)

    def command(self, left: int, right: int) -> Counters:
        """Send wheel speeds [steps/s] and read the counters back (with bounded retries)."""
        with self.lock:
            if self._ser is None:
                raise self._fail("port is not open")
            self._resync()
            if self.model == "epuck2":
                return self._sensor_exchange(proto.encode_actuators(left, right))
            return self._sensor_exchange(proto.ascii_speed(left, right))

    def read_counters(self) -> Counters:
        """Read the step counters without touching the motors."""
        with self.lock:
            if self._ser is None:
                raise self._fail("port is not open")
            self._resync()
            return self._sensor_exchange(
                proto.encode_sensor_request() if self.model == "epuck2" else b""
            )

    def _resync(self) -> None:
        """After a cut write: complete any half frame with zeros and end an ASCII line."""
        if self._dirty:
            self._ser.write(b"\0" * proto.ACTUATOR_PAYLOAD_LEN + b"\r")
            time.sleep(0.02)
            self._ser.reset_input_buffer()
            self._dirty = False

    def stop(self) -> bool:
        """Best effort: zero speeds, reopening a failed port once. True when acknowledged.

        Never raises.
        """
        with self.lock:
            try:
                if self._ser is None or self._failed:
                    self._reopen()
                if self._ser is None:
                    return False
                self._resync()
                for _ in range(2):
                    try:
                        if self.model == "epuck2":
                            self._binary(proto.encode_actuators(0, 0), proto.REPLY_LEN)
                        else:
                            self._ser.reset_input_buffer()
                            self._write(proto.ASCII_STOP)
                            proto.parse_ascii_ack(self._readline(), "s")
                        return True
                    except (TimeoutError, proto.CorruptReplyError):
                        continue
                return False
            except Exception:  # noqa: BLE001 - stopping must not raise
                return False

    def _reopen(self) -> None:
        self._close_port()
        try:
            self.open()
        except LinkError:
            self._ser = None

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def close(self, stop: bool = True) -> None:
        """Stop the robot (best effort, unless ``stop`` is False) and close the port; safe to
        call again."""
        with self.lock:
            if stop and (self._ser is not None or self._failed):
                self.stop()
            self._close_port()
            self._failed = False
