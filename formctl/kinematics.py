"""Differential-drive kinematics: the unicycle model (1), wheel speeds and their limits.

Model (1) of the paper, for one robot,

    ẋ = f(x)(u − m(t)),   f(x) = [[cos ψ, 0], [sin ψ, 0], [0, 1]],   u = [v, ω],

is integrated here *exactly* over a step in which the effective velocities v − m_v and ω − m_ω are
held: the robot moves along a circular arc (`arc_step`, computed by the compiled
`formctl.kernels.arc` that the simulator uses too).

Wheel speeds are in motor steps per second, the unit of the e-puck firmware. With
``d = 2πr / steps`` metres per step and axle length ``L``:

    left  = (v − ω L / 2) / d,      right = (v + ω L / 2) / d.

When a wheel would exceed its limit, both wheel speeds are scaled by the same factor, which keeps
the commanded curvature ω / v (the robot still turns onto the path, only slower).

Every function is vectorised: arguments broadcast against each other, typically ``(B, N)`` arrays
(B batch variants, N robots) or ``(N,)`` for one group.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from formctl import kernels

Array = NDArray[Any]  # float arrays; shapes are in the docstrings


def step_length(wheel_radius: ArrayLike, steps_per_rev: ArrayLike = 1000) -> Array:
    """Distance a wheel rolls per motor step [m/step]: ``2π r / steps_per_rev``."""
    return np.asarray(2.0 * np.pi * np.asarray(wheel_radius, float) / np.asarray(steps_per_rev))


def unicycle_to_wheels(
    v: ArrayLike,
    omega: ArrayLike,
    wheel_radius: ArrayLike,
    axle: ArrayLike,
    steps_per_rev: ArrayLike = 1000,
) -> tuple[Array, Array]:
    """Body velocities → wheel speeds.

    v [m/s], omega [rad/s], wheel_radius [m], axle (distance between the wheels) [m].
    Returns (left, right) [steps/s], broadcast shape of the arguments.
    """
    d = step_length(wheel_radius, steps_per_rev)
    half = np.asarray(omega, float) * np.asarray(axle, float) / 2.0
    v = np.asarray(v, float)
    return (v - half) / d, (v + half) / d


def wheels_to_unicycle(
    left: ArrayLike,
    right: ArrayLike,
    wheel_radius: ArrayLike,
    axle: ArrayLike,
    steps_per_rev: ArrayLike = 1000,
) -> tuple[Array, Array]:
    """Wheel speeds [steps/s] → (v [m/s], omega [rad/s]); the inverse of `unicycle_to_wheels`."""
    d = step_length(wheel_radius, steps_per_rev)
    sl = np.asarray(left, float) * d
    sr = np.asarray(right, float) * d
    return (sl + sr) / 2.0, (sr - sl) / np.asarray(axle, float)


def saturation_scale(
    v: ArrayLike,
    omega: ArrayLike,
    wheel_radius: ArrayLike,
    axle: ArrayLike,
    wheel_limit: ArrayLike,
    steps_per_rev: ArrayLike = 1000,
) -> Array:
    """Factor in (0, 1] by which (v, ω) must be scaled so that no wheel exceeds ``wheel_limit``.

    Scaling v and ω by one factor keeps the curvature ω / v. A factor below 1 means the command is
    saturated. Shape: broadcast of the arguments.
    """
    d = step_length(wheel_radius, steps_per_rev)
    peak = (
        np.abs(np.asarray(v, float)) + np.abs(np.asarray(omega, float)) * np.asarray(axle) / 2
    ) / d
    limit = np.asarray(wheel_limit, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(peak > limit, limit / peak, 1.0)
    return np.asarray(scale)


def saturate(
    v: ArrayLike,
    omega: ArrayLike,
    wheel_radius: ArrayLike,
    axle: ArrayLike,
    wheel_limit: ArrayLike,
    steps_per_rev: ArrayLike = 1000,
) -> tuple[Array, Array, Array]:
    """Curvature-preserving saturation at the wheel-speed limit.

    Returns (v, omega, saturated) with ``saturated`` a boolean array marking scaled commands.
    """
    k = saturation_scale(v, omega, wheel_radius, axle, wheel_limit, steps_per_rev)
    return np.asarray(v) * k, np.asarray(omega) * k, k < 1.0


def arc_step(
    x: ArrayLike, y: ArrayLike, psi: ArrayLike, v: ArrayLike, omega: ArrayLike, h: float
) -> tuple[Array, Array, Array]:
    """Advance poses over ``h`` seconds with velocities (v, ω) held: the exact solution of (1).

    x, y [m], psi [rad], v [m/s], omega [rad/s] broadcast together. Returns new (x, y, psi).
    The equation is `formctl.kernels.arc`, the one the simulator integrates with.
    """
    arrays = np.broadcast_arrays(*(np.asarray(a, float) for a in (x, y, psi, v, omega)))
    flat = [np.ascontiguousarray(a).ravel() for a in arrays]
    out = np.empty((3, flat[0].size))
    kernels.arc_steps(flat[0], flat[1], flat[2], flat[3], flat[4], float(h), out)
    shape = arrays[0].shape
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
