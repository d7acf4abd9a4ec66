"""The tracker loop on rendered frames: what a frame gives (poses, or the problem with it), the
datagrams in the UDP pose format that `formctl drive` reads, the sender's loopback rule, a
camera that disappears."""

from __future__ import annotations

import json

import numpy as np
import pytest

from formctl.backends.epuck.trackers import UdpSource, parse_message
from formctl.errors import InputError, RunError
from formctl.tracking.frames import _capture_frames, from_images
from formctl.tracking.outputs import LOG_COLUMNS, TrackLog, UdpSender
from formctl.tracking.render import SyntheticCamera
from formctl.tracking.run import run_tracker
from formctl.tracking.tracker import Tracker, TrackerSetup
from tests.tracking.conftest import HEIGHT, SIZE, anchors, camera, random_poses, scene

IDS = [1, 2, 3]


def _setup() -> tuple[TrackerSetup, SyntheticCamera]:
    cal, pose = camera()
    setup = TrackerSetup(cal, anchors(), IDS, SIZE, HEIGHT, "DICT_4X4_50")
    return setup, SyntheticCamera(cal, pose, scene(), seed=2)


def test_frames_to_datagrams_drive_can_read_and_a_log(tmp_path, rng):
    setup, cam = _setup()
    truths = [random_poses(rng, 3) for _ in range(5)]
    got: list[bytes] = []
    log = TrackLog(tmp_path / "track.csv")
    stats = run_tracker(
        from_images(cam.render(IDS, t) for t in truths), Tracker(setup), got.append, log
    )
    log.close()
    assert stats.processed == 5 and stats.poses == 15
    for data, truth in zip(got, truths, strict=True):
        records = parse_message(data)  # the format's own parser
        assert sorted(r[0] for r in records) == IDS
        for rid, t, x, y, _theta in records:
            assert t is not None
            assert np.hypot(x - truth[rid - 1, 0], y - truth[rid - 1, 1]) < 0.003
    rows = (tmp_path / "track.csv").read_text().splitlines()
    assert rows[0].split(",") == LOG_COLUMNS and len(rows) == 1 + 15


def test_no_marker_corrupt_frame_and_no_anchors_each_say_so(rng):
    setup, cam = _setup()
    tracker = Tracker(setup)
    blank_floor = cam.render([], np.zeros((0, 3)))
    frames = list(
        from_images(
            [
                np.full((720, 1280), 128, np.uint8),  # no anchors, no robots
                blank_floor,  # anchors, no robot
                np.zeros((720, 1280), np.float64),  # not 8-bit
                b"garbage",
            ]
        )
    )
    problems = [tracker.process(f).problem for f in frames]
    assert problems[0] == "frame 0: no floor frame yet, 0 of the ≥ 4 anchors needed are in view"
    assert problems[1] == "frame 1: no robot marker seen"
    assert problems[2] == "frame 2: corrupt, skipped (pixels are float64, expected 8-bit)"
    assert problems[3] == "frame 3: corrupt, skipped (not an image array (bytes))"


def test_frames_of_another_size_than_the_calibration_are_refused():
    setup, _ = _setup()
    frame = next(from_images([np.zeros((480, 640), np.uint8)]))
    with pytest.raises(InputError, match="frames are 640x480 but the calibration is for 1280x720"):
        Tracker(setup).process(frame)


class _VanishingCamera:
    """A capture that delivers two frames, then nothing (unplugged)."""

    def __init__(self) -> None:
        self.n = 0
        self.released = False

    def read(self):
        self.n += 1
        return (True, np.zeros((32, 32), np.uint8)) if self.n <= 2 else (False, None)

    def get(self, prop):
        return 0

    def release(self):
        self.released = True


def test_a_camera_that_disappears_mid_run_is_a_clear_error():
    cap = _VanishingCamera()
    frames = _capture_frames(cap, "camera 0", True, [])
    assert next(frames).shape == (32, 32) and next(frames).shape == (32, 32)
    with pytest.raises(RunError, match="camera 0: stopped delivering frames after 2 frames"):
        next(frames)
    assert cap.released


def test_the_sender_is_loopback_unless_allowed_and_reaches_drive_s_source():
    with pytest.raises(InputError, match="10.1.2.3 is not this machine; add --allow-remote"):
        UdpSender("udp://10.1.2.3:5005")
    with pytest.raises(InputError, match="expected udp://HOST:PORT"):
        UdpSender("tcp://127.0.0.1:5005")
    UdpSender("udp://10.1.2.3:5005", allow_remote=True).close()
    source = UdpSource(None, 0, IDS)
    sender = UdpSender(f"udp://127.0.0.1:{source.address[1]}")
    sender.send(
        json.dumps({"t": 1.0, "robots": [{"id": 2, "x": 0.5, "y": 0.25, "theta": 1.0}]}).encode()
    )
    for _ in range(100):
        reading = source.read(0.0)
        if reading.fresh[1]:
            break
    assert reading.poses[1].tolist() == [0.5, 0.25, 1.0]
    sender.close()
    source.close()


def test_a_marker_of_the_wrong_size_or_seen_twice_is_not_sent(rng):
    """A robot carrying an 8 cm marker where the scenario says 5 cm fits the flat 5 cm square
    at its height badly (corners ~6 px off): rejected, not sent as a wrong pose. Two robots
    with the same id: neither is sent (which one would it be?)."""
    from formctl.tracking.render import Scene

    cal, pose = camera()
    truth = random_poses(rng, 3, min_gap=0.2)
    tracker = Tracker(TrackerSetup(cal, anchors(), IDS, SIZE, HEIGHT, "DICT_4X4_50"))
    big = SyntheticCamera(cal, pose, Scene(anchors(), marker_size=0.08, marker_height=HEIGHT))
    tf = tracker.process(next(from_images([big.render(IDS, truth)])))
    assert tf.kind == "rejected" and len(tf.robots.ids) == 0
    assert "id 1 rejected, its corners are" in (tf.problem or "")
    _, cam = _setup()
    tf = tracker.process(next(from_images([cam.render([1, 1, 3], truth)])))
    assert tf.kind == "repeated" and tf.robots.ids.tolist() == [3]
    assert tf.problem == "frame 0: id 1 seen twice, ignored"


def test_rate_limits_the_frames_tracked(rng):
    setup, cam = _setup()
    image = cam.render(IDS, random_poses(rng, 3))
    stats = run_tracker(from_images([image] * 9, fps=30.0), Tracker(setup), None, None, rate=10)
    assert stats.frames == 9 and stats.processed == 3
