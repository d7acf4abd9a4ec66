"""MCAP for Foxglove: the run as a 3D scene, poses and plot topics, with Foxglove's own schemas.

Topics (``<v>`` is a variant, ``adaptive`` or ``baseline``; i a robot index; one message per
tick of that variant on every per-tick topic, log time = the run's start + its clock t, Unix
time [ns], `formctl.results.export.scene`):

==============================  ========================  ==========================================
topic                           schema (encoding)         content
==============================  ========================  ==========================================
``/path``                       foxglove.SceneUpdate      the prescribed path, once at t = 0
``/tf``                         foxglove.FrameTransforms  frame ``<v>/robot<i>`` of each robot in
                                                          ``world``, one message per variant
``/<v>/scene``                  foxglove.SceneUpdate      bodies, headings, references, links
``/<v>/robot<i>/pose``          foxglove.PoseInFrame      true pose (x, y, ψ) in ``world``
``/<v>/robot<i>/reference``     foxglove.PoseInFrame      reference (x_ref, y_ref, ψ_ref)
``/<v>/robot<i>/signals``       formctl.Signals (json)    errors, u, Θ, m, F_ψ, ψ̇ (scene.SIGNALS)
==============================  ========================  ==========================================

The schemas of the foxglove types are the protobuf descriptors foxglove-sdk ships, so Foxglove
opens the file with no set-up. The bytes depend only on the folder: its start time is the one
the folder records (`formctl.results.export.run_data.RunData.epoch0`), never the clock's.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from formctl.loop.recorder import COLUMNS
from formctl.results.export import scene
from formctl.results.export.run_data import RunData
from formctl.trajectory import dense_points

PROFILE = ""  # not a ROS profile: Foxglove's well-known schemas
LIBRARY = "formctl"


def topics(data: RunData) -> dict[str, str]:
    """Every topic of the export → its schema name (what a reader should find)."""
    out = {"/path": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransforms"}
    for v in data.variants:
        out[f"/{v.name}/scene"] = "foxglove.SceneUpdate"
        for i in range(v.robots):
            out[f"/{v.name}/robot{i}/pose"] = "foxglove.PoseInFrame"
            out[f"/{v.name}/robot{i}/reference"] = "foxglove.PoseInFrame"
            out[f"/{v.name}/robot{i}/signals"] = "formctl.Signals"
    return out


def write_mcap(
    data: RunData, f: IO[bytes], progress: Callable[[int, int], None] | None = None
) -> dict[str, int]:
    """Write the MCAP file to ``f``; returns the message count per topic. ``progress(done,
    total)`` after each tick of each variant."""
    from foxglove import messages as fm

    w = Writer(f, compression=CompressionType.ZSTD)
    w.start(profile=PROFILE, library=LIBRARY)
    schema_ids: dict[str, int] = {}
    for cls in (fm.SceneUpdate, fm.FrameTransforms, fm.PoseInFrame):
        s = cls.get_schema()
        schema_ids[s.name] = w.register_schema(s.name, s.encoding, s.data)
    sig = json.dumps(scene.signals_schema()).encode()
    schema_ids["formctl.Signals"] = w.register_schema("formctl.Signals", "jsonschema", sig)
    channels: dict[str, int] = {}
    for topic, name in topics(data).items():
        encoding = "json" if name == "formctl.Signals" else "protobuf"
        channels[topic] = w.register_channel(topic, encoding, schema_ids[name])
    counts = dict.fromkeys(channels, 0)

    start = scene.start_ns(data.epoch0 or 0.0)

    def put(topic: str, ns: int, payload: bytes) -> None:
        w.add_message(channels[topic], log_time=ns, data=payload, publish_time=ns, sequence=0)
        counts[topic] += 1

    path = dense_points(data.scenario.trajectory)[::10]
    put("/path", start, scene.path_scene(path, start).encode())
    ix, iy, ip = (COLUMNS.index(c) for c in ("x", "y", "psi"))
    rx, ry, rp = (COLUMNS.index(c) for c in ("x_ref", "y_ref", "psi_ref"))
    total, done = sum(len(v.t) for v in data.variants), 0
    for v in data.variants:
        for k, t in enumerate(v.t):
            done += 1
            if progress is not None and done % 100 == 0:
                progress(done, total)
            row = v.values[k]  # (N, C)
            ns = start + scene.nanoseconds(t)
            poses = row[:, [ix, iy, ip]]
            put("/tf", ns, scene.frame_transforms(v.name, ns, poses).encode())
            put(
                f"/{v.name}/scene",
                ns,
                scene.tick_scene(v.name, ns, poses, row[:, [rx, ry]]).encode(),
            )
            for i in range(v.robots):
                r = row[i]
                base = f"/{v.name}/robot{i}"
                put(f"{base}/pose", ns, scene.pose_in_frame(ns, r[ix], r[iy], r[ip]).encode())
                put(f"{base}/reference", ns, scene.pose_in_frame(ns, r[rx], r[ry], r[rp]).encode())
                msg: dict[str, Any] = scene.signals(t, r, COLUMNS)
                put(f"{base}/signals", ns, json.dumps(msg, allow_nan=False).encode())
    if progress is not None:
        progress(total, total)
    w.finish()
    return counts
