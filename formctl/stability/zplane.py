"""Polynomials in z and their transfers on the unit circle: the least positive real value of a
gain G(e^{jω}) (where a root locus crosses the circle) and the white-noise variance of a
transfer num(z)/den(z)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[Any]  # float arrays: polynomials in z, highest power first


def least_real(G: Callable[[Array], Array], phase: int, at: bool = False) -> float:
    """The least positive real value of G(ω) over ω in (0, π] (or, with ``at``, the ω where it
    is taken): where Im G changes sign on a grid fine for ``phase`` radians of phase a radian
    (16 points per radian of it, at least 2¹⁴), refined by bisection; inf (π) if none."""
    grid = max(1 << 14, 16 * phase)
    w = np.linspace(0.0, np.pi, grid + 1)[1:]
    g_w = G(w)
    im = g_w.imag
    cut = np.nonzero(np.signbit(im[:-1]) != np.signbit(im[1:]))[0]
    re = g_w.real
    guess = re[cut] - im[cut] * (re[cut + 1] - re[cut]) / (im[cut + 1] - im[cut])
    candidates = cut[guess > 0][np.argsort(guess[guess > 0])][:4]
    best, where = (float(re[-1]), math.pi) if re[-1] > 0 else (math.inf, math.pi)  # ω = π: real
    for i in candidates:
        lo, hi = float(w[i]), float(w[i + 1])
        neg = bool(np.signbit(im[i]))
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if bool(np.signbit(G(np.array([mid]))[0].imag)) == neg:
                lo = mid
            else:
                hi = mid
        g = G(np.array([0.5 * (lo + hi)]))[0]
        if 0 < g.real < best:
            best, where = float(g.real), 0.5 * (lo + hi)
    return where if at else best


def white_variance(num: Array, den: Array) -> float:
    """Σ h_k² of the impulse response of num(z)/den(z) (proper, stable): the variance of its
    output for a unit white input. In controllable canonical form x' = A x + B w,
    y = C x + d w, the variance is d² + C P Cᵀ with P = A P Aᵀ + B Bᵀ, summed by doubling
    (P ← P + AₖPAₖᵀ, Aₖ ← Aₖ²) until Aₖ vanishes."""
    num = np.r_[np.zeros(len(den) - len(num)), num] / den[0]
    den = den / den[0]
    m = len(den) - 1
    d = num[0]
    if m == 0:
        return float(d * d)
    C = num[1:] - d * den[1:]
    A = np.zeros((m, m))
    A[0] = -den[1:]
    A[np.arange(1, m), np.arange(m - 1)] = 1.0
    P = np.zeros((m, m))
    P[0, 0] = 1.0
    Ak = A
    for _ in range(64):
        P = P + Ak @ P @ Ak.T
        Ak = Ak @ Ak
        if not np.abs(Ak).max() > 1e-14:
            break
    return float(d * d + C @ P @ C)


def z_power(k: int) -> Array:
    """z^k as a polynomial."""
    return np.r_[1.0, np.zeros(k)]
