"""The emulator's side of a robot's link: the bytes of one connection, over a loopback TCP
socket (`SockConn`) or a pseudo-terminal's master end (`PtyConn`), each with a timed `recv`,
`send` and an idempotent `close` (`formctl.backends.epuck.emulator` serves one per robot)."""

from __future__ import annotations

import contextlib
import os
import select
import socket
import time


class Conn:
    """A byte pipe to the host: recv(timeout) → bytes | None (closed), send, close."""

    def recv(self, timeout: float) -> bytes | None:
        raise NotImplementedError

    def send(self, data: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class SockConn(Conn):
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def recv(self, timeout: float) -> bytes | None:
        if not select.select([self.sock], [], [], timeout)[0]:
            return b""
        try:
            data = self.sock.recv(4096)
        except OSError:
            return None
        return data or None

    def send(self, data: bytes) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendall(data)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.shutdown(socket.SHUT_RDWR)
        self.sock.close()


class PtyConn(Conn):
    def __init__(self, master: int) -> None:
        self.master = master
        self.closed = False

    def recv(self, timeout: float) -> bytes | None:
        if self.closed:
            return None
        if not select.select([self.master], [], [], timeout)[0]:
            return b""
        try:
            return os.read(self.master, 4096)
        except OSError:  # EIO while no one holds the slave open: just nothing to read
            time.sleep(timeout)
            return b""

    def send(self, data: bytes) -> None:
        if not self.closed:
            with contextlib.suppress(OSError):
                os.write(self.master, data)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            os.close(self.master)
