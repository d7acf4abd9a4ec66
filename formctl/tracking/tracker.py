"""The tracker loop: frames → marker poses → datagrams in the UDP pose format → ``track.csv``.

A datagram per frame, in the batch form `formctl.backends.epuck.trackers.parse_message` reads::

    {"t": 1718000000.123, "src": "camera", "anchor_px": 0.12,
     "robots": [{"id": 1, "x": 0.412, "y": -0.075, "theta": 1.571, "sd": 0.0003}, …]}

``t`` is the capture time of the frame (epoch seconds); ``src`` says the poses are measured by
a camera (readers ignore keys they do not know; a results folder can say what its metrics were
measured on); ``anchor_px`` is the floor frame's anchor reprojection RMS [px], ``"degraded":
true`` is added while it is above ``tracking.max_anchor_px`` (`formctl.tracking.selfcheck`);
``sd`` is each position's standard uncertainty [m] (`formctl.tracking.floor.position_sd`).
A robot not seen in a frame is absent
from it (drive's staleness rule then stops the robots if it stays unseen), and so is one whose
fit is off (`MAX_REPROJ_PX`) or whose id is seen twice. The floor frame (camera pose, or floor
homography without a calibration) is re-fitted on every frame that shows ≥ 4 anchors and kept
otherwise.

``track.csv``, one row per robot seen per frame: ``t`` (capture, epoch s), ``frame``,
``frame_time`` (s in the stream), ``id``, ``x``, ``y`` [m], ``theta`` [rad], ``reproj_px``
(RMS of the fitted marker square against the detected corners), ``latency_s`` (capture → sent),
``sd`` [m], ``anchor_px`` and ``floor_mm`` (the frame's floor fit: anchors' reprojection RMS
[px], their RMS error on the floor [mm]), ``flag`` (empty, ``degraded`` or ``predicted``).
"""

from __future__ import annotations

import csv
import ipaddress
import json
import socket
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any
from urllib.parse import urlsplit

import numpy as np

from formctl.backends.epuck.auth import Signer
from formctl.errors import InputError, RunError
from formctl.scenario import Scenario
from formctl.tracking.camera import Calibration, read_calibration
from formctl.tracking.filter import PoseFilter
from formctl.tracking.floor import (
    MIN_ANCHORS,
    Anchors,
    FloorFix,
    RobotFixes,
    locate_floor,
    robot_poses,
)
from formctl.tracking.frames import Frame
from formctl.tracking.markers import MarkerDetector, dictionary_size
from formctl.tracking.selfcheck import FloorWatch, radial_spread

MAX_REPROJ_PX = 1.5
"""A robot marker whose detected corners sit farther than this (RMS, px) from the fitted flat
square at the marker height is not sent: a wrong pose steers a robot, a missing one stops it
(drive's staleness rule). Well-fitted markers sit at 0.03-0.15 px on the synthetic frames; a
marker of another size or height, bent, or half-covered but still decoded does not."""

LOG_COLUMNS = [
    "t",
    "frame",
    "frame_time",
    "id",
    "x",
    "y",
    "theta",
    "reproj_px",
    "latency_s",
    "sd",
    "anchor_px",
    "floor_mm",
    "flag",
]


