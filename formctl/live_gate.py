"""The Origin gate in front of the live view's WebSocket server.

A browser lets any web page open a WebSocket to ``ws://127.0.0.1:8765``; what tells the page
apart is the ``Origin`` header the browser adds to the opening handshake, which the page cannot
forge. The Foxglove SDK's server (`foxglove.start_server`) reads no Origin, so `OriginGate`
listens on the live view's port, reads each connection's handshake (at most `MAX_HEAD` bytes
within `HEAD_TIMEOUT_S`), and either answers ``403 Forbidden`` or hands the connection, bytes
unchanged, to the SDK's server on a loopback port of its own. Allowed: no Origin at all (not a
browser: Foxglove's desktop app, ``websockets``, a script), the Foxglove web app
(`FOXGLOVE_APP`), pages served from this machine (``http://localhost:…``,
``http://127.0.0.1:…``; any local process can reach the port directly anyway), and the origins
a user adds (``formctl run --live-origin``). ``null`` is refused: a sandboxed frame of any page
sends it.

What the gate costs: one relay per connection (two threads copying bytes; the view publishes
at most 20 updates a second) and at most `MAX_CONNECTIONS` clients at once. What would break
it: nothing in the SDK — it sees ordinary loopback connections — but a client that needs the
peer address the SDK records sees the gate's.
"""

from __future__ import annotations

import contextlib
import re
import socket
import threading
from collections.abc import Iterable

FOXGLOVE_APP = "https://app.foxglove.dev"
LOCAL_PAGE = re.compile(r"^https?://(localhost|127\.0\.0\.1|\[::1\])(:\d{1,5})?$")
MAX_HEAD = 16384
"""Largest opening handshake read [bytes]; a longer one is refused."""
HEAD_TIMEOUT_S = 5.0
"""A client that has not sent its whole handshake after this long [s] is let go."""
MAX_CONNECTIONS = 16
"""Clients relayed at once; one more is closed at connect."""
_WHY = b"this page's origin may not read the formctl live view\n"
FORBIDDEN = (
    b"HTTP/1.1 403 Forbidden\r\nContent-Type: text/plain\r\n"
    + f"Content-Length: {len(_WHY)}\r\nConnection: close\r\n\r\n".encode()
    + _WHY
)


def origin_allowed(origin: str | None, extra: Iterable[str] = ()) -> bool:
    """Whether a handshake with this ``Origin`` (None: the header is absent) may connect."""
    if origin is None:
        return True
    o = origin.strip().lower().rstrip("/")
    allowed = {FOXGLOVE_APP, *(e.strip().lower().rstrip("/") for e in extra)}
    return o in allowed or LOCAL_PAGE.match(o) is not None


def origins_of(head: bytes) -> list[str]:
    """The values of every ``Origin`` header of an HTTP request head (latin-1, as HTTP is)."""
    lines = head.decode("latin-1").split("\r\n")[1:]
    return [v.strip() for k, _, v in (ln.partition(":") for ln in lines) if k.lower() == "origin"]


class OriginGate:
    """Listens on ``host:port`` (0: a free port, see ``port``) and relays every connection whose
    handshake passes `origin_allowed` to ``127.0.0.1:upstream``; ``refused`` counts the rest."""

    def __init__(self, host: str, port: int, upstream: int, origins: Iterable[str] = ()) -> None:
        self.upstream, self.origins = upstream, tuple(origins)
        self._listener = socket.create_server((host, port), backlog=MAX_CONNECTIONS)
        self._listener.settimeout(0.2)
        self.port = int(self._listener.getsockname()[1])
        self.refused = 0
        self._clients = 0
        self._open: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._closed = False
        self._thread = threading.Thread(target=self._accept, name="live-gate", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while not self._closed:
            try:
                conn, _ = self._listener.accept()
            except OSError:  # the 0.2 s poll, or closed
                continue
            with self._lock:
                full = self._clients >= MAX_CONNECTIONS
                if not full:
                    self._clients += 1
                    self._open.add(conn)
            if full:
                conn.close()
                continue
            threading.Thread(target=self._handle, args=(conn,), daemon=True).start()

    def _handle(self, conn: socket.socket) -> None:
        up = None
        try:
            head = self._read_head(conn)
            origins = origins_of(head) if head is not None else []
            ok = head is not None and len(origins) <= 1
            if ok and not origin_allowed(origins[0] if origins else None, self.origins):
                ok = False
            if not ok:
                with self._lock:
                    self.refused += 1
                with contextlib.suppress(OSError):
                    conn.sendall(FORBIDDEN)
                return
            assert head is not None
            up = socket.create_connection(("127.0.0.1", self.upstream), timeout=HEAD_TIMEOUT_S)
            with self._lock:
                self._open.add(up)
            up.settimeout(None)
            conn.settimeout(None)
            up.sendall(head)
            back = threading.Thread(target=_pump, args=(up, conn), daemon=True)
            back.start()
            _pump(conn, up)
            back.join()
        except OSError:
            pass
        finally:
            with self._lock:
                self._clients -= 1
                self._open.discard(conn)
                if up is not None:
                    self._open.discard(up)
            conn.close()
            if up is not None:
                up.close()

    @staticmethod
    def _read_head(conn: socket.socket) -> bytes | None:
        """The bytes up to and including the end of the request head, or None (too long, too
        slow, closed)."""
        conn.settimeout(HEAD_TIMEOUT_S)
        head = b""
        while b"\r\n\r\n" not in head:
            if len(head) > MAX_HEAD:
                return None
            chunk = conn.recv(4096)
            if not chunk:
                return None
            head += chunk
        return head

    def close(self) -> None:
        self._closed = True
        self._thread.join(2.0)
        self._listener.close()
        with self._lock:
            live = list(self._open)
        for s in live:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)


def _pump(src: socket.socket, dst: socket.socket) -> None:
    """Copy ``src`` to ``dst`` until ``src`` ends, then end ``dst``'s sending side."""
    with contextlib.suppress(OSError):
        while data := src.recv(65536):
            dst.sendall(data)
    with contextlib.suppress(OSError):
        dst.shutdown(socket.SHUT_WR)
