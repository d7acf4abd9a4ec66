"""Where the tracker's poses go: a datagram in the UDP pose format per frame, its sender, and
``track.csv``.

A datagram per frame, in the batch form `formctl.backends.epuck.trackers.parse_message` reads::

    {"t": 1718000000.123, "src": "camera", "anchor_px": 0.12,
     "robots": [{"id": 1, "x": 0.412, "y": -0.075, "theta": 1.571, "sd": 0.0003}, …]}

``t`` is the capture time of the frame (epoch seconds); ``src`` says the poses are measured by
a camera (readers ignore keys they do not know; a results folder can say what its metrics were
measured on); ``anchor_px`` is the floor frame's anchor reprojection RMS [px], ``"degraded":
true`` is added while it is above ``tracking.max_anchor_px`` (`formctl.tracking.selfcheck`);
``sd`` is each position's standard uncertainty [m] (`formctl.tracking.floor.position_sd`).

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
from pathlib import Path
from typing import IO, Any
from urllib.parse import urlsplit

from formctl.backends.epuck.auth import Signer
from formctl.errors import InputError, RunError
from formctl.tracking.tracker import TrackedFrame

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
