"""The closed loop: reset → {plan → control → record → step} → close.

`run_loop` drives any backend through the same loop, one tick at a time; the simulator and the
serial robots differ only behind `Backend`. `simulate` runs scenarios on the simulator through
the fused compiled loop (`formctl.loop.fused`), which gives the same numbers faster. The batched
pieces come from `formctl.loop.batch` (re-exported here). Nothing here prints; progress goes to
a callback and a ``should_stop`` callable lets a caller end the loop early (Ctrl-C, SIGTERM),
after which everything recorded so far is still returned.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from formctl.backends.base import Backend
from formctl.controller import Controller
from formctl.errors import InputError, RunError
from formctl.loop.batch import (
    Batch,
    LoopResult,
    Progress,
    TickObserver,
    Watch,
    build_batch,
    recorder,
    shape_key,
    simulator,
)
from formctl.loop.fused import run_fused
from formctl.loop.recorder import Recorder
from formctl.scenario import Scenario

__all__ = [
    "Batch",
    "LoopResult",
    "Progress",
    "TickObserver",
    "Watch",
    "build_batch",
    "recorder",
    "run_fused",
    "run_loop",
    "shape_key",
    "simulate",
    "simulator",
    "warm_up",
]


def run_loop(
    batch: Batch,
    backend: Backend,
    rec: Recorder,
    ticks: int,
    progress: Progress | None = None,
    should_stop: Callable[[], bool] | None = None,
    keep_errors: bool = False,
    on_tick: TickObserver | None = None,
) -> LoopResult:
    """Run the closed loop for ``ticks`` control periods on any backend, one tick at a time;
    ``backend.close()`` always runs. Order per tick: plan → control → step → record, then
    ``on_tick`` with what was recorded (a live view; its time is the loop's).

    With ``keep_errors`` a `RunError` from the backend (a robot link failed, poses were lost)
    ends the loop like an interrupt and is returned in `LoopResult.error` with everything
    recorded up to it; otherwise it propagates."""
    planner = batch.planner
    controller = Controller(batch.params, batch.initial.shape[1])
    times = np.zeros(ticks)
    k = 0
    interrupted = False
    error: RunError | None = None
    try:
        obs = backend.reset()
        planner.reset(obs.poses[:, 0, 0], obs.poses[:, 0, 1])
        t_prev = obs.t
        nominal = batch.scenarios[0].time.dt
        every = max(ticks // 100, 1)
        while k < ticks:
            if should_stop is not None and should_stop():
                interrupted = True
                break
            t = obs.t
            # Real robots: the measured tick interval (a late tick counts at most twice the
            # period, so one hiccup cannot make dt/μ jump); simulation: the exact period.
            dt = min(t - t_prev, 2 * nominal) if (k and backend.realtime) else nominal
            ref = planner.plan(t, obs.poses[:, 0, 0], obs.poses[:, 0, 1])
            out = controller.step(obs.poses, ref, dt, t, obs.fresh)
            poses = obs.true_poses if obs.true_poses is not None else obs.poses
            nxt = backend.step(out.u)
            if nxt.applied is not None:
                controller.applied(nxt.applied)
            rec.record(t, poses, ref, out, nxt.m)
            times[k] = t
            t_prev = t
            obs = nxt
            k += 1
            if on_tick is not None:  # after the tick counts: it may interrupt the loop
                on_tick(t, poses, ref, out, obs.m)
            if progress is not None and k % every == 0:
                progress(k, ticks)
            if controller.diverged.all():
                break
    except KeyboardInterrupt:
        interrupted = True
    except RunError as exc:
        if not keep_errors:
            raise
        interrupted, error = True, exc
    finally:
        backend.close()
    rec.flush()
    return LoopResult(rec, controller, k, interrupted, times[:k], error)


def simulate(
    scenarios: list[Scenario],
    keep: bool = True,
    progress: Progress | None = None,
    backend: str = "sim",
    watch: Watch | None = None,
) -> LoopResult:
    """Simulate scenarios that share `shape_key` as one batch: on the kinematic simulator
    (``sim``, the fused loop) or on rigid bodies (``physics``, `formctl.backends.physics`,
    through `run_loop`; MuJoCo is imported only then).

    ``watch`` makes an observer of every tick from the batch (a live view): the simulator then
    runs through `run_loop`, tick by tick, which gives the fused loop's numbers (the same
    compiled equations in the same order) with a call between ticks."""
    batch = build_batch(scenarios)
    ticks = scenarios[0].time.ticks
    on_tick = None if watch is None else watch(batch)
    if backend == "physics":
        from formctl.backends.physics import physics_backend

        rec = recorder(batch, keep)
        return run_loop(batch, physics_backend(batch), rec, ticks, progress, on_tick=on_tick)
    if backend != "sim":
        raise InputError(f"unknown backend {backend!r}: sim or physics")
    sim = simulator(batch)
    rec = recorder(batch, keep, sim.block)
    if on_tick is not None:
        return run_loop(batch, sim, rec, ticks, progress, on_tick=on_tick)
    return run_fused(batch, sim, rec, ticks, progress)


def warm_up() -> None:
    """Compile (or load from cache) every kernel by simulating a tiny scenario both ways."""
    from formctl.scenario import load_scenario

    tiny = ["time.duration=0.1", "time.settle=0.05", "formation.robots=2"]
    s = load_scenario(None, tiny)
    lagged = load_scenario(None, [*tiny, "plant.actuator_tau=0.02"])
    for scenario in (s, lagged):  # the ideal plant's blocks, then the active plant's
        simulate([scenario], keep=False)
        simulate([scenario], keep=True)
    batch = build_batch([s])
    run_loop(batch, simulator(batch), recorder(batch, False), 3)
    sim = simulator(batch)  # the variant-by-variant sweep block (batches the lanes do not take)
    run_fused(batch, sim, recorder(batch, False, sim.block), 3, lanes=False)
    from formctl.differentiator import differentiate

    differentiate(np.zeros((3, 1, 1, 3)), 0.01, "lowpass", 0.03)
    from formctl.kinematics import arc_step

    arc_step(0.0, 0.0, 0.0, 0.1, 0.1, 0.01)
    from formctl.backends import physics_tick  # the physics backend's, without MuJoCo

    physics_tick.warm_up()
