"""A recording made elsewhere (rosbag2, ROS 1 bag, MCAP, CSV, JSON lines) as a `Recording`:
its poses and commands on the scenario's control ticks.

The readers are `formctl evaluate`'s (`formctl.experiments.recording`, within its limits), with
the commands collected beside the poses and mapped to robots like them. The poses go on the
scenario clock t_k = k·dt as evaluate puts them (`formctl.experiments.evaluate.on_clock`: t = 0
at the first valid pose or ``t0``, gaps up to ``evaluate.max_gap_ticks`` bridged); identify
needs every robot's pose on every tick, from tick 0 to the last tick all robots cover. The
commands are held as a robot holds them, each from its time to the next (zero before the
first), and averaged over each tick:

    u_k = (1/dt) ∫_{t_k}^{t_{k+1}} u(t) dt,

which is the command sent at t_k when the commands are sent on the ticks, and the command in
effect over the tick, weighted by how long, when they are not. The disturbance of a robot in a
recording is unknown (`Recording.m` None: its constant part is fitted as a bias).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from formctl.errors import InputError
from formctl.identify.recording import Recording
from formctl.identify.wheels import Array

if TYPE_CHECKING:
    from formctl.scenario import Scenario

#: The fewest ticks identify fits (as for a run folder).
MIN_TICKS = 50


def held(t: Array, u: Array, edges: Array) -> Array:
    """The mean (K, 2) over each interval [edges_k, edges_{k+1}) of the zero-order hold of the
    commands u (M, 2) sent at t (M,) (sorted; zero before t_0); edges (K + 1,) [s]."""
    if not len(t):
        return np.zeros((len(edges) - 1, 2))
    # F(t_i) = ∫_{−∞}^{t_i} u: the integral of the hold up to each command
    area = np.concatenate([np.zeros((1, 2)), np.cumsum(u[:-1] * np.diff(t)[:, None], axis=0)])
    i = np.searchsorted(t, edges, side="right") - 1
    j = np.clip(i, 0, None)
    F = np.where((i >= 0)[:, None], area[j] + u[j] * (edges - t[j])[:, None], 0.0)
    return np.diff(F, axis=0) / np.diff(edges)[:, None]


def read_external(
    path: Path,
    scenario: Scenario,
    mapping: dict[str, int] | None,
    variant: str | None = None,
    t0: float | None = None,
) -> Recording:
    """The recording at ``path`` of ``scenario``'s robots on its ticks (module docstring);
    one-line `InputError` for what it lacks."""
    from formctl.experiments.evaluate import on_clock
    from formctl.experiments.recording import read_recording
    from formctl.identify.recording import geometry

    if t0 is not None and not (np.isfinite(t0) and abs(t0) < 1e11):
        raise InputError(f"--t0 {t0}: expected a finite recording time [s]")
    n, time = scenario.formation.robots, scenario.time
    rec = read_recording(path, mapping, n, variant, commands=True)
    max_gap = scenario.evaluate.max_gap_ticks
    clock = on_clock(rec.tracks, time.dt, time.ticks, max_gap, t0)
    known = clock.known
    if not known[0].all():
        i = int(np.argmin(known[0]))
        raise InputError(
            f"{path}: robot {i} has no pose within dt/2 of t = 0 (recording time "
            f"{clock.start:.9g} s): identify needs every robot's pose from the first tick "
            "(--t0)"
        )
    every: Array = np.asarray(known.all(axis=1), bool)
    ticks = int(np.flatnonzero(every)[-1]) + 1
    if not every[:ticks].all():
        k = int(np.argmin(every[:ticks]))
        i = int(np.argmin(known[k]))
        end = k + int(np.argmax(known[k:, i]))
        raise InputError(
            f"{path}: robot {i} has no pose from {k * time.dt:.3f} s to {end * time.dt:.3f} s "
            f"(longer than evaluate.max_gap_ticks = {max_gap}): identify needs every robot's "
            "pose on every tick (cut the recording with --t0 and time.duration)"
        )
    if ticks < MIN_TICKS:
        raise InputError(
            f"{path}: every robot has a pose on {ticks} ticks of {time.dt:g} s, identify "
            f"needs ≥ {MIN_TICKS}"
        )
    edges = np.arange(ticks + 1) * time.dt
    u = np.stack([held(ct - clock.start, cu, edges) for ct, cu in
                  (rec.commanded[i] for i in range(n))])  # fmt: skip
    robots = [scenario.robot(i).model_dump() for i in range(n)]
    half_axle, mps = geometry(robots, n)
    return Recording(
        dt=time.dt, pose=np.swapaxes(clock.poses[:ticks], 0, 1), u=u, m=None,
        substeps=time.substeps, half_axle=half_axle, commands=f"{path.name} ({rec.format})",
        mps=mps,
    )  # fmt: skip
