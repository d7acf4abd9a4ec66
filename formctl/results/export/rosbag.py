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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from formctl.loop.recorder import COLUMNS
from formctl.results.export.run_data import RunData
from formctl.results.export.scene import FRAME, nanoseconds, start_ns
from formctl.trajectory import dense_points

FLOATS = ("formation_error", "path_deviation", "theta_v", "theta_omega")
POSE = "geometry_msgs/msg/PoseStamped"
PATH = "nav_msgs/msg/Path"
FLOAT = "std_msgs/msg/Float64"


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


def write_rosbag2(
    data: RunData, target: Path, progress: Callable[[int, int], None] | None = None
) -> dict[str, int]:
    """Write the bag as the directory ``target`` (which must not exist); message counts.
    ``progress(done, total)`` after each tick of each variant."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    m = _Messages(typestore())
    counts: dict[str, int] = {}
    with Writer(target, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {}
        for topic, kind in topics(data).items():
            conns[topic] = w.add_connection(topic, kind, typestore=m.store)
            counts[topic] = 0

        def put(topic: str, ns: int, msg: Any) -> None:
            w.write(conns[topic], ns, m.cdr(msg, topics_kind[topic]))
            counts[topic] += 1

        topics_kind = topics(data)
        start = start_ns(data.epoch0 or 0.0)
        path = [m.pose(start, x, y, 0.0) for x, y in dense_points(data.scenario.trajectory)[::10]]
        put("/path", start, m.Path(header=m.header(start), poses=path))
        cols = {c: COLUMNS.index(c) for c in ("x", "y", "psi", "x_ref", "y_ref", "psi_ref")}
        floats = [(c, COLUMNS.index(c)) for c in FLOATS]
        total, done = sum(len(v.t) for v in data.variants), 0
        for v in data.variants:
            for k, t in enumerate(v.t):
                ns = start + nanoseconds(t)
                done += 1
                if progress is not None and done % 100 == 0:
                    progress(done, total)
                for i in range(v.robots):
                    r = v.values[k, i]
                    base = f"/{v.name}/robot{i}"
                    put(f"{base}/pose", ns, m.pose(ns, r[cols["x"]], r[cols["y"]], r[cols["psi"]]))
                    ref = m.pose(ns, r[cols["x_ref"]], r[cols["y_ref"]], r[cols["psi_ref"]])
                    put(f"{base}/reference", ns, ref)
                    for c, j in floats:
                        put(f"{base}/{c}", ns, m.Float64(data=float(r[j])))
        if progress is not None:
            progress(total, total)
    return counts
