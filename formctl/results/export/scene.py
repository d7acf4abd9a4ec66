"""Foxglove messages of one tick: the robots, their references and the formation links as a 3D
scene, each robot's frame as a ``foxglove.FrameTransforms`` (``/tf``), each pose as a
``foxglove.PoseInFrame``, the error channels as plottable JSON.

Shared by the MCAP export and the live view (`formctl.live`), so a recording and a live session
show the same thing. Geometry: the plane z = 0 of frame ``world`` [m], in which the scene and
the poses are drawn; a robot is an e-puck-sized disc (`BODY_DIAMETER`) with an arrow along its
heading ψ; its reference a small sphere; links join neighbours i−1 → i. Robot i of variant v
has the frame ``v/robot<i>`` (`robot_frame`), child of ``world``: origin at the robot, x along
its heading, so Foxglove's 3D panel can follow a robot with no set-up.

Stamps are absolute: Unix time in nanoseconds, the run's start (`start_ns`, from its folder's
summary) plus the run's clock t (`nanoseconds`), so Foxglove shows the date of the run.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from foxglove import messages as fm
from numpy.typing import NDArray

from formctl.figures import palette

Array = NDArray[Any]
FRAME = "world"
BODY_DIAMETER = 0.074  # e-puck2 [m]
BODY_HEIGHT = 0.05  # [m]
#: The per-robot values of the plot topic (columns of timeseries.csv).
SIGNALS = (
    "formation_error",
    "path_deviation",
    "v",
    "omega",
    "theta_v",
    "theta_omega",
    "m_v",
    "m_omega",
    "F_psi",
    "psi_rate",
)


def nanoseconds(t: float) -> int:
    """Time t [s] from the run's start as integer nanoseconds (the MCAP/ROS clock)."""
    return int(round(t * 1e9))


def start_ns(epoch: float) -> int:
    """The Unix time [s] of a run's t = 0 as integer nanoseconds, to the microsecond (the
    resolution of a drive's ``epoch`` column); add `nanoseconds` of t for a tick's stamp."""
    return int(round(epoch * 1e6)) * 1000


def stamp(ns: int) -> fm.Timestamp:
    """A Unix time [ns] as a foxglove Timestamp."""
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def robot_frame(variant: str, i: int) -> str:
    """The frame id of robot i of a variant: ``adaptive/robot0``."""
    return f"{variant}/robot{i}"


def frame_transforms(variant: str, ns: int, poses: Array) -> fm.FrameTransforms:
    """The frames of a variant's robots at Unix time ns [ns] from their poses (N, 3) [m, m, rad]:
    `robot_frame` i at (x_i, y_i) in ``world``, turned by ψ_i about z; a robot whose pose is
    not known this tick (NaN) is left out, its frame stays where it was."""
    transforms = []
    for i in range(poses.shape[0]):
        x, y, psi = (float(v) for v in poses[i])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(psi)):
            continue
        transforms.append(
            fm.FrameTransform(
                timestamp=stamp(ns),
                parent_frame_id=FRAME,
                child_frame_id=robot_frame(variant, i),
                translation=fm.Vector3(x=x, y=y, z=0.0),
                rotation=heading(psi),
            )
        )
    return fm.FrameTransforms(transforms=transforms)


def color(i: int, alpha: float = 1.0) -> fm.Color:
    h = palette.series(i)
    r, g, b = (int(h[k : k + 2], 16) / 255 for k in (1, 3, 5))
    return fm.Color(r=r, g=g, b=b, a=alpha)


def heading(psi: float) -> fm.Quaternion:
    """The rotation by ψ [rad] about z."""
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2))


def heading_zw(psi: Array) -> tuple[Array, Array]:
    """z, w of `heading` at each ψ (T,) [rad], through math.sin and math.cos as `heading`
    computes them (numpy's vectorised sin and cos may round differently)."""
    half = [float(p) / 2 for p in np.asarray(psi, float)]
    return np.array([math.sin(h) for h in half]), np.array([math.cos(h) for h in half])


