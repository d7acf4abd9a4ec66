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

    paths: the stacked tables; path_index: (B,) row per variant; offsets: (B, N, 2) [m];
    speed: (B,) target speed [m/s].
    """

    def __init__(self, paths: PathTable, path_index: Array, offsets: Array, speed: Array):
        self.paths = paths
        self.path_index = np.asarray(path_index, np.intp)
        self.forward = offsets[..., 0]
        self.left = offsets[..., 1]
        self.speed = np.asarray(speed, float)
        self.length = paths.length[self.path_index]
        self._pidx = self.path_index[:, None]
        self.s_leader = np.zeros(len(self.path_index))

    def target(self, t: float | Array) -> tuple[Array, Array]:
        """Arc length of the target point and its rate at time t [s]: ((B,), (B,))."""
        s = self.speed * t
        moving = s < self.length
        return np.minimum(s, self.length), np.where(moving, self.speed, 0.0)

    def leader_progress(self, x: Array, y: Array, t: float) -> Array:
        """Update and return the leader's progress (B,) [m] from its measured position (B,)."""
        guess = self.s_leader
        s, _ = self.paths.project(x, y, guess, self.path_index)
        self.s_leader = s
        return s

    def reset(self, s_leader: Array) -> None:
        self.s_leader = np.asarray(s_leader, float).copy()

    def references(self, t: float, s_leader: Array) -> References:
        """References of all robots at time t, given the leader's progress (B,) [m].

        The leader follows the target point; followers are placed from s_leader. The reference
        velocity uses the target's nominal progress rate (the leader's measured rate is noisy).
        """
        s_target, rate = self.target(t)
        base = np.concatenate([s_target[:, None], np.broadcast_to(s_leader[:, None],
                              (len(s_leader), self.forward.shape[1] - 1))], axis=1)
        s = base + self.forward
        x, y, h, k = self.paths.sample(s, self._pidx)
        c, sn = np.cos(h), np.sin(h)
        left = self.left
        # Lane point: path point + left·normal; its speed along the lane is ṡ(1 − κ·left).
        lane_speed = rate[:, None] * (1.0 - k * left)
        return References(
            x=x - left * sn,
            y=y + left * c,
            vx=lane_speed * c,
            vy=lane_speed * sn,
            heading=h,
            rate=k * rate[:, None],
            s=s,
        )