@dataclass
class TrackerSetup:
    """Everything the tracker needs: intrinsics (None: the floor homography, markers at
    height 0), anchors, robot marker ids, size and height [m], the anchors' reprojection RMS
    limit [px]."""

    calibration: Calibration | None
    anchors: Anchors
    robot_ids: list[int]
    marker_size: float
    marker_height: float
    dictionary: str
    rate: float | None = None
    max_anchor_px: float = 1.0
    predict_frames: int = 3
    camera_position: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        """`InputError` for geometry the floor homography cannot map."""
        h = self.marker_height
        if self.calibration is None and h and self.camera_position is None:
            raise InputError(
                f"tracking.marker_height {h:g}: markers above the floor need a "
                "calibration (--calibration FILE or tracking.calibration, from `formctl track "
                "calibrate`) or, for the floor homography, tracking.camera_position: the "
                "camera's optical centre [x, y, z] m, measured"
            )
        if self.calibration is None and self.camera_position is not None:
            z = self.camera_position[2]
            if not z > 2 * h:
                raise InputError(
                    f"tracking.camera_position: height {z:g} m, expected the camera above the "
                    "floor and well above the markers"
                )

    @classmethod
    def from_scenario(cls, s: Scenario, calibration: str | None = None) -> TrackerSetup:
        """From the scenario's ``tracking:`` section and robots; ``calibration`` overrides the
        file named there. `InputError` for what cannot work (too few anchors, clashing ids)."""
        tr = s.tracking
        if len(tr.anchors) < MIN_ANCHORS:
            raise InputError(
                f"tracking.anchors: {len(tr.anchors)} anchors, need at least {MIN_ANCHORS} at "
                "measured floor positions, e.g. [{id: 46, position: [0, 0]}, …]"
            )
        robot_ids = [
            i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
            for i in range(s.formation.robots)
        ]
        anchor_ids = [a.id for a in tr.anchors]
        clash = sorted(set(robot_ids) & set(anchor_ids))
        if clash:
            raise InputError(f"tracking: marker ids {clash} are both a robot's and an anchor's")
        if len(set(robot_ids)) != len(robot_ids):
            raise InputError(f"robots: tracker ids must be distinct, got {robot_ids}")
        size = dictionary_size(tr.dictionary)
        beyond = [i for i in robot_ids + anchor_ids if not 0 <= i < size]
        if beyond:
            raise InputError(f"tracking: ids {beyond} are not in {tr.dictionary} (0-{size - 1})")
        path = calibration or tr.calibration
        if path is not None and tr.marker_height is None:
            raise InputError(
                "tracking.marker_height: required with a calibration, the height of the robot "
                "markers above the floor [m] (an e-puck2's top ~0.05; 0 for markers on the floor)"
            )
        return cls(
            read_calibration(path) if path is not None else None,
            Anchors.from_config(tr.anchors, tr.anchor_size or tr.marker_size),
            robot_ids,
            tr.marker_size,
            tr.marker_height or 0.0,
            tr.dictionary,
            tr.rate,
            tr.max_anchor_px,
            tr.predict_frames,
            tr.camera_position,
        )


@dataclass
class TrackedFrame:
    """One processed frame: its `Frame`, the robots found, the floor fix used, a problem (one
    line) and its kind: corrupt | no-floor | no-robot | repeated | rejected; degraded: the
    floor fix is above ``max_anchor_px``; notes: what the self-check says once (one line each)."""

    frame: Frame
    robots: RobotFixes
    floor: FloorFix | None
    problem: str | None = None
    kind: str | None = None
    degraded: bool = False
    notes: list[str] = field(default_factory=list)


class Tracker:
    """Frame → `TrackedFrame` (stateful: keeps the last floor fix)."""

    def __init__(self, setup: TrackerSetup) -> None:
        self.setup = setup
        self.detector = MarkerDetector(setup.dictionary)
        self.floor: FloorFix | None = None
        self._robots = set(setup.robot_ids)
        self._checked = False
        self.watch = FloorWatch(setup.max_anchor_px)
        self.filter = (
            PoseFilter(setup.marker_size, setup.predict_frames) if setup.predict_frames else None
        )

    def process(self, frame: Frame) -> TrackedFrame:
        empty = RobotFixes(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0))
        if frame.gray is None:
            why = f"frame {frame.index}: corrupt, skipped ({frame.problem})"
            return TrackedFrame(frame, empty, self.floor, why, "corrupt")
        if not self._checked and self.setup.calibration is not None:
            h, w = frame.gray.shape
            self.setup.calibration.check_frame(w, h, f"frame {frame.index}")
        self._checked = True
        det = self.detector.detect(frame.gray)
        s = self.setup
        fix = locate_floor(det, s.anchors, s.calibration, s.camera_position)
        notes = []
        if fix is not None:
            h, w = frame.gray.shape
            spread = None if self.watch.started else radial_spread(fix, self.setup.anchors, w, h)
            notes = self.watch.check(fix, frame.index, spread)
            self.floor = fix
        if self.floor is None:
            seen = len(set(det.ids.tolist()) & set(self.setup.anchors.ids))
            return TrackedFrame(
                frame,
                empty,
                None,
                f"frame {frame.index}: no floor frame yet, "
                f"{seen} of the ≥ {MIN_ANCHORS} anchors needed are in view",
                "no-floor",
            )
        fixes = robot_poses(
            det.select(self._robots), self.floor, s.calibration, s.marker_size, s.marker_height
        )
        good = fixes.reproj_px <= MAX_REPROJ_PX
        problems = [f"id {i} seen twice, ignored" for i in det.repeated() if i in self._robots]
        kind = "repeated" if problems else None
        problems += [
            f"id {i} rejected, its corners are {e:.1f} px off a flat {s.marker_size * 100:g} cm "
            f"square at {s.marker_height * 100:g} cm"
            for i, e in zip(fixes.ids[~good].tolist(), fixes.reproj_px[~good], strict=True)
        ]
        kind = kind or ("rejected" if not good.all() else None)
        fixes = fixes.take(good)
        if not len(fixes.ids) and not problems:
            problems, kind = ["no robot marker seen"], "no-robot"
        if self.filter is not None:  # the robots missed lately, predicted
            fixes = self.filter.step(frame.stream_t, fixes)
        problem = f"frame {frame.index}: {'; '.join(problems)}" if problems else None
        return TrackedFrame(frame, fixes, self.floor, problem, kind, self.watch.degraded, notes)


