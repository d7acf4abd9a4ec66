"""The simulator backend (the paper's ``/gazebo`` node): model (1) integrated between ticks.

Within one control period the command u is held (zero-order hold, as a velocity command is). The
period is cut into ``substeps`` intervals; on each the disturbance m(t) is held at its value at the
interval's midpoint and the unicycle moves along the exact arc of (1) (`kinematics.arc_step`), so
the only integration error is that of holding m over dt/substeps.

Measured poses are the true ones plus seeded Gaussian noise, drawn at the sensing rate and held
in between. Variants that share a seed share their noise sequence and their disturbances: the
adaptive run and its baseline see exactly the same world. Disturbances and noise are computed for
blocks of ticks at once, so the per-tick cost is a handful of array operations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from formctl.backends.base import Observation
from formctl.disturbance import Disturbance
from formctl.kinematics import arc_step

Array = NDArray[np.float64]

_BLOCK = 128  # ticks of disturbance and noise precomputed at once


class SimBackend:
    """B groups of N simulated robots.

    initial: (B, N, 3) true initial poses [m, m, rad]; disturbance: batched m(t);
    dt [s]; substeps; noise_xy [m], noise_psi [rad]: (B,) std; sense_every: ticks between
    measurements; seeds: (B,) noise seeds (variants with the same seed share noise).
    """

    realtime = False

    def __init__(
        self,
        initial: Array,
        disturbance: Disturbance,
        dt: float,
        substeps: int,
        noise_xy: Array,
        noise_psi: Array,
        sense_every: int,
        seeds: Array,
    ):
        self.batch, self.robots = initial.shape[:2]
        self.initial = np.asarray(initial, float)
        self.disturbance = disturbance
        self.dt = dt
        self.substeps = substeps
        self.sense_every = max(int(sense_every), 1)
        self.noise_std = np.stack(
            [np.asarray(noise_xy, float)] * 2 + [np.asarray(noise_psi, float)], axis=-1
        )[:, None, :]  # (B, 1, 3)
        uniq, self._seed_index = np.unique(np.asarray(seeds), return_inverse=True)
        self._rngs = [np.random.default_rng(int(s)) for s in uniq]
        self._h = dt / substeps
        self._offsets = (np.arange(substeps) + 0.5) * self._h
        self._fresh = np.ones((self.batch, self.robots), bool)

    def reset(self) -> Observation:
        self.k = 0
        self.x = self.initial[..., 0].copy()
        self.y = self.initial[..., 1].copy()
        self.psi = self.initial[..., 2].copy()
        self._block_start = -_BLOCK
        # Two pose buffers, alternated: the previous observation stays valid for one tick.
        shape = self.initial.shape
        self._true = [np.empty(shape), np.empty(shape)]
        self._meas = [self.initial.copy(), self.initial.copy()]
        self._flip = 0
        self._fill()
        return self._observe(None)

    def _fill(self) -> None:
        """Disturbances at every substep midpoint and noise for the next block of ticks."""
        start = self.k
        ticks = start + np.arange(_BLOCK)
        times = ticks[:, None] * self.dt + self._offsets  # (T, S)
        m = self.disturbance(times)  # (T, S, B, N, 2)
        self._mv = np.ascontiguousarray(m[..., 0])
        self._mw = np.ascontiguousarray(m[..., 1])
        self._m_mean = m.mean(axis=1)  # (T, B, N, 2)
        draws = np.stack(
            [g.standard_normal((_BLOCK, self.robots, 3)) for g in self._rngs], axis=1
        )  # (T, seeds, N, 3)
        self._noise = draws[:, self._seed_index] * self.noise_std
        self._block_start = start

    def step(self, u: Array) -> Observation:
        """Apply u (B, N, 2) [m/s, rad/s] for one period; return the poses at the next tick."""
        j = self.k - self._block_start
        v, om = u[..., 0], u[..., 1]
        x, y, psi = self.x, self.y, self.psi
        h = self._h
        mv, mw = self._mv[j], self._mw[j]
        for i in range(self.substeps):
            x, y, psi = arc_step(x, y, psi, v - mv[i], om - mw[i], h)
        self.x, self.y, self.psi = x, y, psi
        m_tick = self._m_mean[j]
        self.k += 1
        if self.k - self._block_start >= _BLOCK:
            self._fill()
        return self._observe(m_tick)

    def _observe(self, m: Array | None) -> Observation:
        self._flip ^= 1
        true = self._true[self._flip]
        true[..., 0] = self.x
        true[..., 1] = self.y
        true[..., 2] = self.psi
        meas = self._meas[self._flip]
        if self.k % self.sense_every == 0:
            np.add(true, self._noise[self.k - self._block_start], out=meas)
        else:
            meas[...] = self._meas[self._flip ^ 1]
        return Observation(t=self.k * self.dt, poses=meas, fresh=self._fresh, m=m, true_poses=true)

    def close(self) -> None:
        """Nothing to stop in a simulation."""
