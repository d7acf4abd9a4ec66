"""The guardian: a separate process that stops the robots when the driving process disappears.

The e-puck firmware has no command timeout: a robot keeps its last wheel speeds until told
otherwise. The host-side watchdog (a thread of the driving process) cannot help when that
process is gone — ``kill -9``, a segmentation fault, the out-of-memory killer — or suspended
with its threads (SIGSTOP). So `formctl drive` starts one small guardian process per run
*before the first motor command*:

* The guardian runs in its own session (no controlling terminal: Ctrl-C, Ctrl-Z and a closed
  terminal reach the driving process, not it), ignores SIGTERM, SIGINT and SIGHUP (sent to
  every process of a service or job at once, they are the driver's to act on), and holds
  nothing but the list of links ``(url, model)`` and the read end of a pipe whose write end
  only the driving process holds.
* When that pipe reaches end-of-file without a ``disarm`` line — the driving process has
  exited by any path at all, the kernel closing its descriptors — the guardian opens each link
  itself (the serial port or socket is free again by then), completes any half-written frame
  with zeros and sends zero wheel speeds, twice, then exits.
* A clean end (`Guardian.disarm`, after the driving process has stopped the robots itself)
  tells it to exit without touching the links, so a following run's ports are not disturbed.
* The driving process watches the guardian in turn: `Guardian.check`, called every control
  tick, raises `RunError` once the guardian has ended (killed, crashed), and the drive stops
  the robots and ends (exit 3) rather than go on without it.

Being in its own session also keeps the guardian out of a process-group kill of the driver
(``kill -9 -PGID``); a kill of the whole control group (``systemctl stop``, ``docker stop``,
``scancel``) reaches it too, which docs/how-to/real-robots.md explains how to avoid.

What no process can catch: a power cut of the host, a pulled cable or a dead radio link (the
robot keeps driving), and SIGSTOP of the driving process (the guardian cannot tell a stopped
process from a slow one without heartbeats, and a port the stopped process holds exclusively
cannot be opened). These are documented in docs/how-to/real-robots.md.

Run as ``python -m formctl.backends.epuck.guardian``; it reads one JSON line
``{"links": [{"url": …, "model": "epuck2" | "epuck1"}, …], "log": path | null}`` from its
standard input, answers ``armed`` on its standard output and then waits.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from formctl import posix
from formctl.backends.epuck import protocol as proto
from formctl.errors import RunError

ARMED = b"armed\n"
DISARM = b"disarm\n"
#: How long the guardian keeps trying to reach one link after the driver is gone [s].
REACH_FOR = 3.0
#: How long `Guardian.start` waits for the guardian to report itself armed [s].
ARM_TIMEOUT = 10.0


@dataclass(frozen=True)
class GuardedLink:
    """One robot link the guardian stops: a pyserial URL or device path, and the protocol."""

    url: str
    model: str = "epuck2"


def stop_bytes(model: str) -> bytes:
    """What stops a robot whose link may hold half a frame: zeros that complete any cut actuator
    payload (and end an ASCII line), then the zero-speed command of ``model``."""
    resync = b"\0" * proto.ACTUATOR_PAYLOAD_LEN + b"\r"
    if model == "epuck1":
        return resync + proto.ASCII_STOP
    return resync + proto.encode_actuators(0, 0)


class Guardian:
    """Handle of a running guardian process, held by the driving process."""

    def __init__(self, links: Sequence[GuardedLink], log: Path | None = None) -> None:
        self.links = list(links)
        self.log = log
        self._proc: subprocess.Popen[bytes] | None = None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def start(self) -> Guardian:
        """Start the guardian and wait until it is armed. Raises RunError if it cannot be."""
        if self._proc is not None:
            return self
        config = {
            "links": [{"url": g.url, "model": g.model} for g in self.links],
            "log": str(self.log) if self.log else None,
        }
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "formctl.backends.epuck.guardian"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # terminal signals reach the driver, not the guardian
                close_fds=True,
                env={**os.environ, "PYTHONPATH": _pythonpath()},
            )
        except OSError as exc:
            raise RunError(f"cannot start the guardian process: {exc.strerror}") from None
        assert proc.stdin is not None and proc.stdout is not None
        try:
            proc.stdin.write(json.dumps(config).encode() + b"\n")
            proc.stdin.flush()
            ready, _, _ = select.select([proc.stdout], [], [], ARM_TIMEOUT)
            answer = proc.stdout.readline() if ready else b""
        except OSError:
            answer = b""
        if answer != ARMED:
            proc.kill()
            proc.wait()
            raise RunError("the guardian process did not arm: robots would not be stopped")
        proc.stdout.close()
        self._proc = proc
        return self

    def check(self) -> None:
        """`RunError` when the guardian process has ended: a drive must not go on without the
        stop that outlives it (the caller stops the robots itself)."""
        proc = self._proc
        if proc is None or proc.poll() is None:
            return
        code = proc.returncode
        how = f"killed by {_signal_name(-code)}" if code < 0 else f"exit status {code}"
        raise RunError(
            f"the guardian process (pid {proc.pid}) died ({how}): robots stopped, since nothing "
            "would stop them if formctl died"
        )

    def disarm(self) -> None:
        """A clean end: the robots were stopped; let the guardian exit without acting."""
        proc, self._proc = self._proc, None
        if proc is None or proc.stdin is None:
            return
        with contextlib.suppress(OSError):
            proc.stdin.write(DISARM)
            proc.stdin.flush()
        with contextlib.suppress(OSError):
            proc.stdin.close()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def release(self) -> None:
        """Let the guardian act now (the robots may not be stopped, our ports are closed): it
        reopens each link and sends zeros; returns when it is done."""
        proc, self._proc = self._proc, None
        if proc is None or proc.stdin is None:
            return
        with contextlib.suppress(OSError):
            proc.stdin.close()
        try:
            proc.wait(timeout=REACH_FOR * max(1, len(self.links)) + 5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _pythonpath() -> str:
    """The import path of this formctl for the child (a source checkout or an install)."""
    here = str(Path(__file__).resolve().parents[3])
    rest = os.environ.get("PYTHONPATH", "")
    return here + (os.pathsep + rest if rest else "")


# ----------------------------------------------------------------------------------------------
# the guardian process


def _note(log: IO[str] | None, text: str) -> None:
    if log is not None:
        log.write(f"{time.time():.3f} {text}\n")
        log.flush()


def stop_link(link: GuardedLink, reach_for: float = REACH_FOR) -> bool:
    """Open ``link`` and send its stop bytes twice; retry while the port is still busy.
    True when the bytes were written."""
    import serial  # pyserial: imported here so that `import guardian` stays cheap

    deadline = time.monotonic() + reach_for
    while True:
        try:
            ser = serial.serial_for_url(link.url, baudrate=115200, timeout=0.1, write_timeout=0.5)
            try:
                for _ in range(2):
                    ser.write(stop_bytes(link.model))
                    ser.flush()
                    time.sleep(0.02)
            finally:
                ser.close()
            return True
        except (serial.SerialException, OSError, ValueError):
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.05)


def main(stdin: IO[bytes] | None = None, stdout: IO[bytes] | None = None) -> int:
    """The guardian's life: read the links, say armed, wait for end-of-file, stop unless
    disarmed."""
    stdin = stdin or sys.stdin.buffer
    stdout = stdout or sys.stdout.buffer
    for sig in posix.signals("SIGTERM", "SIGINT", "SIGHUP"):
        # a stop asked of every process at once (systemctl stop, scancel) is the driver's to
        # carry out; the guardian ends with it, or acts if it dies instead
        signal.signal(sig, signal.SIG_IGN)
    try:
        config: dict[str, Any] = json.loads(stdin.readline())
        links = [GuardedLink(str(g["url"]), str(g.get("model", "epuck2"))) for g in config["links"]]
    except (ValueError, KeyError, TypeError):
        return 2
    import serial  # noqa: F401 - now, not when the robots must be stopped

    log = None
    if config.get("log"):
        with contextlib.suppress(OSError):
            log = open(config["log"], "a", encoding="utf-8")  # noqa: SIM115 - lives to the end
    stdout.write(ARMED)
    stdout.flush()
    _note(log, f"armed for {len(links)} link(s)")
    disarmed = False
    for line in stdin:  # returns at end-of-file: the driving process is gone
        if line == DISARM:
            disarmed = True
    if disarmed:
        _note(log, "disarmed: clean end")
        return 0
    _note(log, "the driving process is gone: stopping the robots")
    for link in links:
        ok = stop_link(link)
        _note(log, f"{link.url}: {'zero speeds sent' if ok else 'could not be reached'}")
    return 0


if __name__ == "__main__":  # pragma: no cover - runs as its own process
    sys.exit(main())
