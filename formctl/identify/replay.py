"""The identified plant checked against its recording: the commands replayed open loop from the
first pose, through the identified plant and through model (1) exactly."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formctl.identify.estimates import Identified
from formctl.identify.prediction import delayed
from formctl.identify.recording import CHANNELS, Array, Recording
from formctl.identify.wheels import WHEELS, to_body, to_wheels


@dataclass
class CheckResult:
    """Open-loop replay of a recording's commands: position error RMS and max [m], heading
    error max [rad], for the identified plant and the ideal one."""

    identified: dict[str, float]
    ideal: dict[str, float]


def replay(rec: Recording, fit: Identified | None) -> Array:
    """The poses (N, T, 3) the recording's commands produce from its first pose through the
    identified plant (None: model (1) exactly; its channels the body's or the wheels'), with
    its known m (or the fitted bias),
    integrated on the simulator's substeps with exact arcs."""
    from scipy.signal import lfilter

    from formctl.kinematics import arc_step

    dt, S = rec.dt, rec.substeps
    h = dt / S
    N, T, _ = rec.pose.shape
    wheels = fit is not None and set(fit.channels) == set(WHEELS)
    L2 = rec.axles()
    u_all = to_wheels(rec.u[:, :-1], L2) if wheels else rec.u[:, :-1]
    names = WHEELS if wheels else CHANNELS
    vel = np.zeros((N, T - 1, 2, S))
    for j, name in enumerate(names):
        u = u_all[..., j]
        if fit is None:
            cmd = np.repeat(u[..., None], S, axis=-1)
        else:
            c = fit.channels[name]
            d = int(round(fit.delay_ticks.value))
            tau = c.tau.value
            ud = delayed(u, d)
            cmd = np.empty(u.shape + (S,))
            if tau > 0:
                a, beta = math.exp(-h / tau), tau / h * (1.0 - math.exp(-h / tau))
                # the wheel state at each substep's start, from rest
                sub = np.repeat(ud, S, axis=-1)
                w = lfilter([0.0, 1.0 - a], [1.0, -a], sub, axis=-1)
                cmd = ((1.0 - beta) * sub + beta * w).reshape(u.shape + (S,))
            else:
                cmd[...] = ud[..., None]
            cmd = c.efficiency.value * cmd
            if c.bias is not None:
                cmd = cmd - c.bias.value
        vel[..., j, :] = cmd
    if wheels:
        vel = np.moveaxis(to_body(np.moveaxis(vel, 2, -1), L2[..., None]), -1, 2)
    if rec.m is not None:
        mm = 0.5 * (rec.m[:, :-1] + rec.m[:, 1:])
        vel = vel - mm[..., None]
    out = np.empty_like(rec.pose)
    x, y, psi = (rec.pose[:, 0, i].copy() for i in range(3))
    out[:, 0] = rec.pose[:, 0]
    for k in range(T - 1):
        for s in range(S):
            x, y, psi = arc_step(x, y, psi, vel[:, k, 0, s], vel[:, k, 1, s], h)
        out[:, k + 1] = np.stack([x, y, psi], axis=-1)
    return out


def pose_error(rec: Recording, poses: Array) -> dict[str, float]:
    """Position error RMS and max [m], heading error max [rad] of ``poses`` against the
    recording's, over every robot and tick."""
    e = np.hypot(poses[..., 0] - rec.pose[..., 0], poses[..., 1] - rec.pose[..., 1])
    dpsi = np.abs(np.angle(np.exp(1j * (poses[..., 2] - rec.pose[..., 2]))))
    return {
        "position_rms_m": float(np.sqrt(np.mean(e**2))),
        "position_max_m": float(e.max()),
        "heading_max_rad": float(dpsi.max()),
    }


def check(rec: Recording, fit: Identified) -> CheckResult:
    """The recording replayed through the identified plant and through the ideal one."""
    return CheckResult(
        identified=pose_error(rec, replay(rec, fit)), ideal=pose_error(rec, replay(rec, None))
    )
