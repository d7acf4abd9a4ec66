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
    output for a unit white input (`white_variances` of the one pair)."""
    return float(white_variances(num[None, :], den[None, :])[0])


def white_variances(num: Array, den: Array) -> Array:
    """`white_variance` of each row: ``num`` (B, k) and ``den`` (B, m + 1), k ≤ m + 1, B pairs
    of one shape → (B,). In controllable canonical form x' = A x + B w, y = C x + d w, the
    variance is d² + C P Cᵀ with P = A P Aᵀ + B Bᵀ, summed by doubling (P ← P + AₖPAₖᵀ,
    Aₖ ← Aₖ²) until Aₖ vanishes. Each row takes the arithmetic one pair alone takes (its own
    number of doublings, one matrix product per row and step), so a row's value does not
    depend on the others."""
    rows, width = den.shape
    num = np.concatenate([np.zeros((rows, width - num.shape[1])), num], axis=1) / den[:, :1]
    den = den / den[:, :1]
    m = width - 1
    d = num[:, 0]
    if m == 0:
        return np.asarray(d * d)
    C = num[:, 1:] - d[:, None] * den[:, 1:]
    A = np.zeros((rows, m, m))
    A[:, 0] = -den[:, 1:]
    A[:, np.arange(1, m), np.arange(m - 1)] = 1.0
    P = np.zeros((rows, m, m))
    P[:, 0, 0] = 1.0
    live = np.arange(rows)  # the rows whose Aₖ has not vanished
    for _ in range(64):
        Ak, Pk = A[live], P[live]
        P[live] = Pk + Ak @ Pk @ Ak.swapaxes(1, 2)
        A[live] = Ak = Ak @ Ak
        live = live[np.abs(Ak).max(axis=(1, 2)) > 1e-14]
        if not live.size:
            break
    return np.array([d[i] * d[i] + C[i] @ P[i] @ C[i] for i in range(rows)])


def largest_roots(polys: Array) -> Array:
    """max |root| of each row of ``polys`` (B, k) (highest power first; 0 for a constant):
    `numpy.roots`' companion matrices, their eigenvalues found together."""
    out = np.zeros(len(polys))
    plain = (polys[:, 0] != 0) & (polys[:, -1] != 0) & np.isfinite(polys).all(axis=1)
    k = polys.shape[1] - 1
    if k > 0 and plain.any():
        p = polys[plain]
        companion = np.zeros((len(p), k, k))
        companion[:, np.arange(1, k), np.arange(k - 1)] = 1.0
        companion[:, 0, :] = -p[:, 1:] / p[:, :1]
        out[plain] = np.abs(np.linalg.eigvals(companion)).max(axis=1)
    for i in np.flatnonzero(~plain):  # leading or trailing zeros, or what eigvals refuses
        out[i] = np.abs(np.roots(polys[i])).max(initial=0.0)
    return out


def z_power(k: int) -> Array:
    """z^k as a polynomial."""
    return np.r_[1.0, np.zeros(k)]
