"""The simulator backend (the paper's ``/gazebo`` node): model (1) integrated between ticks.

Within one control period the command u is held (zero-order hold, as a velocity command is). The
period is cut into ``substeps`` intervals; on each the disturbance m(t) is held at its value at the
interval's midpoint and the unicycle moves along the exact arc of (1) (`kernels.arc`), so
the only integration error is that of holding m over dt/substeps.

The simulator offers the per-tick `Backend` interface (`step`) and, for speed, the data of whole
blocks of ticks (`block_view`) that `formctl.loop.fused` hands to the fused compiled loop
(`formctl.kernels.sweep_block`, `record_block`, `sim_block`); both run the same compiled
integration and give the same poses.

Beyond model (1), an optional plant (`formctl.plant`: link and camera delay, motor lag,
quantisation, efficiency, slip) runs in the same compiled step (`kernels.plant_tick`); the ideal
plant (the default) is model (1) exactly, as above.

Measured poses are the true ones plus seeded Gaussian noise, drawn at the sensing rate and held
in between. Variants that share a seed share their noise sequence and their disturbances: the
adaptive run and its baseline see exactly the same world. Disturbances and noise are computed for
blocks of ticks at once, so the per-tick cost is a handful of array operations.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from formctl import kernels
from formctl.backends.base import NotRunningError, Observation
from formctl.disturbance import Disturbance
from formctl.plant import Plant, PlantRun

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


class BlockView(NamedTuple):
    """The rest of the simulator's current block, as the block kernels take it.

    ticks: ticks left in the block; mv, mw (T, S, U, N) [m/s, rad/s] disturbances from the next
    tick on, variant b seeing row didx[b]; noise (T, seeds, N, 3) standard normal draws, variant b
    using stream seed_index[b] scaled by noise_std (B, 3) [m, m, rad]; true, meas (B, N, 3): the
    true and measured poses, advanced in place by the kernel (then call `SimBackend.advance`);
    plant: the plant's arrays from the next tick on (`formctl.plant.PlantRun.view`).
    """

    ticks: int
    mv: Array
    mw: Array
    didx: Array
    noise: Array
    seed_index: Array
    noise_std: Array
    true: Array
    meas: Array
    plant: kernels.PlantArrays


class SimBackend:
    """B groups of N simulated robots.

    initial: (B, N, 3) true initial poses [m, m, rad]; disturbance: batched m(t);
    dt [s]; substeps; noise_xy [m], noise_psi [rad]: (B,) std; sense_every: ticks between
    measurements; seeds: (B,) noise seeds (variants with the same seed share noise);
    plant: the plant beyond model (1) (None: ideal).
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
        plant: Plant | None = None,
    ):
        self.batch, self.robots = initial.shape[:2]
        self.initial = np.ascontiguousarray(initial, dtype=float)
        self.disturbance = disturbance
        self.dt = dt
        self.substeps = substeps
        self.h = dt / substeps
        self.sense_every = max(int(sense_every), 1)
        self.noise_std = np.stack(
            [np.asarray(noise_xy, float)] * 2 + [np.asarray(noise_psi, float)], axis=-1
        )[:, None, :]  # (B, 1, 3)
        self.seed_std = np.ascontiguousarray(self.noise_std[:, 0, :])  # (B, 3)
        self._seeds, index = np.unique(np.asarray(seeds), return_inverse=True)
        self.seed_index = np.asarray(index, np.intp).ravel()
        self._offsets = (np.arange(substeps) + 0.5) * self.h
        # Ticks per block: bounded so that a block of a large batch stays within ~100 MB.
        self.block = int(np.clip(400_000 // (self.batch * self.robots), 16, 256))
        if plant is None:
            plant = Plant.ideal(self.batch, self.robots)
        self.plant = PlantRun(plant, dt, substeps, self.seed_index, self._seeds)
        self.running = False

    def reset(self) -> Observation:
        """Back to the initial poses and the seeds' first draws: the observation at t = 0."""
        self.k = 0
        self._rngs = [np.random.default_rng(int(s)) for s in self._seeds]
        self.true = self.initial.copy()
        self.meas = self.initial + self._scaled(self._draw(1)[0])
        self.plant.reset(self.meas)
        self._fill()
        self.running = True
        return self._observe(None)

    def _draw(self, ticks: int) -> Array:
        """Standard normal draws (ticks, seeds, N, 3): one stream per seed, shared by the
        variants with that seed (scaled by `noise_std` per variant where used)."""
        return np.stack([g.standard_normal((ticks, self.robots, 3)) for g in self._rngs], axis=1)

    def _scaled(self, draws: Array) -> Array:
        """Noise of every variant from per-seed draws: (B, N, 3) [m, m, rad]."""
        return draws[self.seed_index] * self.noise_std

    def _fill(self) -> None:
        """Disturbances of the next block of ticks at their substep midpoints, (T, S, B, N), and
        the noise of the measurements after each of its steps, (T, B, N, 3)."""
        self.block_start = self.k
        self.mv, self.mw = self.disturbance.block(
            self.k * self.dt, self.dt, self._offsets, self.block
        )
        self.noise = self._draw(self.block)
        self.plant.fill(self.k, self.block)

    def block_view(self) -> BlockView:
        """What is left of the current block, for the fused loop (`formctl.loop.fused`)."""
        j = self.k - self.block_start
        return BlockView(
            self.block - j,
            self.mv[j:],
            self.mw[j:],
            self.disturbance.index,
            self.noise[j:],
            self.seed_index,
            self.seed_std,
            self.true,
            self.meas,
            self.plant.view(self.k),
        )

    def advance(self, ticks: int) -> None:
        """Account for ``ticks`` ticks simulated by the fused loop on this block's data."""
        self.k += ticks
        if self.k - self.block_start >= self.block:
            self._fill()

    def step(self, u: Array) -> Observation:
        """Apply u (B, N, 2) [m/s, rad/s] for one period; return the poses at the next tick.

        `NotRunningError` before `reset` (or after `close`)."""
        if not self.running:
            raise NotRunningError("the simulator is not running (reset() first)")
        j = self.k - self.block_start
        didx = self.disturbance.index
        u = np.ascontiguousarray(u, dtype=float)
        sense = (self.k + 1) % self.sense_every == 0
        if self.plant.p.active:
            kernels.plant_tick(
                self.k, u, self.true, self.meas, self.mv[j], self.mw[j], didx, self.h, sense,
                self.noise[j], self.seed_index, self.seed_std, self.plant.view(self.k), 0,
            )  # fmt: skip
        else:
            kernels.integrate_tick(self.true, u, self.mv[j], self.mw[j], didx, self.h)
            if sense:
                self.meas = self.true + self._scaled(self.noise[j])
        m = np.stack([self.mv[j].mean(axis=0), self.mw[j].mean(axis=0)], axis=-1)[didx]
        self.advance(1)
        return self._observe(m)

    def _observe(self, m: Array | None) -> Observation:
        return Observation(
            t=self.k * self.dt,
            poses=self.meas.copy(),
            fresh=np.ones((self.batch, self.robots), bool),
            m=m,
            true_poses=self.true.copy(),
        )

    def close(self) -> None:
        """Nothing to stop in a simulation: `step` needs a new `reset`. Idempotent."""
        self.running = False
