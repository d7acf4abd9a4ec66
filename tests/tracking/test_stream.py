"""The synthetic camera as a live camera: `CameraFeed` renders moving robots at 30 Hz into a
`FrameServer`; `formctl track --stream` tracks them and sends poses to drive's own `UdpSource`.
Each received pose is compared with the truth at its message's capture time ``t``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from formctl.backends.epuck.trackers import UdpSource
from formctl.errors import InputError, RunError
from formctl.scenario import load_scenario
from formctl.tracking.render import SyntheticCamera, overhead_camera, scene_for
from formctl.tracking.stream import CameraFeed, FrameServer, VideoSink, open_stream
from tests.conftest import poll
from tests.tracking.conftest import scenario_yaml

FORMCTL = str(Path(sys.executable).parent / "formctl")
T0 = time.time()


def truth(t: float) -> np.ndarray:
    """Three robots on circles of 0.3 m at 0.1 m/s (an e-puck's cruise), (3, 3)."""
    w = 0.1 / 0.3
    a = w * (t - T0) + np.array([0.0, 2.1, 4.2])
    return np.column_stack([1.0 + 0.3 * np.cos(a), 0.75 + 0.3 * np.sin(a), a + np.pi / 2])


@pytest.mark.realtime
def test_a_live_synthetic_camera_tracked_into_drive_s_pose_source(tmp_path):
    scen = scenario_yaml(tmp_path / "arena.yaml", tmp_path / "calibration.json")
    s = load_scenario(scen)
    scene = scene_for(s.tracking)
    cal, pose = overhead_camera(1280, 720, scene)
    (tmp_path / "calibration.json").write_text(json.dumps(cal.to_json()))
    server = FrameServer()

    def poses() -> np.ndarray:
        return truth(time.time())

    feed = CameraFeed(SyntheticCamera(cal, pose, scene, seed=1), [1, 2, 3], poses, 30.0, [server])
    feed.start()
    source = UdpSource(None, 0, [1, 2, 3])
    track = subprocess.Popen(
        [
            FORMCTL,
            "track",
            "-S",
            str(scen),
            "--stream",
            server.url,
            "--duration",
            "3",
            "--send",
            f"udp://127.0.0.1:{source.address[1]}",
            "--log",
            str(tmp_path / "t.csv"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert poll(lambda: source.read(time.monotonic()).fresh.all(), timeout=15)
        out, err = track.communicate(timeout=30)
    finally:
        if track.poll() is None:
            track.kill()
        feed.stop()
        source.close()
    assert track.returncode == 0, err
    assert feed.error is None and feed.frames > 30
    # Each row's t is the capture time the renderer stamped: the truth at t is exact (up to
    # the rounding of t to 1 µs: 0.1 µm at 0.1 m/s), so what is left is the tracker's error.
    log = pd.read_csv(tmp_path / "t.csv")
    assert len(log) > 60 and sorted(set(log["id"])) == [1, 2, 3]
    true = np.array([truth(t)[i - 1] for t, i in zip(log["t"], log["id"], strict=True)])
    assert np.hypot(log["x"] - true[:, 0], log["y"] - true[:, 1]).max() < 0.003


def test_stream_refusals():
    with pytest.raises(InputError, match="tcp://127.0.0.1:PORT"):
        FrameServer("tcp://10.0.0.1:5600")
    server = FrameServer()
    port = server.url.rsplit(":", 1)[1]
    server.close()
    with pytest.raises(RunError, match="cannot connect"):
        open_stream(f"tcp://127.0.0.1:{port}")


def test_a_stream_that_ends_says_so_and_a_video_sink_writes_frames(tmp_path):
    server = FrameServer()
    frames = open_stream(server.url)
    image = np.full((64, 96), 200, np.uint8)
    got = []
    for k in range(3):
        server.push(image, 100.0 + k)
        got.append(next(frames))
    server.close()
    with pytest.raises(StopIteration):
        next(frames)
    assert [f.t for f in got] == [100.0, 101.0, 102.0] and got[0].gray.shape == (64, 96)
    assert frames.ended == f"stream {server.url}: closed by the sender after 3 frames"
    sink = VideoSink(tmp_path / "out.avi", 30, (96, 64))
    for _ in range(3):
        sink.push(image, 0.0)
    sink.close()
    assert (tmp_path / "out.avi").stat().st_size > 0