def datagram(tf: TrackedFrame) -> bytes | None:
    """The batch-form JSON message of a frame's robots (None when no robot was seen)."""
    if len(tf.robots.ids) == 0:
        return None
    robots = [
        {
            "id": int(i),
            "x": round(float(p[0]), 6),
            "y": round(float(p[1]), 6),
            "theta": round(float(p[2]), 6),
            "sd": round(float(sd), 6),
            **({"predicted": True} if pred else {}),
        }
        for i, p, sd, pred in zip(
            tf.robots.ids, tf.robots.poses, tf.robots.sd, tf.robots.predicted, strict=True
        )
    ]
    msg: dict[str, Any] = {"t": round(tf.frame.t, 6), "src": "camera", "robots": robots}
    if tf.floor is not None:
        msg["anchor_px"] = round(tf.floor.rms_px, 4)
    if tf.degraded:
        msg["degraded"] = True
    return json.dumps(msg).encode()


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


class UdpSender:
    """Sends datagrams to ``udp://HOST:PORT``; a host off this machine needs ``allow_remote``
    (poses steer robots: a typo in an address must not feed another lab's robots). With a pose
    ``key`` each message is signed (`formctl.backends.epuck.auth.Signer`, ``"src": "camera"``),
    as `formctl drive` requires when it has the key too."""

    def __init__(self, spec: str, allow_remote: bool = False, key: bytes | None = None) -> None:
        parts = urlsplit(spec)
        try:
            port = parts.port
        except ValueError:
            port = None
        if (
            parts.scheme != "udp"
            or port is None
            or not parts.hostname
            or parts.path not in ("", "/")
        ):
            raise InputError(f"--send {spec}: expected udp://HOST:PORT, e.g. udp://127.0.0.1:5005")
        host = parts.hostname
        if not _is_loopback(host) and not allow_remote:
            raise InputError(
                f"--send {spec}: {host} is not this machine; add --allow-remote to send poses "
                "over the network"
            )
        self.spec = spec
        self.address = (host, port)
        self.sent = 0
        self.failed = 0
        self.signer = Signer(key, "camera") if key is not None else None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, data: bytes) -> None:
        """Send the pose message ``data`` (a JSON object), signed when there is a key."""
        if self.signer is not None:
            data = self.signer.sign_json(data)
        try:
            self._sock.sendto(data, self.address)
            self.sent += 1
        except OSError:  # nobody listening yet (ICMP refused), a full buffer: a lost datagram
            self.failed += 1

    def close(self) -> None:
        self._sock.close()


