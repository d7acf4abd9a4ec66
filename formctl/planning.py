"""Formation geometry and reference generation: the paper's ``/path_planning`` node.

The target point moves along the path at ``trajectory.speed``; it is the leader's (robot 0's)
reference. Each follower's reference x_ri is computed from the **leader's progress** along the
path — the arc length of the leader's measured position projected on the path — and the
arrangement, so the followers keep their places relative to the leader, not to a clock.

Arrangements are given as (forward, left) offsets per robot and are laid out in the path's
curvilinear frame at the leader's progress: robot i's reference lies at arc length
``s_leader + forward_i`` on the lane ``left_i`` metres to the left of the path. On straight
segments this is exactly the leader's frame; on curves it keeps every follower on a parallel lane
and a column exactly on the path, so curvature alone never shows up as formation error.

* ``column``: robot i at forward = −i·spacing (behind the leader, on the path);
* ``line``: robot i at left = −i·spacing (abreast, to the leader's right);
* ``wedge``: followers alternate left/right in a V of half-angle ``angle``, k-th pair at distance
  k·spacing from the leader;
* ``custom``: the offsets of the scenario, [forward, left] per follower.

Offsets of line and wedge are stored in units of spacing, so a batch may vary ``spacing``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.scenario import FormationConfig
from formctl.trajectory import PathTable

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


def formation_offsets(cfg: FormationConfig) -> Array:
    """(N, 2) offsets [forward, left] of every robot in the leader's frame [m]; row 0 is zeros."""
    n, s = cfg.robots, cfg.spacing
    i = np.arange(n, dtype=float)
    if cfg.kind == "column":
        return np.column_stack([-i * s, np.zeros(n)])
    if cfg.kind == "line":
        return np.column_stack([np.zeros(n), -i * s])
    if cfg.kind == "wedge":
        k = np.ceil(i / 2)
        side = np.where(i % 2 == 1, 1.0, -1.0)
        a = np.radians(cfg.angle)
        return np.column_stack([-k * s * np.cos(a), side * k * s * np.sin(a)])
    offsets = np.asarray(cfg.offsets, float).reshape(-1, 2)
    return np.vstack([np.zeros((1, 2)), offsets])


class References:
    """Reference states of all robots at one tick, rows of one (7, B, N) array.

    x, y [m]; vx, vy: reference velocity [m/s]; heading: path tangent of the lane [rad];
    rate: its time derivative [rad/s]; s: arc length of the reference on the path [m].
    """

    def __init__(self, data: Array):
        self.data = data

    x = property(lambda self: self.data[kernels.REF_X])
    y = property(lambda self: self.data[kernels.REF_Y])
    vx = property(lambda self: self.data[kernels.REF_VX])
    vy = property(lambda self: self.data[kernels.REF_VY])
    heading = property(lambda self: self.data[kernels.REF_HEADING])
    rate = property(lambda self: self.data[kernels.REF_RATE])
    s = property(lambda self: self.data[kernels.REF_S])


class Planner:
    """References for B groups of N robots on their (possibly per-variant) paths.

    paths: the stacked tables; path_index: (B,) path per variant; offsets: (B, N, 2) [m];
    speed: (B,) target speed [m/s]. The equations are in `formctl.kernels.plan_tick`.
    """

    def __init__(self, paths: PathTable, path_index: Array, offsets: Array, speed: Array):
        self.paths = paths
        self.path_index = np.asarray(path_index, np.intp)
        self.forward = np.ascontiguousarray(offsets[..., 0], dtype=float)
        self.left = np.ascontiguousarray(offsets[..., 1], dtype=float)
        self.speed = np.asarray(speed, float)
        self.length = paths.length[self.path_index]
        self.rows = paths.rows(self.path_index)
        self._path = paths.kernel_args()
        self.s_leader = np.zeros(len(self.path_index))

    def kernel_plan(self) -> kernels.PlanArrays:
        """The planner's arrays as `kernels.plan_tick` takes them (s_leader updated in place)."""
        return kernels.PlanArrays(
            self.rows, self.speed, self.length, self.forward, self.left, self.s_leader
        )

    def reset(self, leader_x: Array, leader_y: Array) -> None:
        """Start the leader's progress at its projection on the path (from s = 0)."""
        self.s_leader = np.zeros(len(self.path_index))
        lx, ly = np.ascontiguousarray(leader_x), np.ascontiguousarray(leader_y)
        for _ in range(4):
            kernels.project_leader(self._path, self.rows, lx, ly, self.s_leader)

    def plan(self, t: float, leader_x: Array, leader_y: Array) -> References:
        """Update the leader's progress from its measured position (B,) [m] and return every
        robot's reference at time t [s]."""
        ref = np.empty((7, *self.forward.shape))
        kernels.plan_tick(
            self._path,
            self.kernel_plan(),
            float(t),
            np.ascontiguousarray(leader_x),
            np.ascontiguousarray(leader_y),
            ref,
        )
        return References(ref)

    def at_start(self) -> References:
        """References at t = 0 with the leader's progress at 0 (initial poses)."""
        saved = self.s_leader
        self.s_leader = np.zeros(len(self.path_index))
        x, y, _, _ = self.paths.sample(np.zeros(len(self.path_index)), self.path_index)
        ref = self.plan(0.0, x, y)
        self.s_leader = saved
        return ref
