"""`formctl run --live` serves the run to a Foxglove WebSocket client on loopback: the client
(the `websockets` package, speaking foxglove.sdk.v1) sees the scene and plot channels
advertised, subscribes, and receives scene updates and signal messages whose values are the
run's own. The publication rate is bounded by `formctl.live.RATE`, so a 1 s run played at real
time gives at most RATE + 1 updates per topic."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time

import pytest

pytest.importorskip("foxglove")  # the interop extra: pip install 'formctl[interop]'
websockets = pytest.importorskip("websockets")

from formctl.live import RATE  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _client(port: int) -> tuple[dict[str, str], dict[str, list[bytes]]]:
    for _ in range(600):  # the command compiles nothing but imports a lot: poll, bounded
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]
            )
            break
        except OSError:
            await asyncio.sleep(0.05)
    else:
        raise AssertionError("no live server")
    schemas: dict[str, str] = {}
    subs: dict[int, str] = {}
    got: dict[str, list[bytes]] = {}
    try:
        async for m in ws:
            if isinstance(m, str):
                d = json.loads(m)
                if d["op"] == "advertise":
                    new = [
                        {"id": len(subs) + k + 1, "channelId": c["id"]}
                        for k, c in enumerate(d["channels"])
                    ]
                    for s, c in zip(new, d["channels"], strict=True):
                        subs[s["id"]] = c["topic"]
                        schemas[c["topic"]] = c["schemaName"]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif m[0] == 1:  # message data: op, subscription id, log time, payload
                sid, _ = struct.unpack_from("<IQ", m, 1)
                got.setdefault(subs[sid], []).append(bytes(m[13:]))
    except websockets.ConnectionClosed:
        pass
    return schemas, got


@pytest.mark.realtime
def test_live_view_sends_scene_and_plot_messages(tmp_path):
    port = _free_port()
    cmd = [
        sys.executable,
        "-c",
        "from formctl.cli import main; main()",
        "run",
        "--set",
        "time.duration=1",
        "--set",
        "time.settle=0.5",
        "--no-plots",
        "--out",
        str(tmp_path),
        "--live",
        "--live-port",
        str(port),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        schemas, got = asyncio.run(asyncio.wait_for(_client(port), 120))
    finally:
        _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr.decode()
    assert f"ws://127.0.0.1:{port}" in stderr.decode()
    assert schemas["/adaptive/scene"] == "foxglove.SceneUpdate"
    assert schemas["/baseline/robot1/signals"] == "formctl.Signals"
    assert 2 <= len(got["/adaptive/scene"]) <= RATE * 1.0 + 1
    signals = [json.loads(b) for b in got["/baseline/robot1/signals"]]
    assert len(signals) >= 2 and all(0 <= s["t"] < 1.0 for s in signals)
    assert all(s["formation_error"] >= 0 and s["m_v"] is not None for s in signals)


def _handshake(port: int, origin: str | None) -> int:
    """Open the live view as a browser page of ``origin`` would (None: not a browser); the
    HTTP status of the answer (101: the WebSocket is open)."""

    async def go() -> int:
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], origin=origin
            )
        except websockets.InvalidStatus as exc:
            return int(exc.response.status_code)
        await ws.close()
        return 101

    return asyncio.run(asyncio.wait_for(go(), 30))


def test_web_pages_of_other_origins_cannot_read_the_live_view():
    import numpy as np

    from formctl.live import LiveView

    view = LiveView(["adaptive"], 3, np.zeros((2, 2)), port=0, origins=["https://lab.example"])
    try:
        port = int(view.url.rsplit(":", 1)[1])
        assert _handshake(port, "https://evil.example") == 403
        assert _handshake(port, "null") == 403  # a sandboxed frame of any page
        assert _handshake(port, "http://localhost.evil.example") == 403
        assert view.gate.refused == 3
        for allowed in [None, "https://app.foxglove.dev", "http://localhost:8080",
                        "http://127.0.0.1:3000", "https://lab.example"]:  # fmt: skip
            assert _handshake(port, allowed) == 101, allowed
    finally:
        view.close()


def test_a_handshake_with_two_origins_is_refused_and_one_never_finished_let_go():
    import numpy as np

    from formctl.live import LiveView
    from formctl.live_gate import HEAD_TIMEOUT_S

    view = LiveView(["adaptive"], 3, np.zeros((2, 2)), port=0)
    try:
        port = int(view.url.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), 10) as c:
            c.sendall(
                b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nOrigin: https://app.foxglove.dev\r\n"
                b"Origin: https://evil.example\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\r\n"
            )
            assert c.recv(100).startswith(b"HTTP/1.1 403 ")
        with socket.create_connection(("127.0.0.1", port), HEAD_TIMEOUT_S + 5) as c:
            c.sendall(b"GET / HTTP/1.1\r\n")  # and nothing more
            t0 = time.monotonic()
            assert c.recv(100) == b""  # let go
            assert HEAD_TIMEOUT_S - 0.5 < time.monotonic() - t0 < HEAD_TIMEOUT_S + 3
    finally:
        view.close()
