"""Frames over a loopback TCP stream, with their capture times: how a synthetic camera (the
emulator's) feeds `formctl track --stream tcp://127.0.0.1:PORT` as a real camera would.

TCP, not UDP: a 1280×720 grey frame is 900 KB, fourteen times the largest datagram. Each frame
is a 20-byte header ``<4sdHHI>`` — magic ``FCF1``, capture time (epoch s, float64), width,
height, payload length — then width × height bytes of 8-bit grey, row-major. Loopback only.
A header declaring more than `MAX_FRAME_PIXELS` (32 MiB of grey: a 20 MP machine-vision sensor
fits) is refused before anything is allocated (`InputError`, exit 2); a stream cut inside a
frame ends the iteration with `FrameSource.cut` set (``formctl track`` exits 3).

The server keeps only the latest frame, like a camera, and each client (up to `MAX_CLIENTS`
at once, each in its own thread, so an idle one holds up no other; one silent for `IDLE_S` is
let go) asks for each frame (one byte, ``REQUEST``) when it is ready for it: a tracker that
falls behind skips frames and never works through a backlog (the socket buffers, megabytes on
loopback, would otherwise queue several frames and add their age to every pose); a tracker that
connects gets the latest frame at once, and never the same frame twice.

* `FrameServer` — the sending side (``push(gray, t)`` from any thread);
* `open_stream` — the receiving side, a `formctl.tracking.frames.FrameSource` (`stream_source`
  over a socket already connected);
* `CameraFeed` — a thread that renders a `SyntheticCamera` frame of the poses a callable gives,
  at a rate, and hands it to sinks (a `FrameServer`, a `VideoSink`).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import urlsplit

import cv2
import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError, RunError
from formctl.tracking.frames import FrameSource
from formctl.tracking.render import SyntheticCamera

HEADER = struct.Struct("<4sdHHI")
MAGIC = b"FCF1"
REQUEST = b"\x01"
"""What the client sends to ask for the next frame."""
MAX_FRAME_PIXELS = 1 << 25
"""Largest frame a stream may declare [px] (32 MiB of 8-bit grey, e.g. 8192 × 4096)."""
MAX_CLIENTS = 4
"""Clients a `FrameServer` serves at once; one more is closed at connect."""
IDLE_S = 30.0
"""A client that asks for no frame this long [s] is let go, freeing its place."""


def parse_stream_url(url: str) -> tuple[str, int]:
    """``tcp://127.0.0.1:PORT`` → (host, port); loopback only (`InputError` otherwise)."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp" or port is None or parts.hostname not in ("127.0.0.1", "localhost"):
        raise InputError(f"{url}: expected tcp://127.0.0.1:PORT (frame streams stay on loopback)")
    return "127.0.0.1", port


class FrameServer:
    """Serves the latest pushed frame on ``tcp://127.0.0.1:PORT`` (port 0: a free one, see
    ``url``) to up to `MAX_CLIENTS` clients at once, each in its own thread."""

    def __init__(self, url: str = "tcp://127.0.0.1:0") -> None:
        host, port = parse_stream_url(url)
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
        except OSError as exc:
            self._listener.close()
            raise RunError(f"{url}: cannot listen: {exc.strerror or exc}") from None
        self._listener.listen(MAX_CLIENTS)
        self._listener.settimeout(0.1)
        self.url = f"tcp://127.0.0.1:{self._listener.getsockname()[1]}"
        self._latest: bytes | None = None
        self._seq = 0
        self._cond = threading.Condition()
        self._closed = False
        self.sent = 0
        self._clients: list[threading.Thread] = []
        self._thread = threading.Thread(target=self._serve, name="frame-server", daemon=True)
        self._thread.start()

    def push(self, gray: NDArray[np.uint8], t: float) -> None:
        """Offer a (H, W) uint8 frame captured at epoch ``t`` [s]; replaces one not yet sent."""
        h, w = gray.shape
        data = HEADER.pack(MAGIC, t, w, h, w * h) + np.ascontiguousarray(gray).tobytes()
        with self._cond:
            self._latest, self._seq = data, self._seq + 1
            self._cond.notify_all()

    def _serve(self) -> None:
        while not self._closed:
            try:
                conn, _ = self._listener.accept()
            except (TimeoutError, OSError):
                continue
            self._clients = [c for c in self._clients if c.is_alive()]
            if len(self._clients) >= MAX_CLIENTS:
                conn.close()
                continue
            client = threading.Thread(
                target=self._client, args=(conn,), name="frame-client", daemon=True
            )
            self._clients.append(client)
            client.start()

    def _client(self, conn: socket.socket) -> None:
        with conn:
            self._serve_client(conn)

    def _serve_client(self, conn: socket.socket) -> None:
        """Serve one client: a frame per request, the latest, each frame once; a client silent
        for `IDLE_S` is let go."""
        conn.settimeout(0.2)
        seen = -1  # a new client gets the latest frame at once, then each new one
        idle_until = time.monotonic() + IDLE_S
        while not self._closed:
            try:
                asked = conn.recv(1)
            except TimeoutError:
                if time.monotonic() > idle_until:
                    return
                continue
            except OSError:
                return
            if not asked:  # the tracker went away
                return
            data = None
            while data is None and not self._closed:

                def changed(last: int = seen) -> bool:
                    return (self._seq != last and self._latest is not None) or self._closed

                with self._cond:
                    if self._cond.wait_for(changed, 0.2) and not self._closed:
                        data, seen = self._latest, self._seq
            if data is None:
                return
            try:
                conn.sendall(data)
            except OSError:
                return
            with self._cond:
                self.sent += 1
            idle_until = time.monotonic() + IDLE_S

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(2.0)
        for client in self._clients:
            client.join(2.0)
        self._listener.close()


