"""What a frame stream can do wrong, and what `formctl track --stream` makes of it: a header
declaring more than `MAX_FRAME_PIXELS` is refused before a byte of the frame is allocated (exit
2, one line, peak memory far below the 4 GiB a 65535 × 65535 frame would take); a stream cut
inside a frame, or frames whose capture clock is not finite, frozen or going back, end in a
line saying so and exit 3, never in "exit 0"; a `FrameServer` serves a second client while the
first sits idle."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from formctl.errors import InputError
from formctl.tracking.stream import (
    HEADER,
    MAGIC,
    MAX_FRAME_PIXELS,
    REQUEST,
    FrameServer,
    open_stream,
)
from tests.tracking.conftest import camera, scenario_yaml
from tests.tracking.test_stream import FORMCTL

W, H = 1280, 720  # the calibration's size: 900 KB a frame


def frame(t: float, w: int = W, h: int = H, n: int | None = None, payload: bytes | None = None):
    """A frame's bytes: header (capture time t [epoch s], w × h, n payload bytes) + payload."""
    n = w * h if n is None else n
    body = bytes([200]) * min(n, w * h) if payload is None else payload
    return HEADER.pack(MAGIC, t, w, h, n) + body


class Sender:
    """A loopback port that accepts one client and sends it ``data`` whole (at once, not per
    request), then ends the stream — with ``hold``, only when closed."""

    def __init__(self, data: bytes, hold: bool = False) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.url = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.data, self.hold = data, hold
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        conn, _ = self.sock.accept()
        try:
            conn.sendall(self.data)
            if self.hold:
                self.done.wait(30)
            conn.shutdown(socket.SHUT_WR)  # the end of the stream, after all of it
            conn.settimeout(30)
            while conn.recv(4096):  # the client's requests, read so that closing resets nothing
                pass
        except OSError:
            pass
        finally:
            conn.close()

    def close(self) -> None:
        self.done.set()
        self.sock.close()


@pytest.fixture
def sender() -> Iterator[type[Sender]]:
    made: list[Sender] = []

    def make(data: bytes, hold: bool = False) -> Sender:
        made.append(Sender(data, hold))
        return made[-1]

    yield make  # type: ignore[misc]
    for s in made:
        s.close()


def test_a_header_declaring_a_frame_beyond_the_limit_is_refused_before_reading_it(sender):
    big = sender(frame(100.0, 65535, 65535, 65535 * 65535, payload=b"\0" * 1000), hold=True)
    frames = open_stream(big.url)
    with pytest.raises(InputError) as exc:
        next(frames)
    assert exc.value.problems == [
        f"stream {big.url}: frame 1: declares a 65535 × 65535 frame (4096 MiB), more than the "
        "32 MiB a frame may hold"
    ]
    assert 65535 * 65535 > MAX_FRAME_PIXELS >= 5472 * 3648  # a 20 MP sensor's frame fits


@pytest.mark.parametrize(
    "times, why",
    [
        ([100.0, 100.0], "capture clock frozen at 100.000000 s"),
        ([100.0, 99.5], "capture clock went back 0.5 s, to 99.500000 s"),
        ([100.0, math.nan], "capture time nan is not a time"),
        ([100.0, math.inf], "capture time inf is not a time"),
    ],
)
def test_a_capture_clock_that_lies_skips_the_frame_and_marks_the_stream(sender, times, why):
    s = sender(b"".join(frame(t) for t in [*times, 101.0]))
    frames = open_stream(s.url)
    got = list(frames)
    assert [f.gray is None for f in got] == [False, True, False]
    assert got[1].problem == why
    assert [got[0].t, got[2].t] == [100.0, 101.0]  # the good frames keep their capture times
    assert (
        frames.fault
        == f"stream {s.url}: 1 frame skipped for a capture time that lies (first: frame 1: {why})"
    )


