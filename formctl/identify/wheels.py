"""Body velocities and wheel ground speeds: (l, r) = v ∓ ω·L/2 and back."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

#: The wheel channels: each wheel's ground speed [m/s], left = v − ω·L/2, right = v + ω·L/2.
WHEELS = ("left", "right")


def to_wheels(a: Array, half_axle: Array) -> Array:
    """Body velocities a (N, T, 2) [m/s, rad/s] as wheel ground speeds (N, T, 2) [m/s],
    (v − ω·L/2, v + ω·L/2); half_axle (N, 1) [m]."""
    v, w = a[..., 0], a[..., 1]
    return np.stack([v - w * half_axle, v + w * half_axle], axis=-1)


def to_body(a: Array, half_axle: Array) -> Array:
    """Wheel ground speeds a (N, T, 2) [m/s] as body velocities (N, T, 2): the inverse of
    `to_wheels`, ((l + r)/2, (r − l)/L)."""
    left, right = a[..., 0], a[..., 1]
    return np.stack([(left + right) / 2.0, (right - left) / (2.0 * half_axle)], axis=-1)