def pose(x: float, y: float, psi: float, z: float = 0.0) -> fm.Pose:
    """A planar pose: position (x, y, z) [m], heading ψ [rad] about z."""
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=heading(psi))


def pose_in_frame(ns: int, x: float, y: float, psi: float) -> fm.PoseInFrame:
    """A planar pose in ``world`` at Unix time ns [ns]."""
    return fm.PoseInFrame(timestamp=stamp(ns), frame_id=FRAME, pose=pose(x, y, psi))


def path_scene(path_xy: Array, ns: int) -> fm.SceneUpdate:
    """The prescribed path (P, 2) [m] as one grey line strip, at Unix time ns [ns]."""
    line = fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineStrip,
        pose=pose(0.0, 0.0, 0.0),
        thickness=0.01,
        points=[fm.Point3(x=float(x), y=float(y), z=0.0) for x, y in path_xy],
        color=fm.Color(r=0.6, g=0.6, b=0.6, a=1.0),
    )
    entity = fm.SceneEntity(timestamp=stamp(ns), frame_id=FRAME, id="path", lines=[line])
    return fm.SceneUpdate(entities=[entity])


def tick_scene(variant: str, ns: int, poses: Array, refs: Array) -> fm.SceneUpdate:
    """The group at Unix time ns [ns]: poses (N, 3) [m, m, rad], references refs (N, 2) [m]."""
    n = poses.shape[0]
    bodies, arrows, spheres = [], [], []
    for i in range(n):
        x, y, psi = (float(v) for v in poses[i])
        bodies.append(
            fm.CylinderPrimitive(
                pose=pose(x, y, psi, BODY_HEIGHT / 2),
                size=fm.Vector3(x=BODY_DIAMETER, y=BODY_DIAMETER, z=BODY_HEIGHT),
                bottom_scale=1.0,
                top_scale=1.0,
                color=color(i, 0.8),
            )
        )
        arrows.append(
            fm.ArrowPrimitive(
                pose=pose(x, y, psi, BODY_HEIGHT),
                shaft_length=0.05,
                shaft_diameter=0.008,
                head_length=0.02,
                head_diameter=0.02,
                color=color(i),
            )
        )
        spheres.append(
            fm.SpherePrimitive(
                pose=pose(float(refs[i, 0]), float(refs[i, 1]), 0.0, 0.005),
                size=fm.Vector3(x=0.02, y=0.02, z=0.02),
                color=color(i, 0.5),
            )
        )
    links = fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineList,
        pose=pose(0.0, 0.0, 0.0),
        thickness=0.004,
        points=[
            fm.Point3(x=float(poses[k, 0]), y=float(poses[k, 1]), z=BODY_HEIGHT)
            for i in range(1, n)
            for k in (i - 1, i)
        ],
        color=fm.Color(r=0.2, g=0.2, b=0.2, a=0.8),
    )
    entity = fm.SceneEntity(
        timestamp=stamp(ns),
        frame_id=FRAME,
        id=f"{variant}/group",
        cylinders=bodies,
        arrows=arrows,
        spheres=spheres,
        lines=[links] if n > 1 else [],
    )
    return fm.SceneUpdate(entities=[entity])


def signals_schema() -> dict[str, Any]:
    """JSON Schema of a robot's plot message: t [s] and the `SIGNALS` (null: not known)."""
    props: dict[str, Any] = {"t": {"type": "number"}}
    props.update({k: {"type": ["number", "null"]} for k in SIGNALS})
    return {"type": "object", "title": "formctl.Signals", "properties": props}


def signals(t: float, values: Array, columns: tuple[str, ...]) -> dict[str, float | None]:
    """One robot's plot message from its row ``values`` (C,) in ``columns`` order."""
    msg: dict[str, float | None] = {"t": float(t)}
    for k in SIGNALS:
        v = float(values[columns.index(k)])
        msg[k] = v if np.isfinite(v) else None
    return msg
