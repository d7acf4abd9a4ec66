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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from formctl.scenario import FormationConfig
from formctl.trajectory import PathTable

Array = NDArray[np.float64]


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


@dataclass
class References:
    """Reference states of all robots at one tick; every array is (B, N).

    x, y [m]; vx, vy: reference velocity [m/s]; heading: path tangent of the lane [rad];
    rate: its time derivative [rad/s]; s: arc length of the reference on the path [m].
    """

    x: Array
    y: Array
    vx: Array
    vy: Array
    heading: Array
    rate: Array
    s: Array


class Planner:
    """References for B groups of N robots on their (possibly per-variant) paths.

    paths: the stacked tables; path_index: (B,) path per variant; offsets: (B, N, 2) [m];
    speed: (B,) target speed [m/s].
    """

    def __init__(self, paths: PathTable, path_index: Array, offsets: Array, speed: Array):
        self.paths = paths
        self.path_index = np.asarray(path_index, np.intp)
        b, n = offsets.shape[:2]
        self.forward = np.ascontiguousarray(offsets[..., 0])
        self.left = np.ascontiguousarray(offsets[..., 1])
        self._lanes = bool(np.any(self.left != 0.0))
        self.speed = np.asarray(speed, float)
        self.length = paths.length[self.path_index]
        self._rows = paths.rows(self.path_index)[:, None]  # (B, 1)
        self._rows0 = paths.rows(self.path_index)  # (B,)
        self._s = np.zeros((b, n))
        self.s_leader = np.zeros(b)

    def target(self, t: float) -> tuple[Array, Array]:
        """Arc length of the target point and its rate at time t [s]: ((B,), (B,))."""
        s = self.speed * t
        return np.minimum(s, self.length), self.speed * (s < self.length)

    def reset(self, s_leader: Array) -> None:
        self.s_leader = np.asarray(s_leader, float).copy()

    def leader_progress(self, x: Array, y: Array) -> Array:
        """Update and return the leader's progress (B,) [m] from its measured position (B,).

        One Newton step of the projection on the path from the previous tick's value: the
        leader moves a fraction of a millimetre per tick, well inside its convergence region.
        """
        q = self.paths.lookup(self.s_leader, self._rows0)
        h = q[:, 2]
        self.s_leader = self.s_leader + (x - q[:, 0]) * np.cos(h) + (y - q[:, 1]) * np.sin(h)
        return self.s_leader

    def references(self, t: float, s_leader: Array) -> References:
        """References of all robots at time t, given the leader's progress (B,) [m].

        The leader follows the target point; followers are placed from s_leader. The reference
        velocity uses the target's nominal progress rate (the leader's measured rate is noisy).
        """
        s_target, rate = self.target(t)
        s = self._s
        s[:, 0] = s_target
        s[:, 1:] = s_leader[:, None]
        s += self.forward
        q = self.paths.lookup(s, self._rows)
        x, y, h, k = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        c, sn = np.cos(h), np.sin(h)
        r = rate[:, None]
        if self._lanes:
            # Lane point: path point + left·normal; its speed along the lane is ṡ(1 − κ·left).
            left = self.left
            lane = r * (1.0 - k * left)
            return References(x - left * sn, y + left * c, lane * c, lane * sn, h, k * r, s.copy())
        return References(x, y, r * c, r * sn, h, k * r, s.copy())
