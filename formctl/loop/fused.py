"""The simulated closed loop, block by block in compiled code (`formctl.kernels.sweep_block`,
`record_block` and `sim_block`).

Same order (plan → control → record → step → measure) and same compiled equations as
`formctl.loop.runner.run_loop` on a `SimBackend`, so the same scenario gives the same numbers
either way (a test holds them bit-identical); only faster: a block of up to 256 ticks is one call.
The loop takes the simulator's block data through `SimBackend.block_view` and writes into the
recorder's buffer through `Recorder.slots` / `Recorder.filled`; when the recorder keeps no time
series (a sweep) it records nothing and accumulates the metrics in place instead
(`Recorder.accumulators`), bit-identical to the recorded way.
"""

from __future__ import annotations

import numpy as np

from formctl import kernels
from formctl.backends.sim import SimBackend
from formctl.controller import Controller
from formctl.loop.batch import Batch, LoopResult, Progress
from formctl.loop.recorder import Recorder


def run_fused(
    batch: Batch,
    sim: SimBackend,
    rec: Recorder,
    ticks: int,
    progress: Progress | None = None,
    lanes: bool = True,
) -> LoopResult:
    """Simulate ``ticks`` ticks of ``batch`` on ``sim``, recording into ``rec``; stops early
    when every variant diverged or on KeyboardInterrupt (``interrupted``, what was recorded
    is kept). ``progress(ticks_done, ticks)`` after each block. A sweep's batch (ideal
    plant, no time series) runs as structure of arrays (`kernels.sweep_soa_block`) where
    `kernels.soa_supported` allows it and ``lanes`` is true, else on `kernels.sweep_block`:
    the same bits either way."""
    planner = batch.planner
    c = Controller(batch.params, batch.initial.shape[1])
    dt = sim.dt
    gains, state = c.gains(dt), c.state()
    k = 0
    interrupted = False
    try:
        obs = sim.reset()
        planner.reset(obs.poses[:, 0, 0], obs.poses[:, 0, 1])
        ref = np.empty((7, *planner.forward.shape))
        path, plan = batch.paths.kernel_args(), planner.kernel_plan()
        keep = rec.keep
        acc = rec.accumulators()
        none = (np.zeros((kernels.CHANNELS, 0, *ref.shape[1:])), np.zeros(0), np.ones((0, 1), bool))
        view = sim.block_view()
        soa = lanes and not keep and not view.plant.active and kernels.soa_supported(gains, path)
        shape = (ref.shape[2], gains.order, state.hist.shape[0], view.mv.shape[1])
        lanes_of: dict[int, tuple] = {}  # the lanes of A variants (`kernels.soa_lanes`), by A
        while k < ticks:
            w = sim.block_view()
            n = min(ticks - k, w.ticks, rec.room) if keep else min(ticks - k, w.ticks)
            buf, rec_t, alive = rec.slots() if keep else none
            # One kernel per kind of block, each its own cached library: a command loads only
            # the one it runs (`kernels.sim_block`).
            if soa:
                live = np.flatnonzero(~state.diverged)  # a diverged variant gets no lane
                if len(live) not in lanes_of:
                    lanes_of[len(live)] = kernels.soa_lanes(len(live), *shape)
                done = kernels.sweep_soa_block(
                    k, n, dt, sim.h, sim.sense_every, w.mv, w.mw, w.didx, w.noise, w.seed_index,
                    w.noise_std, w.true, w.meas, path, plan, ref, gains, state, acc,
                    lanes_of[len(live)], live,
                )  # fmt: skip
            elif not w.plant.active and not keep:
                done = kernels.sweep_block(
                    k, n, dt, sim.h, sim.sense_every, w.mv, w.mw, w.didx, w.noise, w.seed_index,
                    w.noise_std, w.true, w.meas, path, plan, ref, gains, state, acc,
                )  # fmt: skip
            elif not w.plant.active:
                done = kernels.record_block(
                    k, n, dt, sim.h, sim.sense_every, w.mv, w.mw, w.didx, w.noise, w.seed_index,
                    w.noise_std, w.true, w.meas, path, plan, ref, gains, state, buf, rec_t,
                    alive,
                )  # fmt: skip
            else:
                done = kernels.sim_block(
                    k, n, dt, sim.h, sim.sense_every, w.mv, w.mw, w.didx, w.noise, w.seed_index,
                    w.noise_std, w.true, w.meas, path, plan, ref, gains, state, buf, rec_t,
                    alive, w.plant, keep, acc,
                )  # fmt: skip
            if keep:
                rec.filled(done)
            sim.advance(done)
            k += done
            if progress is not None:
                progress(k, ticks)
            if done < n:  # every variant diverged
                break
    except KeyboardInterrupt:
        interrupted = True
    if not rec.keep:
        rec.accumulated(k)
    rec.flush()
    return LoopResult(rec, c, k, interrupted, np.arange(k) * dt)
