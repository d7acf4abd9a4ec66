"""`formctl run --live` and `formctl drive --live` serve the loop to a Foxglove WebSocket client
on loopback while it runs: the client (the `websockets` package, speaking foxglove.sdk.v1) sees
the scene, frame and plot channels advertised, subscribes, and receives, before the simulation
ends, scene updates, the robots' frames on /tf and signal messages whose values are the run's
own, stamped with the run's start (summary.json's provenance.started) + t. The publication rate
is bounded by `formctl.live.RATE`; a run at --live-speed 1 takes its duration in wall-clock
time; a client that stops reading cannot hold up the loop; the results are the bytes of a run
without --live."""

from __future__ import annotations

import asyncio
import base64
import json
import math
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("foxglove")  # the interop extra: pip install 'formctl[interop]'
websockets = pytest.importorskip("websockets")

from formctl.backends.epuck.emulator import Emulator  # noqa: E402
from formctl.cli import app  # noqa: E402
from formctl.live import RATE, LiveView  # noqa: E402
from formctl.loop.recorder import COLUMNS  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Received:
    """What a client got: channels (topic → advertised channel), and per topic the messages
    as (log time [ns], payload, wall-clock time of receipt [s], whether a summary.json existed
    under ``root`` then)."""

    def __init__(self) -> None:
        self.channels: dict[str, dict[str, Any]] = {}
        self.messages: dict[str, list[tuple[int, bytes, float, bool]]] = {}

    def payloads(self, topic: str) -> list[bytes]:
        return [m[1] for m in self.messages.get(topic, [])]

    def first(self) -> tuple[int, bytes, float, bool]:
        return min((m for ms in self.messages.values() for m in ms), key=lambda m: m[2])

    def last(self) -> tuple[int, bytes, float, bool]:
        return max((m for ms in self.messages.values() for m in ms), key=lambda m: m[2])


async def _client(port: int, root: Path | None = None, got: Received | None = None) -> Received:
    for _ in range(1200):  # the command imports a lot (and a drive opens its robots): poll
        try:
            ws = await websockets.connect(
                f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None
            )
            break
        except OSError:
            await asyncio.sleep(0.05)
    else:
        raise AssertionError("no live server")
    got = got if got is not None else Received()
    subs: dict[int, str] = {}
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
                        got.channels[c["topic"]] = c
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif m[0] == 1:  # message data: op, subscription id, log time, payload
                sid, log_time = struct.unpack_from("<IQ", m, 1)
                done = root is not None and any(root.rglob("summary.json"))
                got.messages.setdefault(subs[sid], []).append(
                    (log_time, bytes(m[13:]), time.time(), done)
                )
    except websockets.ConnectionClosed:
        pass
    return got


