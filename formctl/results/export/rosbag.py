"""rosbag2 with standard ROS 2 messages, written by `rosbags` (no ROS install needed).

Topics (``<v>`` a variant, i a robot; one message per tick of that variant on every per-tick
topic; bag time = the run's start + its clock t, Unix time [ns] (as the MCAP export,
`formctl.results.export.scene`), header stamps the same; frame ``world``):

* ``/path`` — ``nav_msgs/msg/Path``: the prescribed path, once at t = 0;
* ``/<v>/robot<i>/pose`` — ``geometry_msgs/msg/PoseStamped``: true pose (x, y, ψ about z);
* ``/<v>/robot<i>/reference`` — ``geometry_msgs/msg/PoseStamped``: x_ref, y_ref, ψ_ref;
* ``/<v>/robot<i>/<channel>`` — ``std_msgs/msg/Float64`` for each of `FLOATS`: the formation
  error and path deviation [m], Θ_v [m/s], Θ_ω [rad/s].

sqlite3 storage, bag format version 8 (``ros2 bag info``/``play`` on Iron and later; Humble
reads it with rosbags' converter). `formctl evaluate` reads these bags back.

The per-tick messages are CDR of a fixed layout (`POSE_CDR`, `FLOAT_CDR`: little-endian, as
rosbags serializes on a little-endian machine; the frame id always ``world``), so blocks of
`BLOCK_TICKS` ticks are assembled as numpy arrays and inserted into the bag's database with one
``executemany`` each (`_insert`); the path goes through rosbags' serializer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.errors import InputError
from formctl.loop.columns import COLUMNS
from formctl.results.export.run_data import RunData, VariantSeries
from formctl.results.export.scene import FRAME, heading_zw, start_ns
from formctl.trajectory import dense_points

Array = NDArray[Any]

FLOATS = ("formation_error", "path_deviation", "theta_v", "theta_omega")
POSE = "geometry_msgs/msg/PoseStamped"
PATH = "nav_msgs/msg/Path"
FLOAT = "std_msgs/msg/Float64"
#: CDR of a PoseStamped in ``world``: encapsulation (little endian), stamp, frame id, padding
#: to 8 bytes, position x, y, z and orientation x, y, z, w [m, quaternion]
POSE_CDR = np.dtype(
    [
        ("cdr", "<u4"),
        ("sec", "<i4"),
        ("nanosec", "<u4"),
        ("frame", "S10"),
        ("pad", "S6"),
        ("pose", "<f8", (7,)),
    ]
)
#: CDR of a Float64: encapsulation, value
FLOAT_CDR = np.dtype([("cdr", "<u4"), ("data", "<f8")], align=False)
#: ticks assembled at once (bounds the memory of a long run's export to tens of MB)
BLOCK_TICKS = 5000
_LITTLE_ENDIAN = 0x0100  # bytes 00 01 00 00
_FRAME = len(FRAME + "\0").to_bytes(4, "little") + (FRAME + "\0").encode()


def typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def topics(data: RunData) -> dict[str, str]:
    """Every topic of the bag → its message type."""
    out = {"/path": PATH}
    for v in data.variants:
        for i in range(v.robots):
            out[f"/{v.name}/robot{i}/pose"] = POSE
            out[f"/{v.name}/robot{i}/reference"] = POSE
            for c in FLOATS:
                out[f"/{v.name}/robot{i}/{c}"] = FLOAT
    return out


class _Messages:
    """Builders of the few message types, from one typestore."""

    def __init__(self, store: Any):
        T = store.types
        self.store = store
        self.Time, self.Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
        self.Pose, self.PoseStamped = T["geometry_msgs/msg/Pose"], T[POSE]
        self.Point, self.Quat = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
        self.Path, self.Float64 = T[PATH], T[FLOAT]

    def header(self, ns: int) -> Any:
        """A header in ``world`` at Unix time ns [ns]."""
        return self.Header(stamp=self.Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=FRAME)

    def pose(self, ns: int, x: float, y: float, psi: float) -> Any:
        q = self.Quat(x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2))
        p = self.Pose(position=self.Point(x=float(x), y=float(y), z=0.0), orientation=q)
        return self.PoseStamped(header=self.header(ns), pose=p)

    def cdr(self, msg: Any, kind: str) -> bytes:
        return bytes(self.store.serialize_cdr(msg, kind))


def _pose_cdr(ns: Array, x: Array, y: Array, psi: Array) -> Array:
    """PoseStamped CDR (T,) `POSE_CDR` at Unix times ns (T,) [ns], x, y [m], heading ψ [rad]."""
    sec = ns // 1_000_000_000
    out = np.zeros(len(ns), POSE_CDR)
    out["cdr"], out["sec"], out["nanosec"] = _LITTLE_ENDIAN, sec, ns % 1_000_000_000
    out["frame"] = _FRAME
    qz, qw = heading_zw(psi)
    out["pose"][:, 0], out["pose"][:, 1], out["pose"][:, 5], out["pose"][:, 6] = x, y, qz, qw
    return out


def _insert(w: Any, topic_ids: list[int], stamps: list[int], payloads: list[bytes]) -> None:
    """Messages into the bag of ``w`` (a rosbags sqlite3 ``Writer``) in the order given: topic
    ids, stamps [ns], CDR, as ``Writer.write`` would insert them one by one.

    ``Writer.write`` costs about 5 µs a message (a search of its connection list, then one
    ``INSERT``): 1.0–1.3 s for a 60 s column3 run's 216,000 per-tick messages with their CDR
    ready; one ``executemany`` of the same statement takes 0.5–0.6 s, the same rows in the same
    order, the same database bytes. It relies on rosbags' sqlite3 writer keeping its cursor as
    ``storage.cursor``, its messages table ``messages(topic_id, timestamp, data)`` and its counts
    and time range in ``counts``, ``min_timestamp``, ``max_timestamp`` (for ``metadata.yaml``);
    another layout breaks it, and ``tests/results/test_export_bytes.py`` (a bag written through
    ``Writer.write`` too) says so."""
    w.storage.cursor.executemany(
        "INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)",
        zip(topic_ids, stamps, payloads, strict=True),
    )
    ids, n = np.unique(np.asarray(topic_ids), return_counts=True)
    for i, k in zip(ids.tolist(), n.tolist(), strict=True):
        w.counts[i] += k
    if stamps:
        w.min_timestamp = min(w.min_timestamp, min(stamps))
        w.max_timestamp = max(w.max_timestamp, max(stamps))


def _block(
    v: VariantSeries, ticks: slice, start: int, ids: dict[str, int]
) -> tuple[list[int], list[int], list[bytes]]:
    """The messages of ticks of variant v in bag order (per tick, per robot: pose, reference,
    `FLOATS`): topic ids, stamps [ns], CDR."""
    t, values = v.t[ticks], v.values[ticks]
    T, N = len(t), v.robots
    ns = start + np.rint(t * 1e9).astype(np.int64)
    per = 2 + len(FLOATS)
    payloads: list[bytes] = [b""] * (T * N * per)
    c = {name: COLUMNS.index(name) for name in ("x", "y", "psi", "x_ref", "y_ref", "psi_ref")}
    topics_ = []
    for i in range(N):
        r, base = values[:, i], f"/{v.name}/robot{i}"
        for k, (x, y, psi, name) in enumerate(
            (("x", "y", "psi", "pose"), ("x_ref", "y_ref", "psi_ref", "reference"))
        ):
            b = _pose_cdr(ns, r[:, c[x]], r[:, c[y]], r[:, c[psi]]).tobytes()
            size = POSE_CDR.itemsize
            payloads[i * per + k :: N * per] = [b[j : j + size] for j in range(0, len(b), size)]
            topics_.append(f"{base}/{name}")
        for k, name in enumerate(FLOATS):
            f = np.zeros(T, FLOAT_CDR)
            f["cdr"], f["data"] = _LITTLE_ENDIAN, r[:, COLUMNS.index(name)]
            b, size = f.tobytes(), FLOAT_CDR.itemsize
            payloads[i * per + 2 + k :: N * per] = [b[j : j + size] for j in range(0, len(b), size)]
            topics_.append(f"{base}/{name}")
    order = np.array([ids[t] for t in topics_], np.int64)
    return np.tile(order, T).tolist(), np.repeat(ns, N * per).tolist(), payloads


def write_rosbag2(
    data: RunData, target: Path, progress: Callable[[int, int], None] | None = None
) -> dict[str, int]:
    """Write the bag as the directory ``target`` (which must not exist); message counts.
    ``progress(done, total)`` after each block of ticks of each variant."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    start = start_ns(data.epoch0 or 0.0)
    for v in data.variants:
        last = (start + int(np.rint(v.t * 1e9).max())) // 1_000_000_000 if len(v.t) else 0
        if last >= 2**31:
            raise InputError(
                f"{data.folder}: a stamp of {last} s (Unix time) is beyond a ROS 2 stamp's "
                "int32 seconds"
            )
    m = _Messages(typestore())
    counts: dict[str, int] = {}
    with Writer(target, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {}
        for topic, kind in topics(data).items():
            conns[topic] = w.add_connection(topic, kind, typestore=m.store)
            counts[topic] = 0
        path = [m.pose(start, x, y, 0.0) for x, y in dense_points(data.scenario.trajectory)[::10]]
        w.write(conns["/path"], start, m.cdr(m.Path(header=m.header(start), poses=path), PATH))
        counts["/path"] += 1
        ids = {topic: c.id for topic, c in conns.items()}
        total, done = sum(len(v.t) for v in data.variants), 0
        for v in data.variants:
            for k in range(0, len(v.t), BLOCK_TICKS):
                ticks = slice(k, min(k + BLOCK_TICKS, len(v.t)))
                _insert(w, *_block(v, ticks, start, ids))
                done += ticks.stop - ticks.start
                if progress is not None:
                    progress(done, total)
            for topic in counts:
                if topic.startswith(f"/{v.name}/"):
                    counts[topic] += len(v.t)
    return counts
