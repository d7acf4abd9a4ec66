"""What a tracker source takes in from a hostile sender on its port: signed poses only when it has
the key, ordering per source, and a bounded cost per read whatever arrives.

The sources run on simulated clocks (reception times and the host's Unix time passed in):
loopback UDP delivers a datagram before ``sendto`` returns, so each read sees exactly what was
sent before it, and a run with a spoofer can be compared pose for pose with one without.
"""

from __future__ import annotations

import json
import socket

import numpy as np
import pytest

from formctl.backends.epuck.auth import KEY_BYTES, Signer, mac_of
from formctl.backends.epuck.intake import READ_BYTES, READ_DATAGRAMS
from formctl.backends.epuck.messages import MAX_MESSAGE
from formctl.backends.epuck.sanity import PoseSanity
from formctl.backends.epuck.trackers import UdpSource

KEY = bytes(range(KEY_BYTES))
OTHER_KEY = bytes(KEY_BYTES)
WALL0 = 1.7e9  # Unix time of the first tick [s]
RATE = 20.0  # ticks per second, one genuine batch each
TOP = 0.13  # an e-puck's top speed [m/s] (both wheels at 1000 steps/s of 0.129 mm)


class Clock:
    """The host's Unix time, set by the test."""

    def __init__(self) -> None:
        self.now = WALL0

    def __call__(self) -> float:
        return self.now


def _genuine(k: int) -> dict:
    """Tick k's batch: two robots driving at 0.1 m/s, below their 0.13 m/s top speed."""
    t = WALL0 + k / RATE
    x = 0.1 * k / RATE
    return {
        "t": t,
        "robots": [
            {"id": 3, "x": x, "y": 0.0, "theta": 0.0},
            {"id": 7, "x": x, "y": 0.2, "theta": 0.0},
        ],
    }


def _source(key: bytes | None, clock: Clock) -> UdpSource:
    return UdpSource(
        None, 0, [3, 7], 0.3, sanity=PoseSanity(top_speed=(TOP, TOP), clock=clock), key=key
    )


def _spoofs(k: int, seen: list[bytes]) -> list[bytes]:
    """What a local process without the key sends at tick k: every forgery it can make."""
    bad = {"t": WALL0 + k / RATE + 0.9, "id": 3, "x": 1.5, "y": -1.0, "theta": 3.0}
    forged_src = json.dumps({**bad, "src": "camera", "seq": 2**62}).encode()
    out = [
        json.dumps(bad).encode(),  # unsigned, stamped 0.9 s ahead (inside the clock window)
        json.dumps({**bad, "src": "camera"}).encode(),  # unsigned, claiming to be the camera
        mac_of(OTHER_KEY, forged_src) + b" " + forged_src,  # signed with a guessed key
        b"0" * 64 + b" " + forged_src,  # a made-up MAC
    ]
    if seen:
        out.append(seen[-1])  # the genuine datagram of the tick before, sent again
        mac, payload = seen[-1][:64], seen[-1][65:]
        out.append(
            mac + b" " + payload.replace(b'"x": ', b'"x": 1', 1)
        )  # genuine MAC, payload changed
    return out


def _run(key: bytes | None, spoofer: bool, ticks: int = 40):
    """The genuine tracker (signed when there is a key) and, optionally, the spoofer on the same
    port; returns the readings per tick, the source's stats and the spoofed datagrams sent."""
    clock = Clock()
    src = _source(key, clock)
    tracker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    signer = Signer(key, "camera", seq0=1000) if key is not None else None
    sent: list[bytes] = []
    spoofed = 0
    readings = []
    try:
        for k in range(ticks):
            clock.now = WALL0 + k / RATE
            if spoofer:
                for d in _spoofs(k, sent):
                    attacker.sendto(d, src.address)
                    spoofed += 1
            msg = _genuine(k)
            data = signer.sign(msg) if signer else json.dumps({**msg, "src": "camera"}).encode()
            tracker.sendto(data, src.address)
            sent.append(data)
            if spoofer:  # the tracker's batch, unsigned and stamped 0.9 s ahead
                ahead = {**msg, "src": "camera", "t": msg["t"] + 0.9}
                attacker.sendto(json.dumps(ahead).encode(), src.address)
                spoofed += 1
            readings.append(src.read(k / RATE))
    finally:
        tracker.close()
        attacker.close()
        src.close()
    return readings, src.stats, spoofed


