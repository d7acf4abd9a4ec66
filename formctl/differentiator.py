"""Filtered differentiators: estimates of ẋ from noisy measured poses (needed by eq. 12).

A backward difference of poses measured every tick is the raw derivative; noise of σ metres becomes
noise of √2·σ/dt m/s on it, far too much to feed the fast contour directly. The paper asks for
"differentiating blocks with filtration"; formctl offers a cascade of first-order low-pass stages
on the backward difference:

* ``difference`` — no filter (order 0);
* ``lowpass`` — one stage, time constant τ (order 1);
* ``tracking`` — two stages, critically damped: the discrete form of the second-order tracking
  differentiator z̈ = (x − z)/τ² − 2ż/τ, whose velocity estimate is ż (order 2).

Each stage is y_k = y_{k−1} + α (x_k − y_{k−1}) with α = 1 − exp(−dt/τ), exact for a held input
and valid for a varying dt (real-time ticks). Stages start at zero, so a first noisy difference
never enters (12) unfiltered; the start-up transient lasts a few τ. The controller passes the
other side of the comparison in (12) through the same stages, so both carry the same lag (see
`formctl.controller`). The equations are compiled in `formctl.kernels`; `differentiate` applies
them to a recorded series.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl import kernels

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

ORDER = {"difference": 0, "lowpass": 1, "tracking": 2}


def stage_gain(dt: float, tau: Any) -> Any:
    """α = 1 − e^{−dt/τ} of one first-order stage (exact for an input held over dt); τ [s] a
    number or an array (one per variant)."""
    return -np.expm1(-dt / np.asarray(tau, float)) if np.ndim(tau) else float(-np.expm1(-dt / tau))


def differentiate(poses: Array, dt: float, kind: str, tau: float) -> Array:
    """Filtered body-frame rates of a pose series, exactly as the controller computes them.

    poses: (T, B, N, 3) [m, m, rad] sampled every dt [s]. Returns (T, B, N, 2): forward speed
    [m/s] and heading rate [rad/s]; row 0 is zero (no previous pose).
    """
    poses = np.ascontiguousarray(poses, dtype=float)
    out = np.zeros(poses.shape[:-1] + (2,))
    kernels.filtered_body_rates(poses, float(dt), ORDER[kind], stage_gain(dt, tau), out)
    return out