def _read_exact(sock: socket.socket, n: int) -> tuple[bytearray, int]:
    """``n`` bytes into one buffer allocated once; (buffer, bytes read: < n when the sender
    closed first)."""
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = sock.recv_into(view[got:], min(n - got, 1 << 20))
        if k == 0:
            break
        got += k
    return buf, got


def check_header(head: bytes, where: str) -> tuple[float, int, int]:
    """(capture time [epoch s], width, height [px]) of a frame header, or `InputError` for one
    that is not a formctl frame's or declares more than `MAX_FRAME_PIXELS`."""
    magic, t, w, h, n = HEADER.unpack(head)
    if magic != MAGIC:
        raise InputError(f"{where}: not a formctl frame stream (magic {magic!r}, expected FCF1)")
    if w * h > MAX_FRAME_PIXELS:
        raise InputError(
            f"{where}: declares a {w} × {h} frame ({w * h / 2**20:.0f} MiB), more than the "
            f"{MAX_FRAME_PIXELS / 2**20:.0f} MiB a frame may hold"
        )
    if n != w * h or n == 0:
        raise InputError(f"{where}: declares {n} bytes for a {w} × {h} frame of 8-bit grey")
    return t, w, h


def _stream_frames(sock: socket.socket, url: str, src: list) -> Iterator[tuple[float, object]]:
    count = 0
    try:
        while True:
            where = f"stream {url}: frame {count + 1}"
            try:
                sock.sendall(REQUEST)
                head, got = _read_exact(sock, HEADER.size)
                if got == 0:
                    src[0].ended = f"stream {url}: closed by the sender after {count} frames"
                    return
                if got < HEADER.size:
                    src[0].cut = (
                        f"{where}: the stream was cut inside its header ({got} of "
                        f"{HEADER.size} bytes) after {count} whole frame{'s' * (count != 1)}"
                    )
                    return
                t, w, h = check_header(bytes(head), where)
                payload, got = _read_exact(sock, w * h)
            except (ConnectionError, TimeoutError, BrokenPipeError) as exc:
                raise RunError(f"stream {url}: lost after {count} frames ({exc})") from None
            if got < w * h:
                src[0].cut = (
                    f"{where}: the stream was cut inside it ({got} of {w * h} bytes) after "
                    f"{count} whole frame{'s' * (count != 1)}"
                )
                return
            count += 1
            yield t, np.frombuffer(payload, np.uint8).reshape(h, w)
    finally:
        sock.close()


def open_stream(url: str, timeout: float = 5.0) -> FrameSource:
    """Connect to a frame stream; `RunError` when nothing serves it."""
    host, port = parse_stream_url(url)
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        raise RunError(f"stream {url}: cannot connect ({exc.strerror or exc})") from None
    sock.settimeout(timeout)  # a sender silent this long counts as lost
    return stream_source(sock, url)


def stream_source(sock: socket.socket, url: str) -> FrameSource:
    """The frames arriving on the connected ``sock`` (named ``url`` in messages); the source
    owns the socket and closes it."""
    holder: list = []
    src = FrameSource(f"stream {url}", _stream_frames(sock, url, holder), None, True, True)
    holder.append(src)
    return src


class VideoSink:
    """Frames to a video file: FFV1 in ``.avi`` or ``.mkv`` (lossless), else mp4v."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        p = Path(path)
        codec = "FFV1" if p.suffix.lower() in (".avi", ".mkv") else "mp4v"
        self._writer = cv2.VideoWriter(str(p), cv2.VideoWriter.fourcc(*codec), fps, size, False)
        if not self._writer.isOpened():
            raise RunError(f"{p}: cannot write a video there")
        self.path = p

    def push(self, gray: NDArray[np.uint8], t: float) -> None:
        self._writer.write(gray)

    def close(self) -> None:
        self._writer.release()


class CameraFeed:
    """Renders ``camera`` frames of the poses ``poses()`` returns — (N, 3) [m, m, rad] for the
    marker ids ``ids`` — at ``rate`` [Hz] in a thread, handing each to every sink's
    ``push(gray, t)`` with its capture time (epoch s, taken when the poses were read)."""

    def __init__(
        self,
        camera: SyntheticCamera,
        ids: list[int],
        poses: Callable[[], NDArray[np.float64]],
        rate: float,
        sinks: list,
    ) -> None:
        if not rate > 0:
            raise InputError(f"camera rate must be > 0 Hz, got {rate}")
        self.camera, self.ids, self.poses, self.rate, self.sinks = camera, ids, poses, rate, sinks
        self.frames = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera-feed", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.rate
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                t = time.time()
                gray = self.camera.render(self.ids, self.poses())
                for sink in self.sinks:
                    sink.push(gray, t)
                self.frames += 1
                next_t += period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
        except BaseException as exc:  # reported by stop(); the feed just ends
            self.error = exc

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        for sink in self.sinks:
            sink.close()
