"""The integral law's edge: the least k_i at which p(z) (25)/(26) has a root on the unit circle,
per channel (`integral_critical`) and for both (`integral_bound`), and p(z) itself."""

from __future__ import annotations

import numpy as np

from formctl.stability.loop import Loop
from formctl.stability.zplane import Array, least_real, z_power


def integral_critical(
    dt: float,
    command: int = 0,
    pose: int = 0,
    lag: float = 0.0,
    outer: float = 0.0,
    lateral: float = 0.0,
) -> float:
    """κ* = k_i*·dt² of one channel (26): the least κ > 0 at which p(z) has a root on the unit
    circle; ``outer`` its proportional gain A_c [1/s] (for the heading A_ψψ alone), ``lateral``
    the steering gain A_yy [1/s] of the heading channel (0: the forward channel, (25)); 0 when
    the channel has no proportional gain or its loop is unstable without the integral."""
    if outer <= 0:
        return 0.0
    loop = Loop.of(dt, "difference", 1.0, command=command, pose=pose, lag=lag, outer=outer)
    cy = lateral * dt
    if least_real(lambda w: _integral_parts(loop, cy, w)[2], loop.delay + 4) <= 1.0:
        return 0.0  # the proportional loop alone (26 at κ = 0, its factor z − 1 aside) is unstable

    def crossing(w: Array) -> Array:
        inner, hzn, _ = _integral_parts(loop, cy, w)
        return np.asarray(-(np.exp(1j * w) - 1.0) * inner / hzn)

    return least_real(crossing, loop.delay + 4)


def _integral_parts(loop: Loop, cy: float, w: Array) -> tuple[Array, Array, Array]:
    """At z = e^{jω}: the bracket of (26), z·H(z)·N(z), and the gain s at which the bracket
    with c_ψ·s in place of c_ψ has a root there (its own loop's critical multiple)."""
    z = np.exp(1j * w)
    zb = z - loop.b if loop.lag else z
    zn = (1.0 - loop.beta) * z + loop.beta - loop.b if loop.lag else z
    h = 2.0 * (z - 1.0) + cy * (z + 1.0)
    plant = 2.0 * (z - 1.0) ** 2 * zb * np.exp(1j * w * loop.delay) + 2.0 * cy * zn * (z - 1.0)
    inner = plant + loop.outer * zn * h
    return inner, z * h * zn, -plant / (loop.outer * zn * h)


def integral_characteristic(
    dt: float,
    ki: float,
    command: int = 0,
    pose: int = 0,
    lag: float = 0.0,
    outer: float = 0.0,
    lateral: float = 0.0,
) -> Array:
    """p(z) (26) as a polynomial (highest power first), to check its roots directly."""
    loop = Loop.of(dt, "difference", 1.0, command=command, pose=pose, lag=lag, outer=outer)
    b, beta, cy = loop.b, loop.beta, lateral * dt
    zb = np.array([1.0, -b]) if lag > 0 else np.array([1.0, 0.0])
    zn = np.array([1.0 - beta, beta - b]) if lag > 0 else np.array([1.0, 0.0])
    one = np.array([1.0, -1.0])
    if cy == 0:  # (25): (26) without steering is 2(z − 1)·(25)
        k = np.polyadd(np.polymul(np.polymul(one, zb), z_power(loop.delay)), loop.outer * zn)
        return np.polyadd(np.polymul(one, k), ki * dt * dt * np.polymul(z_power(1), zn))
    h = np.polyadd(2.0 * one, cy * np.array([1.0, 1.0]))
    moved = np.polymul(np.polymul(2.0 * np.polymul(one, one), zb), z_power(loop.delay))
    plant = np.polyadd(moved, 2.0 * cy * np.polymul(zn, one))
    inner = np.polyadd(plant, loop.outer * np.polymul(zn, h))
    return np.polyadd(
        np.polymul(one, inner), ki * dt * dt * np.polymul(z_power(1), np.polymul(h, zn))
    )


def integral_bound(
    dt: float,
    delay: int = 0,
    lag: float = 0.0,
    forward: float = 0.0,
    heading: float = 0.0,
    lateral: float = 0.0,
) -> float:
    """Largest k_i [1/s²] below which the integral law's loop (26) is stable in both channels,
    for dt [s], ``delay`` ticks (command + pose), a motor lag [s], the forward channel's gain
    A_xx and the heading's A_ψψ [1/s], and the steering gain A_yy [1/s] (0 with
    ``controller.feedforward`` off, whose heading reference is the path's tangent); 0 when a
    channel has no proportional gain."""
    v = integral_critical(dt, delay, 0, lag, forward)
    w = integral_critical(dt, delay, 0, lag, heading, lateral)
    return min(v, w) / (dt * dt)
