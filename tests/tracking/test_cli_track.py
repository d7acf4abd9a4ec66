"""`formctl track` as a user runs it: a recorded video of the arena → poses over UDP to a
listening pose source and track.csv; the refusals (missing calibration, missing video, remote
--send) as one line and exit 2; the markers PDF at true scale."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from typer.testing import CliRunner

from formctl.backends.epuck.auth import mac_ok, split_signed
from formctl.backends.epuck.trackers import parse_message
from formctl.cli import app
from formctl.figures.markers import Tile, sheet
from formctl.tracking.markers import marker_bitmap
from formctl.tracking.render import SyntheticCamera
from tests.conftest import session_pose_key
from tests.tracking.conftest import camera, scenario_yaml, scene

FORMCTL = str(Path(sys.executable).parent / "formctl")
IDS = [1, 2, 3]


def _arena(tmp_path: Path, frames: int = 12):
    """A lossless video of three robots driving along x, its truth, calibration, scenario."""
    cal, pose = camera()
    cam = SyntheticCamera(cal, pose, scene(), seed=1)
    video = tmp_path / "arena.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter.fourcc(*"FFV1"), 30, (1280, 720), False)
    truth = []
    for k in range(frames):
        p = np.array([[0.5 + 0.01 * k, 0.4, 0.0], [0.9, 0.75 + 0.01 * k, 1.5], [1.4, 1.1, -2.0]])
        truth.append(p)
        writer.write(cam.render(IDS, p))
    writer.release()
    calib = tmp_path / "calibration.json"
    calib.write_text(json.dumps(cal.to_json()))
    return video, np.array(truth), scenario_yaml(tmp_path / "arena.yaml", calib)


@pytest.mark.realtime
def test_a_video_becomes_poses_over_udp_and_a_log(tmp_path):
    video, truth, scen = _arena(tmp_path)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(10)
    port = rx.getsockname()[1]
    log = tmp_path / "track.csv"
    res = subprocess.run(
        [
            FORMCTL,
            "track",
            "--scenario",
            str(scen),
            "--video",
            str(video),
            "--no-pace",
            "--send",
            f"udp://127.0.0.1:{port}",
            "--log",
            str(log),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert f"video {video}: ended after 12 frames" in res.stderr
    assert "12 frames tracked" in res.stdout
    raw = [rx.recv(65536) for _ in range(12)]
    rx.close()
    # signed with the pose key drive finds by default, as camera, in a growing sequence
    key = session_pose_key()
    assert all(mac_ok(key, *(split_signed(d) or (b"", b""))) for d in raw)
    tags = [json.loads(d[65:]) for d in raw]
    assert {m["src"] for m in tags} == {"camera"}
    assert [m["seq"] - tags[0]["seq"] for m in tags] == list(range(12))
    got = [parse_message(d) for d in raw]
    for k, records in enumerate(got):
        for rid, _, x, y, _theta in records:
            assert np.hypot(x - truth[k, rid - 1, 0], y - truth[k, rid - 1, 1]) < 0.003
    df = pd.read_csv(log)
    assert len(df) == 36 and sorted(set(df["id"])) == IDS
    assert (df["latency_s"] >= 0).all() and (df["reproj_px"] < 0.5).all()
    assert np.allclose(df["frame_time"].unique(), np.arange(12) / 30)


def test_refusals_are_one_line_and_exit_2(tmp_path):
    video, _, scen = _arena(tmp_path, frames=1)
    run = CliRunner().invoke
    cases = {
        "calibration file": ["--calibration", str(tmp_path / "none.json")],
        "no such file": ["--video", str(tmp_path / "missing.mp4")],
        "add --allow-remote": ["--send", "udp://192.0.2.1:5005"],
        "exactly one frame source": ["--camera", "0"],
    }
    for expected, extra in cases.items():
        args = ["track", "--scenario", str(scen), "--video", str(video), *extra]
        if expected == "no such file":
            args = ["track", "--scenario", str(scen), *extra]
        res = run(app, args)
        assert res.exit_code == 2, (expected, res.output)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and expected in lines[0], res.stderr
    res = run(app, ["track", "--video", str(video)])  # the built-in defaults have no anchors
    assert res.exit_code == 2 and "tracking.anchors: 0 anchors, need at least 4" in res.stderr


def test_markers_pdf_is_written_and_prints_at_true_scale(tmp_path):
    _, _, scen = _arena(tmp_path, frames=1)
    pdf = tmp_path / "markers.pdf"
    res = CliRunner().invoke(
        app,
        [
            "track",
            "markers",
            "--scenario",
            str(scen),
            "--ids",
            "0-5",
            "--size",
            "0.05",
            "--out",
            str(pdf),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "10 markers" in res.stdout  # 6 robots + 4 anchors
    assert pdf.read_bytes().startswith(b"%PDF")
    # True scale: the page drawn at 10 px/mm shows a 50 mm black square 500 px wide.
    tile = Tile(marker_bitmap("DICT_4X4_50", 3, 20), 50 * 8 / 6, "x")
    fig = sheet([tile], "scale")[0]
    fig.set_dpi(254)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., 0]
    dark_cols = np.flatnonzero((img < 64).sum(axis=0) > 100)
    assert abs((dark_cols.max() - dark_cols.min() + 1) - 500) <= 3