def _protobuf(channel: dict[str, Any]) -> Any:
    """The message class of an advertised protobuf channel, from its own schema (a
    FileDescriptorSet), as a Foxglove client builds it."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in files.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def _started_ns(root: Path) -> int:
    (summary,) = root.rglob("summary.json")
    started = json.loads(summary.read_text())["provenance"]["started"]
    return round(datetime.fromisoformat(started).timestamp()) * 10**9


DURATION = 2.0  # [s] of simulation, played at real time: 2 s of the test


@pytest.mark.realtime
def test_run_live_streams_while_it_simulates(tmp_path):
    port = _free_port()
    cmd = [
        sys.executable,
        "-c",
        "from formctl.cli import main; main()",
        "run",
        "--set",
        f"time.duration={DURATION}",
        "--set",
        "time.settle=1",
        "--no-plots",
        "--out",
        str(tmp_path),
        "--live",
        "--live-port",
        str(port),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        got = asyncio.run(asyncio.wait_for(_client(port, tmp_path), 120))
    finally:
        _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr.decode()
    assert f"ws://127.0.0.1:{port}" in stderr.decode()
    # live: the first message came while the run had no summary.json (the folder is written
    # after the simulation), and the messages span the run's duration in wall-clock time
    assert not got.first()[3]
    assert any(tmp_path.rglob("summary.json"))
    assert got.last()[2] - got.first()[2] > 0.75 * DURATION
    kinds = {t: c["schemaName"] for t, c in got.channels.items()}
    assert kinds["/adaptive/scene"] == "foxglove.SceneUpdate"
    assert kinds["/tf"] == "foxglove.FrameTransforms"
    assert kinds["/baseline/robot1/signals"] == "formctl.Signals"
    assert 0.5 * RATE * DURATION <= len(got.payloads("/adaptive/scene")) <= RATE * DURATION + 1
    # stamps: the run's start as summary.json records it, + the run's clock t
    start = _started_ns(tmp_path)
    signals = got.messages["/baseline/robot1/signals"]
    for log_time, payload, _, _ in signals:
        s = json.loads(payload)
        assert 0 <= s["t"] < DURATION and log_time == start + round(s["t"] * 1e9)
        assert s["formation_error"] >= 0 and s["m_v"] is not None
    frames = _protobuf(got.channels["/tf"])
    tf = [frames.FromString(p) for p in got.payloads("/tf")]
    ids = {(f.parent_frame_id, f.child_frame_id) for m in tf for f in m.transforms}
    assert ids == {("world", f"{v}/robot{i}") for v in ("adaptive", "baseline") for i in range(3)}


@pytest.mark.realtime
def test_ctrl_c_ends_a_live_run_like_any_run(tmp_path):
    """SIGINT while the run is shown: exit 130, the ticks simulated so far written, marked
    INCOMPLETE, as without --live."""
    port = _free_port()
    cmd = [sys.executable, "-c", "from formctl.cli import main; main()", "run", "--set",
           "time.duration=30", "--no-plots", "--out", str(tmp_path), "--live", "--live-port",
           str(port)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    got = Received()
    client = threading.Thread(
        target=lambda: asyncio.run(asyncio.wait_for(_client(port, got=got), 120)), daemon=True
    )
    client.start()
    try:
        for _ in range(1200):
            if len(got.messages.get("/adaptive/scene", [])) >= 10:  # half a second shown
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    client.join(30)
    assert proc.returncode == 130, stderr.decode()
    assert "interrupted: results up to the interrupt in" in stderr.decode()
    (summary,) = tmp_path.rglob("summary.json")
    s = json.loads(summary.read_text())
    assert s["status"] == "interrupted" and 50 <= s["ticks"] < 3000
    assert (summary.parent / "INCOMPLETE").exists()
    ts = (summary.parent / "timeseries.csv").read_text().splitlines()
    assert len(ts) == 1 + s["ticks"] * 2 * 3  # every tick counted was written, no more


def test_ctrl_c_while_waiting_for_a_client_writes_nothing(tmp_path):
    cmd = [sys.executable, "-c", "from formctl.cli import main; main()", "run", "--no-plots",
           "--out", str(tmp_path), "--live", "--live-port", str(_free_port())]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        while "live view on ws://" not in (line := proc.stderr.readline()):
            assert line, "the command ended before its live view opened"
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, rest
    assert "interrupted before the run started: nothing written" in rest
    assert not any(tmp_path.iterdir())


RUN = ["run", "--set", "time.duration=6", "--set", "time.settle=2", "--no-plots", "--json"]
#: summary.json fields that say when and where a run was made, not what it found
WHEN = ("created", "run_dir", "provenance")


@pytest.mark.parametrize("sets", [[], ["--set", "plant.actuator_tau=0.02"]])
def test_a_live_run_writes_the_bytes_of_a_run_without_it(tmp_path, sets):
    folders = []
    live_args = ["--live", "--live-port", "0", "--live-wait", "0", "--live-speed", "max"]
    for name, live in (("plain", []), ("live", live_args)):
        r = CliRunner().invoke(app, [*RUN, *sets, "--out", str(tmp_path / name), *live])
        assert r.exit_code == 0, r.output
        folders.append(Path(json.loads(r.stdout)["run_dir"]))
    plain, live = folders
    assert "live view: " in r.stderr and " updates published" in r.stderr
    for name in ("timeseries.csv", "metrics.csv", "scenario.yaml"):
        assert (plain / name).read_bytes() == (live / name).read_bytes(), name
    a, b = (json.loads((f / "summary.json").read_text()) for f in folders)
    assert {k: v for k, v in a.items() if k not in WHEN} == {
        k: v for k, v in b.items() if k not in WHEN
    }


def test_live_speed_and_wait_are_checked_before_anything_runs(tmp_path):
    for option, value in (("--live-speed", "fast"), ("--live-speed", "-1"),
                          ("--live-wait", "-1")):  # fmt: skip
        r = CliRunner().invoke(app, ["run", "--out", str(tmp_path), "--live", option, value])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {option} "), r.output
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("command", [["run"], ["drive", "-n", "1", "-p", "socket://127.0.0.1:9"]])
def test_without_the_sdk_live_is_refused_before_anything_runs(tmp_path, monkeypatch, command):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove: ImportError
    r = CliRunner().invoke(app, [*command, "--out", str(tmp_path), "--live"])
    assert r.exit_code == 2
    assert r.stderr == "error: live needs foxglove: pip install 'formctl[interop]'\n"
    assert not any(tmp_path.iterdir())


def test_a_client_that_stops_reading_cannot_hold_up_the_loop():
    """A client subscribes to every channel and then reads nothing: the view is called 1000
    times with a publication each (rate unbounded), far more bytes than the sockets between
    them hold, and each call still returns at once (the SDK drops what the client does not
    take)."""
    from websockets.sync.client import connect

    robots, calls = 5, 1000
    view = LiveView(["adaptive", "baseline"], robots, np.zeros((200, 2)), port=0, rate=math.inf)
    values = np.random.default_rng(0).normal(size=(2, robots, len(COLUMNS)))
    port = int(view.url.rsplit(":", 1)[1])
    took: list[float] = []
    try:
        with connect(
            f"ws://127.0.0.1:{port}",
            subprotocols=["foxglove.sdk.v1"],
            max_queue=1,
            close_timeout=0.5,
        ) as ws:
            while (d := json.loads(ws.recv(timeout=10)))["op"] != "advertise":
                pass
            subs = [{"id": k + 1, "channelId": c["id"]} for k, c in enumerate(d["channels"])]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            assert view.wait_for_client(10)

            def publish() -> None:
                for k in range(calls):
                    t0 = time.perf_counter()
                    view(k * 0.01, values)
                    took.append(time.perf_counter() - t0)

            worker = threading.Thread(target=publish, daemon=True)
            worker.start()
            worker.join(60)
            assert not worker.is_alive(), f"the loop stalled after {len(took)} publications"
    finally:
        view.close()
    assert view.published == calls
    # one publication: 2 scenes of 5 robots (2.2 kB each), 2 /tf (0.3 kB), 10 signal messages
    # (0.3 kB): 8 kB, so 1000 are 8 MB, against socket buffers of a few hundred kB
    assert max(took) < 0.5, max(took)


@pytest.mark.realtime
def test_drive_live_shows_the_robots_as_they_move(tmp_path):
    port = _free_port()
    got: list[Received] = []
    client = threading.Thread(
        target=lambda: got.append(asyncio.run(asyncio.wait_for(_client(port), 120))),
        daemon=True,
    )
    with Emulator(1) as emu:
        client.start()
        begin = time.time()
        result = CliRunner().invoke(
            app,
            ["drive", "-n", "1", "-p", emu.urls[0], "--duration", "3", "--out", str(tmp_path),
             "--no-plots", "--live", "--live-port", str(port)],
        )  # fmt: skip
        end = time.time()
    client.join(30)
    assert result.exit_code == 0, result.output
    (received,) = got
    signals = [(ns, json.loads(p)) for ns, p, _, _ in received.messages["/adaptive/robot0/signals"]]
    assert len(signals) >= 10  # 3 s at 20 Hz: 60 ticks, each offered to the view
    ts = [s["t"] for _, s in signals]
    (folder,) = (tmp_path / "column3").iterdir()
    rows = (folder / "timeseries.csv").read_text().splitlines()[1:]
    ticks = np.array([float(r.split(",")[0]) for r in rows])  # the drive's own tick times
    # each shown at the time the drive recorded for its tick (a late tick at its real time:
    # the last one may come after 3 s on a loaded machine)
    assert ts == sorted(ts) and ts[0] >= 0
    assert all(np.abs(ticks - t).min() < 1e-6 for t in ts)
    # stamped in Unix time: the drive's t = 0 (its epoch column) + t
    assert all(begin * 1e9 <= ns <= end * 1e9 for ns, _ in signals)
    first = rows[0].split(",")
    epoch0 = float(first[1]) - float(first[0])
    ns, s = signals[0]
    assert abs(ns - (epoch0 + s["t"]) * 1e9) < 2e3  # to the microsecond of the epoch column
    frames = _protobuf(received.channels["/tf"])
    tf = [frames.FromString(p) for p in received.payloads("/tf")]
    assert {f.child_frame_id for m in tf for f in m.transforms} == {"adaptive/robot0"}
    xs = [f.translation.x for m in tf for f in m.transforms]
    assert max(xs) - min(xs) > 0.01  # the robot moved (column3's leader at 0.1 m/s)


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
