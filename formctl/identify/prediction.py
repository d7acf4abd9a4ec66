"""The plant's prediction of a channel's velocity from its command: the delay d ticks, the
first-order lag τ (exact under zero-order hold) and the causal smoothing that commutes with both."""

from __future__ import annotations

import math

import numpy as np

from formctl.identify.recording import Array


def lagged(c: Array, tau: float, dt: float) -> Array:
    """The mean over each tick of the lag τ [s]'s output from rest, input c (..., T) held per
    tick (exact for a first-order lag; τ = 0: c itself)."""
    from scipy.signal import lfilter

    if tau <= 0.0:
        return c
    a = math.exp(-dt / tau)
    beta = tau / dt * (1.0 - a)
    w = lfilter([0.0, 1.0 - a], [1.0, -a], c, axis=-1)
    return (1.0 - beta) * c + beta * w


def delayed(z: Array, d: int) -> Array:
    """z (..., T) d ticks later, zero before."""
    if d == 0:
        return z
    out = np.zeros_like(z)
    out[..., d:] = z[..., :-d]
    return out


def smoothed(a: Array, ticks: int) -> Array:
    """The causal mean of a (..., T) over ``ticks`` ticks (zero before the recording: the
    robots stand before it starts). Linear and time-invariant, so it commutes with the delay
    and the lag, and the model holds between the smoothed velocity and smoothed prediction."""
    from scipy.signal import lfilter

    if ticks <= 1:
        return a
    return lfilter(np.full(ticks, 1.0 / ticks), [1.0], a, axis=-1)
