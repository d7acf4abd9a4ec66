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
from typing import IO

import numpy as np

from formctl.errors import InputError
from formctl.loop.columns import COLUMNS
from formctl.results.export import scene, scene_columns
from formctl.results.export.mcap_chunks import MESSAGE_HEADER, ChunkedMcap
from formctl.results.export.run_data import RunData, VariantSeries
from formctl.results.export.wire import Column, cat, const, fixed, flatten
from formctl.trajectory import dense_points

PROFILE = ""  # not a ROS profile: Foxglove's well-known schemas
LIBRARY = "formctl"
#: ticks encoded at once (bounds the memory of a long run's export to tens of MB)
BLOCK_TICKS = 2000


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


def _record(channel: int, ns: np.ndarray, payload: Column) -> Column:
    """MCAP Message records of one channel, one per row (sequence 0, publish time = log time)."""
    rows = payload.rows
    return cat(
        const(bytes([0x05]), rows),
        fixed(MESSAGE_HEADER.size - 9 + payload.lengths, "<u8", rows),
        fixed(channel, "<u2", rows),
        fixed(0, "<u4", rows),
        fixed(ns, "<u8", rows),
        fixed(ns, "<u8", rows),
        payload,
    )


def _block(
    v: VariantSeries, ticks: slice, start: int, channels: dict[str, int]
) -> tuple[bytes, np.ndarray, np.ndarray, np.ndarray]:
    """The messages of ticks of variant v in file order: records, channel ids (M,), log times
    (M,) [ns], record sizes (M,) [bytes] (per tick: /tf, the scene, then per robot its pose,
    reference and signals)."""
    t, values = v.t[ticks], v.values[ticks]
    ns = start + np.rint(t * 1e9).astype(np.int64)
    col = {c: COLUMNS.index(c) for c in ("x", "y", "psi", "x_ref", "y_ref", "psi_ref")}
    poses = values[:, :, [col["x"], col["y"], col["psi"]]]
    refs = values[:, :, [col["x_ref"], col["y_ref"]]]
    parts = [
        ("/tf", scene_columns.frame_transforms(v.name, ns, poses)),
        (f"/{v.name}/scene", scene_columns.tick_scene(v.name, ns, poses, refs)),
    ]
    for i in range(v.robots):
        r, base = values[:, i], f"/{v.name}/robot{i}"
        pose = (r[:, col["x"]], r[:, col["y"]], r[:, col["psi"]])
        ref = (r[:, col["x_ref"]], r[:, col["y_ref"]], r[:, col["psi_ref"]])
        parts += [
            (f"{base}/pose", scene_columns.pose_in_frame(ns, *pose)),
            (f"{base}/reference", scene_columns.pose_in_frame(ns, *ref)),
            (f"{base}/signals", scene_columns.signals(t, r, COLUMNS)),
        ]
    ids = np.array([channels[topic] for topic, _ in parts], np.int64)
    records, _ = flatten(cat(*(_record(channels[topic], ns, p) for topic, p in parts)))
    sizes = np.column_stack([MESSAGE_HEADER.size + p.lengths for _, p in parts])
    rows = len(ns)
    return records, np.tile(ids, rows), np.repeat(ns, len(parts)), sizes.ravel()


def write_mcap(
    data: RunData, f: IO[bytes], progress: Callable[[int, int], None] | None = None
) -> dict[str, int]:
    """Write the MCAP file to ``f``; returns the message count per topic. ``progress(done,
    total)`` after each block of ticks of each variant."""
    from foxglove import messages as fm

    start = scene.start_ns(data.epoch0 or 0.0)
    first = min((float(v.t[0]) for v in data.variants if len(v.t)), default=0.0)
    if start + scene.nanoseconds(first) < 0:
        raise InputError(f"{data.folder}: a tick at t = {first:g} s falls before 1970 (Unix time)")
    w = ChunkedMcap(f, profile=PROFILE, library=LIBRARY)
    schema_ids: dict[str, int] = {}
    for cls in (fm.SceneUpdate, fm.FrameTransforms, fm.PoseInFrame):
        s = cls.get_schema()
        schema_ids[s.name] = w.schema(s.name, s.encoding, s.data)
    sig = json.dumps(scene.signals_schema()).encode()
    schema_ids["formctl.Signals"] = w.schema("formctl.Signals", "jsonschema", sig)
    channels: dict[str, int] = {}
    for topic, name in topics(data).items():
        encoding = "json" if name == "formctl.Signals" else "protobuf"
        channels[topic] = w.channel(topic, encoding, schema_ids[name])
    counts = dict.fromkeys(channels, 0)

    path = scene.path_scene(dense_points(data.scenario.trajectory)[::10], start).encode()
    head = MESSAGE_HEADER.pack(5, 22 + len(path), channels["/path"], 0, start, start)
    w.add(
        head + path,
        np.array([channels["/path"]]),
        np.array([start]),
        np.array([len(head) + len(path)]),
    )
    counts["/path"] += 1
    total, done = sum(len(v.t) for v in data.variants), 0
    for v in data.variants:
        for k in range(0, len(v.t), BLOCK_TICKS):
            ticks = slice(k, min(k + BLOCK_TICKS, len(v.t)))
            records, ids, ns, sizes = _block(v, ticks, start, channels)
            w.add(records, ids, ns, sizes)
            done += ticks.stop - ticks.start
            if progress is not None:
                progress(done, total)
        rows = len(v.t)
        for topic in topics(data):
            if topic == "/tf" or topic.startswith(f"/{v.name}/"):
                counts[topic] += rows
    if progress is not None:
        progress(total, total)
    w.finish()
    return counts