class TrackLog:
    """``track.csv``, written row by row and flushed every frame (a log survives a crash). The
    file is created at the first frame tracked, so a run refused up front leaves none; a file
    that exists then is left as it is (RunError) unless ``replace``."""

    def __init__(self, path: str | Path, replace: bool = False) -> None:
        self.path = Path(path)
        self.replace = replace
        self._file: IO[str] | None = None

    def _open(self) -> Any:
        try:
            mode = "w" if self.replace else "x"
            self._file = open(self.path, mode, newline="", encoding="utf-8")  # noqa: SIM115
        except FileExistsError:
            raise RunError(f"{self.path}: exists; not replaced (--force replaces it)") from None
        except OSError as exc:
            raise RunError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        out = csv.writer(self._file)
        out.writerow(LOG_COLUMNS)
        return out

    def write(self, tf: TrackedFrame, latency: float) -> None:
        """The rows of one tracked frame."""
        out = self._open() if self._file is None else csv.writer(self._file)
        f, r = tf.frame, tf.robots
        anchor_px = f"{tf.floor.rms_px:.4f}" if tf.floor is not None else ""
        floor_mm = f"{tf.floor.floor_mm:.3f}" if tf.floor is not None else ""
        for i, p, e, sd, pred in zip(r.ids, r.poses, r.reproj_px, r.sd, r.predicted, strict=True):
            flag = "predicted" if pred else ("degraded" if tf.degraded else "")
            out.writerow(
                [
                    f"{f.t:.6f}",
                    f.index,
                    f"{f.stream_t:.6f}",
                    int(i),
                    f"{p[0]:.6f}",
                    f"{p[1]:.6f}",
                    f"{p[2]:.6f}",
                    "" if pred else f"{e:.4f}",
                    f"{latency:.6f}",
                    f"{sd:.6f}",
                    anchor_px,
                    floor_mm,
                    flag,
                ]
            )
        assert self._file is not None
        self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


@dataclass
class TrackStats:
    """What a run of the loop did: frames read and processed, poses sent (measured, and
    predicted through a missed detection), latency per frame with poses [s], frames per problem
    kind (`TrackedFrame.kind`), frames whose poses were marked degraded."""

    frames: int = 0
    processed: int = 0
    poses: int = 0
    predicted: int = 0
    degraded: int = 0
    latency: list[float] = field(default_factory=list)
    problems: dict[str, int] = field(default_factory=dict)


def run_tracker(
    frames: Iterable[Frame],
    tracker: Tracker,
    send: Callable[[bytes], None] | None,
    log: TrackLog | None,
    *,
    rate: float | None = None,
    pace: float | None = None,
    stop: Callable[[], object] | None = None,
    on_frame: Callable[[TrackedFrame], None] | None = None,
    duration: float | None = None,
) -> TrackStats:
    """Track every frame (at most ``rate`` per second of stream time) until ``duration`` [s]
    of stream time; ``pace``: play a recorded stream at this many frames per second of wall
    time (None: as fast as it decodes), each frame captured at its scheduled time (start +
    index / pace: ``t`` and the latency count from it)."""
    stats = TrackStats()
    next_t = -np.inf
    start, start_t = time.monotonic(), time.time()
    for frame in frames:
        if duration is not None and frame.stream_t >= duration - 1e-9:
            break
        stats.frames += 1
        if stop is not None and stop():
            break
        if pace:
            due = frame.index / pace
            wait = start + due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            frame.mono, frame.t = start + due, start_t + due
        if rate is not None:
            if frame.stream_t < next_t - 1e-6:
                continue
            next_t = max(next_t, frame.stream_t) + 1.0 / rate
        tf = tracker.process(frame)
        stats.processed += 1
        if tf.kind is not None:
            stats.problems[tf.kind] = stats.problems.get(tf.kind, 0) + 1
        data = datagram(tf)
        if data is not None and send is not None:
            send(data)
        latency = time.monotonic() - frame.mono
        if len(tf.robots.ids):
            n_pred = int(tf.robots.predicted.sum())
            stats.poses += len(tf.robots.ids) - n_pred
            stats.predicted += n_pred
            stats.degraded += tf.degraded
            stats.latency.append(latency)
        if log is not None:
            log.write(tf, latency)
        if on_frame is not None:
            on_frame(tf)
    return stats
