"""The pose of a decoded message is read by a reader made once for its class
(`formctl.experiments.recording.samples.poses_of`), which must give what reading it field by
field gives (`poses_by_field`): the same time, x, y and ψ, bit for bit, on formctl's own
exports (protobuf MCAP, CDR rosbag2, ROS 1 bag) and on the shapes a foreign recording has (a
zero stamp, an Odometry's nested pose, a Foxglove timestamp, no stamp at all)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("mcap")  # the interop extra: pip install 'formctl[interop]'
pytest.importorskip("rosbags")

import formctl.experiments.recording.samples as samples  # noqa: E402
from formctl.experiments.recording import read_samples  # noqa: E402
from formctl.experiments.run import run_experiment  # noqa: E402
from formctl.results.export.write import export_run  # noqa: E402
from formctl.scenario import load_scenario  # noqa: E402

from .recording_files import pose_bag1  # noqa: E402


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    s = load_scenario(None, ["time.duration=2", "time.settle=1"])
    return run_experiment(s, root=tmp_path_factory.mktemp("runs"), plots=False).folder


def _tracks(path: Path, fmt: str) -> dict[str, tuple[np.ndarray, ...]]:
    got = read_samples(path, fmt)
    return {src: got.track(src) for src in got.by_source}


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2", "bag"])
def test_every_pose_of_a_recording_is_what_reading_it_field_by_field_gives(
    fmt, run_folder, tmp_path, monkeypatch
):
    if fmt == "bag":
        path = pose_bag1(tmp_path / "poses.bag")
    else:
        path = export_run(run_folder, fmt, tmp_path / f"run.{fmt}").path
    fast = _tracks(path, fmt)
    monkeypatch.setattr(samples, "poses_of", samples.poses_by_field)
    by_field = _tracks(path, fmt)
    assert fast.keys() == by_field.keys() and len(fast) >= 3
    for src, columns in fast.items():
        for a, b in zip(columns, by_field[src], strict=True):
            assert a.tobytes() == b.tobytes(), src


@dataclass
class _Time:
    sec: int
    nanosec: int


@dataclass
class _Timestamp:  # protobuf's google.protobuf.Timestamp
    seconds: int
    nanos: int


@dataclass
class _Point:
    x: float
    y: float
    z: float = 0.0


@dataclass
class _Quaternion:
    x: float
    y: float
    z: float
    w: float


@dataclass
class _Pose:
    position: _Point
    orientation: _Quaternion


@dataclass
class _Header:
    stamp: _Time


@dataclass
class _PoseStamped:
    header: _Header
    pose: _Pose


@dataclass
class _Covariant:  # geometry_msgs/PoseWithCovariance
    pose: _Pose


@dataclass
class _Odometry:
    header: _Header
    pose: _Covariant


@dataclass
class _PoseInFrame:  # foxglove.PoseInFrame
    timestamp: _Timestamp
    pose: _Pose


@dataclass
class _Unstamped:
    pose: _Pose


def _pose(x: float, psi: float) -> _Pose:
    return _Pose(_Point(x, -x), _Quaternion(0.0, 0.0, math.sin(psi / 2), math.cos(psi / 2)))


def _messages(k: int) -> list[Any]:
    """Message k of each shape; k = 0 has zero stamps (the log time is the pose's time)."""
    sec, ns = (0, 0) if k == 0 else (1_700_000_000 + k, 123_456_789 * k % 10**9)
    pose = _pose(0.1 * k, 0.3 * k - 1.0)
    return [
        _PoseStamped(_Header(_Time(sec, ns)), pose),
        _Odometry(_Header(_Time(sec, ns)), _Covariant(pose)),
        _PoseInFrame(_Timestamp(sec, ns), pose),
        _Unstamped(pose),
    ]


def test_each_shape_of_message_gives_what_reading_it_field_by_field_gives():
    log_ns = 1_699_999_999_500_000_000
    for k in range(5):
        for msg in _messages(k):
            got = samples.poses_of("/robot", msg, log_ns + k)
            want = samples.poses_by_field("/robot", msg, log_ns + k)
            assert got == want, (type(msg).__name__, k)
            ((_, t, x, _, psi),) = got
            assert x == 0.1 * k and math.isclose(psi, 0.3 * k - 1.0, abs_tol=1e-12)
            if k == 0 or isinstance(msg, _Unstamped):
                assert t == (log_ns + k) * 1e-9  # no stamp, or a zero one: the log time
            else:  # the stamp: its seconds and nanoseconds
                assert t == (1_700_000_000 + k) + (123_456_789 * k % 10**9) * 1e-9
