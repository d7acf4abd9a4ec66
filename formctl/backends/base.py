"""The one interface every backend implements (simulator, serial robots).

The runner never knows which backend is behind it. The cycle is:

    obs = backend.reset()            # poses at t = 0
    while running:
        u = controller(obs)          # (B, N, 2): v [m/s], ω [rad/s], already saturated
        obs = backend.step(u)        # applies u for one control period, returns the next poses
    backend.close()                  # always stops the robots, also after an exception

``close`` must be safe to call more than once and on every exit path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray


@dataclass
class Observation:
    """What a backend reports at one control tick.

    t: time since reset [s] (for real robots the measured tick time).
    poses: (B, N, 3) measured poses [m, m, rad] (noisy in the simulator).
    fresh: (B, N) bool, False where the pose is stale or lost (real robots).
    m: (B, N, 2) true disturbance over the last period [m/s, rad/s], or None when unknown.
    true_poses: (B, N, 3) noise-free poses when the backend knows them (simulator), else None.
    applied: (B, N, 2) the command actually applied over the last period when it differs from
    the one given to `step` (real robots: stopped, rate-limited, whole steps), else None.
    """

    t: float
    poses: NDArray[np.float64]
    fresh: NDArray[np.bool_]
    m: NDArray[np.float64] | None = None
    true_poses: NDArray[np.float64] | None = None
    applied: NDArray[np.float64] | None = None


class Backend(Protocol):
    """A source of motion: B independent groups of N robots."""

    batch: int
    robots: int
    realtime: bool

    def reset(self) -> Observation: ...

    def step(self, u: NDArray[np.float64]) -> Observation: ...

    def close(self) -> None: ...
