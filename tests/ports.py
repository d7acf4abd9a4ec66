"""Free loopback ports for tests that start servers (the emulator, trackers, the live view)."""

from __future__ import annotations

import socket


def free_udp_port() -> int:
    """A UDP port free on 127.0.0.1 when probed."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_ports(n: int) -> int:
    """A base port p with p … p + n − 1 all free for TCP on 127.0.0.1 (probed)."""
    for _ in range(50):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            base = int(probe.getsockname()[1])
        if base + n > 65535:
            continue
        socks = []
        try:
            for i in range(n):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free consecutive ports")