@pytest.mark.parametrize("cut", [HEADER.size // 2, HEADER.size + W * H // 2])
def test_a_stream_cut_inside_a_frame_is_a_fault_not_an_end(sender, cut):
    s = sender(frame(100.0) + frame(101.0)[:cut])
    frames = open_stream(s.url)
    got = list(frames)
    assert len(got) == 1 and got[0].gray is not None
    part = "its header" if cut < HEADER.size else "it"
    of = f"{cut} of {HEADER.size}" if cut < HEADER.size else f"{cut - HEADER.size} of {W * H}"
    assert frames.fault == (
        f"stream {s.url}: frame 2: the stream was cut inside {part} ({of} bytes) after 1 whole "
        "frame"
    )


def test_a_clean_end_between_frames_is_no_fault(sender):
    s = sender(frame(100.0) + frame(101.0))
    frames = open_stream(s.url)
    assert len(list(frames)) == 2 and frames.fault is None


#: Runs the command after it as a child and prints the child's peak resident memory [KiB]: a
#: small launcher, so the child's memory before its exec is the launcher's, not pytest's.
PEAK = (
    "import resource, subprocess, sys\n"
    "code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode\n"
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    "sys.exit(code)\n"
)


def _track_rss(tmp_path: Path, url: str) -> tuple[int, str, int]:
    """``formctl track --stream url``: (exit code, stderr, peak resident memory [bytes])."""
    cal, _ = camera()
    (tmp_path / "calibration.json").write_text(json.dumps(cal.to_json()))
    scen = scenario_yaml(tmp_path / "arena.yaml", tmp_path / "calibration.json")
    args = [FORMCTL, "track", "-S", str(scen), "--stream", url, "--log", str(tmp_path / "t.csv")]
    proc = subprocess.run(
        [sys.executable, "-c", PEAK, *args], capture_output=True, text=True, timeout=60
    )
    return proc.returncode, proc.stderr, int(proc.stdout.split()[-1]) * 1024


def test_track_refuses_a_giant_header_in_one_line_exit_2_within_200_mb(sender, tmp_path):
    big = sender(frame(100.0, 65535, 65535, 65535 * 65535, payload=b"\0" * 4096), hold=True)
    code, err, rss = _track_rss(tmp_path, big.url)
    assert code == 2, err
    assert err.strip().splitlines()[-1] == (
        f"error: stream {big.url}: frame 1: declares a 65535 × 65535 frame (4096 MiB), more "
        "than the 32 MiB a frame may hold"
    )
    assert "Traceback" not in err
    assert 0 < rss < 200e6, rss


@pytest.mark.parametrize("kind", ["cut", "clock"])
def test_track_exits_3_when_the_stream_was_cut_or_its_clock_lied(sender, tmp_path, kind):
    data = frame(100.0) + (frame(101.0)[:100] if kind == "cut" else frame(99.0) + frame(102.0))
    s = sender(data)
    code, err, _ = _track_rss(tmp_path, s.url)
    assert code == 3, err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"error: stream {s.url}: ")
    assert ("cut inside it" if kind == "cut" else "1 frame skipped for a capture time") in last


def _ask(url: str, timeout: float) -> bytes:
    """Connect to ``url``, ask for one frame, return its header (or raise on timeout)."""
    with socket.create_connection(("127.0.0.1", int(url.rsplit(":", 1)[1])), timeout) as c:
        c.sendall(REQUEST)
        head = b""
        while len(head) < HEADER.size:
            chunk = c.recv(HEADER.size - len(head))
            if not chunk:
                break
            head += chunk
        return head


def test_a_frame_server_serves_a_second_client_while_the_first_sits_idle():
    server = FrameServer()
    try:
        server.push(np.full((H, W), 9, np.uint8), 100.0)
        idle = socket.create_connection(("127.0.0.1", int(server.url.rsplit(":", 1)[1])))
        time.sleep(0.3)  # the server has taken the idle client in
        head = _ask(server.url, timeout=2.0)
        assert HEADER.unpack(head) == (MAGIC, 100.0, W, H, W * H)
        idle.close()
    finally:
        server.close()