def test_with_the_key_every_genuine_pose_is_taken_and_every_spoofed_one_refused():
    clean, clean_stats, _ = _run(KEY, spoofer=False)
    attacked, st, spoofed = _run(KEY, spoofer=True)
    ticks = len(clean)
    assert clean_stats.accepted == st.accepted == 2 * ticks  # all genuine poses, no other
    assert st.received == ticks + spoofed
    assert st.unsigned == 3 * ticks  # the two forgeries of a tick, and the batch stamped ahead
    assert st.bad_mac == 2 * ticks + (ticks - 1)  # guessed key, made-up MAC, altered payload
    assert st.replayed == ticks - 1
    assert st.out_of_order == st.bad_time == st.too_fast == 0
    assert st.from_camera == ticks and st.measured_by("udp") == "camera"
    # what the controller sees is the same, pose for pose, as without the spoofer
    for a, b in zip(attacked, clean, strict=True):
        np.testing.assert_array_equal(a.poses, b.poses)
        np.testing.assert_array_equal(a.fresh, b.fresh)


def test_without_a_key_a_future_stamp_holds_back_only_its_own_sender():
    """Unauthenticated (drive warns then), one datagram of another process stamped 0.9 s
    ahead — inside the 1 s clock window — would make the tracker's next 0.9 s of poses "out
    of order" under one ordering for all senders; ordered per sender, every genuine pose still
    gets in."""
    clock = Clock()
    src = _source(None, clock)
    tracker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for k in range(40):
            clock.now = WALL0 + k / RATE
            msg = {**_genuine(k), "src": "camera"}
            tracker.sendto(json.dumps(msg).encode(), src.address)
            if k == 5:
                ahead = {**msg, "t": msg["t"] + 0.9}
                attacker.sendto(json.dumps(ahead).encode(), src.address)
            src.read(k / RATE)
    finally:
        tracker.close()
        attacker.close()
        src.close()
    assert src.stats.out_of_order == 0
    assert src.stats.accepted == 2 * 40 + 2  # every genuine pose, and the spoofed pair


def test_a_replayed_or_reordered_signed_datagram_is_refused_and_counted():
    clock = Clock()
    src = _source(KEY, clock)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    signer = Signer(KEY, "camera", seq0=0)
    try:
        first, second = signer.sign(_genuine(0)), signer.sign(_genuine(1))
        for d in (second, first, second):  # seq 2, then 1 (older), then 2 again
            tx.sendto(d, src.address)
        src.read(0.0)
        assert (src.stats.accepted, src.stats.replayed) == (2, 2)
        # another sender with the key has its own sequence: its seq 1 is not a replay
        tx.sendto(Signer(KEY, "mocap", seq0=0).sign(_genuine(1)), src.address)
        src.read(0.05)
        assert (src.stats.accepted, src.stats.replayed) == (4, 2)
    finally:
        tx.close()
        src.close()


def test_a_signed_datagram_without_src_or_seq_is_malformed():
    clock = Clock()
    src = _source(KEY, clock)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for msg in ({**_genuine(0), "seq": 5}, {**_genuine(0), "src": "camera"}):
            payload = json.dumps(msg).encode()
            tx.sendto(mac_of(KEY, payload) + b" " + payload, src.address)
        src.read(0.0)
        assert (src.stats.malformed, src.stats.accepted) == (2, 0)
    finally:
        tx.close()
        src.close()


# ----------------------------------------------------------------------------------------------
# Cost per read


