"""The Foxglove messages of `formctl.results.export.scene` for every tick of a variant at once,
as `formctl.results.export.wire.Column` rows (one protobuf or JSON payload per tick).

Each function gives, row for row, the bytes ``scene.<same name>(…).encode()`` gives for one
tick (``tests/results/test_export_columns.py`` holds them equal): the geometry, frames and
stamps of `formctl.results.export.scene`, with its constant parts (colours, sizes, frame
names) encoded once by foxglove's own classes. Rows: T ticks; stamps ns (T,) int64 Unix time
[ns]; poses (T, N, 3) [m, m, rad]; references (T, N, 2) [m]. ψ enters through math.sin and
math.cos (as in `scene.heading`), so no vectorised libm rounds differently.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from foxglove import messages as fm
from numpy.typing import NDArray

from formctl.results.export import scene
from formctl.results.export.wire import (
    Column,
    blobs,
    cat,
    const,
    double,
    key,
    message,
    string,
    varint,
    varint_bytes,
)

Array = NDArray[Any]


def _const_message(field: int, msg: Any, rows: int) -> Column:
    body = msg.encode()
    return const(key(field, 2) + varint_bytes(len(body)) + body, rows)


def timestamp(field: int, ns: Array) -> Column:
    """A ``google.protobuf.Timestamp`` field of Unix times ns (T,) [ns]."""
    ns = np.asarray(ns, np.int64)
    return message(field, varint(1, ns // 1_000_000_000), varint(2, ns % 1_000_000_000))


def pose(field: int, x: Array, y: Array, z: float, q: tuple[Array, Array] | None) -> Column:
    """A ``foxglove.Pose`` field: position (x, y, z) (T,) [m], rotation about z by its
    `scene.heading_zw` q (None: none)."""
    rows = len(x)
    qz, qw = q if q is not None else (np.zeros(rows), np.ones(rows))
    return message(
        field,
        message(1, double(1, x, rows), double(2, y, rows), double(3, z, rows)),
        message(2, double(3, qz, rows), double(4, qw, rows)),
    )


def pose_in_frame(ns: Array, x: Array, y: Array, psi: Array) -> Column:
    """`scene.pose_in_frame` of every tick: (T,) each."""
    return cat(
        timestamp(1, ns), string(2, scene.FRAME, len(ns)), pose(3, x, y, 0.0, scene.heading_zw(psi))
    )


def frame_transforms(variant: str, ns: Array, poses: Array) -> Column:
    """`scene.frame_transforms` of every tick: a robot's frame left out where its pose is not
    finite."""
    rows, n = poses.shape[:2]
    parts = []
    for i in range(n):
        x, y, psi = (poses[:, i, k] for k in range(3))
        known = np.asarray(np.isfinite(poses[:, i, :]).all(axis=1))
        qz, qw = scene.heading_zw(psi)
        transform = message(
            1,
            timestamp(1, ns),
            string(2, scene.FRAME, rows),
            string(3, scene.robot_frame(variant, i), rows),
            message(4, double(1, x, rows), double(2, y, rows)),
            message(5, double(3, qz, rows), double(4, qw, rows)),
        )
        parts.append(transform.where(known))
    return cat(*parts)


def tick_scene(variant: str, ns: Array, poses: Array, refs: Array) -> Column:
    """`scene.tick_scene` of every tick."""
    rows, n = poses.shape[:2]
    H, D = scene.BODY_HEIGHT, scene.BODY_DIAMETER
    arrows, spheres, bodies = [], [], []
    for i in range(n):
        x, y, psi = (poses[:, i, k] for k in range(3))
        q = scene.heading_zw(psi)
        arrow = fm.ArrowPrimitive(
            shaft_length=0.05,
            shaft_diameter=0.008,
            head_length=0.02,
            head_diameter=0.02,
            color=scene.color(i),
        )
        arrows.append(message(7, pose(1, x, y, H, q), const(arrow.encode(), rows)))
        sphere = fm.SpherePrimitive(
            size=fm.Vector3(x=0.02, y=0.02, z=0.02), color=scene.color(i, 0.5)
        )
        spheres.append(
            message(
                9, pose(1, refs[:, i, 0], refs[:, i, 1], 0.005, None), const(sphere.encode(), rows)
            )
        )
        cylinder = fm.CylinderPrimitive(
            size=fm.Vector3(x=D, y=D, z=H),
            bottom_scale=1.0,
            top_scale=1.0,
            color=scene.color(i, 0.8),
        )
        bodies.append(message(10, pose(1, x, y, H / 2, q), const(cylinder.encode(), rows)))
    lines = []
    if n > 1:
        points = [
            message(
                5,
                double(1, poses[:, k, 0], rows),
                double(2, poses[:, k, 1], rows),
                double(3, H, rows),
            )
            for i in range(1, n)
            for k in (i - 1, i)
        ]
        links = message(
            11,
            varint(1, np.full(rows, int(fm.LinePrimitiveLineType.LineList.value))),
            pose(2, np.zeros(rows), np.zeros(rows), 0.0, None),
            double(3, 0.004, rows),
            *points,
            _const_message(6, fm.Color(r=0.2, g=0.2, b=0.2, a=0.8), rows),
        )
        lines.append(links)
    entity = message(
        2,
        timestamp(1, ns),
        string(2, scene.FRAME, rows),
        string(3, f"{variant}/group", rows),
        *arrows,
        *spheres,
        *bodies,
        *lines,
    )
    return entity


def signals(t: Array, values: Array, columns: tuple[str, ...]) -> Column:
    """`scene.signals` as JSON (``json.dumps``' separators, null where not finite) of every tick:
    t (T,) [s], one robot's values (T, C) in ``columns`` order."""
    table = np.column_stack([t, values[:, [columns.index(k) for k in scene.SIGNALS]]])
    texts = repr(table.ravel().tolist())[1:-1].split(", ")  # float.__repr__, as json.dumps
    for j in np.flatnonzero(~np.isfinite(table.ravel())).tolist():
        texts[j] = "null"
    names = ("t", *scene.SIGNALS)
    template = "{" + ", ".join(f'"{k}": %s' for k in names) + "}"
    width = len(names)
    return blobs(
        [(template % tuple(texts[j : j + width])).encode() for j in range(0, len(texts), width)]
    )