def _flood_datagram() -> bytes:
    """Just under MAX_MESSAGE bytes: a batch of 250 ids no robot has."""
    entries = [{"id": 1000 + i, "x": 0.123456, "y": 0.654321, "theta": 1.2345} for i in range(250)]
    data = json.dumps({"t": WALL0, "robots": entries}).encode()
    assert len(data) <= MAX_MESSAGE
    return data


@pytest.mark.parametrize(
    ("key", "size", "count", "first"),
    [
        (None, "16 KB", 24, None),  # parsed until READ_BYTES is spent: 5 datagrams
        (KEY, "16 KB", 24, 25),  # refused unread: the whole backlog and the tracker's batch
        (KEY, "40 B", 3000, READ_DATAGRAMS),  # at most READ_DATAGRAMS a read
    ],
    ids=["16KB-unsigned", "16KB-signed", "tiny-signed"],
)
def test_a_flood_costs_each_read_a_bounded_amount(key, size, count, first):
    """A backlog of flood datagrams ahead of the tracker's batch: the first read stops at its
    bound (``first`` datagrams), and the batch gets through within the reads the backlog
    needs, every flood datagram counted."""
    clock = Clock()
    src = _source(key, clock)
    src._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    if src._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < 1 << 21:
        pytest.skip("net.core.rmem_max too small to queue the backlog")
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tracker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    data = _flood_datagram() if size == "16 KB" else b'{"id": 99, "x": 0, "y": 0, "theta": 0}'
    try:
        for _ in range(count):
            flood.sendto(data, src.address)
        msg = _genuine(0)
        signed = Signer(KEY, "camera").sign(msg) if key else json.dumps(msg).encode()
        tracker.sendto(signed, src.address)
        if first is None:
            first = READ_BYTES // len(data) + 1
        r = src.read(0.0)
        assert src.stats.received == first
        assert src.stats.throttled == (first < count + 1)
        reads = 1
        while not r.fresh.all() and reads <= count:
            r = src.read(0.0)
            reads += 1
        assert r.fresh.all() and src.stats.accepted == 2
        assert src.stats.received == count + 1
        refused = (
            src.stats.unsigned if key else src.stats.unknown_id // (250 if size == "16 KB" else 1)
        )
        assert refused == count
    finally:
        flood.close()
        tracker.close()
        src.close()


class Redirect:
    """A UDP socket whose datagrams go to ``address`` whatever their destination."""

    def __init__(self, sock: socket.socket, address: tuple[str, int]) -> None:
        self.sock, self.address = sock, address

    def sendto(self, data: bytes, _address: object) -> int:
        return self.sock.sendto(data, self.address)


def test_the_motion_capture_bridge_of_the_docs_signs_as_drive_expects(tmp_path, monkeypatch):
    """The few lines docs/how-to/real-robots.md gives a motion-capture bridge, run as written (key
    from
    ~/.config/formctl/pose.key), send datagrams the source accepts: three frames, six poses."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[3] / "docs" / "how-to" / "real-robots.md").read_text()
    code = doc.split("Signed, as `drive` expects", 1)[1].split("```python\n", 1)[1]
    code = code.split("```", 1)[0]
    home = tmp_path / "home"
    (home / ".config" / "formctl").mkdir(parents=True)
    (home / ".config" / "formctl" / "pose.key").write_text(KEY.hex() + "\n")
    monkeypatch.setenv("HOME", str(home))
    src = _source(KEY, Clock())
    bridge: dict = {}
    try:
        exec(code, bridge)  # noqa: S102 - the documentation's own example
        # its socket sends to this source's port, its clock reads the host time of the test
        real = bridge["sock"]
        monkeypatch.setitem(bridge, "sock", Redirect(real, src.address))
        monkeypatch.setattr(bridge["time"], "time", lambda: WALL0)
        for k in range(3):
            bridge["send"](
                [
                    {"id": 3, "x": 0.01 * k, "y": 0, "theta": 0},
                    {"id": 7, "x": 0.5, "y": 0, "theta": 0},
                ]
            )
        src.read(0.0)
        real.close()
    finally:
        src.close()
    assert (src.stats.accepted, src.stats.received) == (6, 3)
