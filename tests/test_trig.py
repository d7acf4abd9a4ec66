"""The kernels' own sin, cos and atan2 (`formctl.kernels.sincos`, `arctan2`) against the C
library: within `kernels.TRIG_ULP` units in the last place of the result on dense grids and
random samples, the C99 edge cases exactly, NaN where the argument is out of range.

libm's sin, cos and atan2 are correctly rounded or within 1 ulp on glibc; a polynomial or a
range reduction that is wrong (a coefficient, a quadrant, a sign) misses by many orders of
magnitude more than 2 ulp, so the bound is tight enough to catch any real error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from formctl import kernels


@njit
def _sincos(x, s, c):
    for i in range(x.shape[0]):
        s[i], c[i] = kernels.sincos(x[i])


@njit
def _arctan2(y, x, out):
    for i in range(x.shape[0]):
        out[i] = kernels.arctan2(y[i], x[i])


def sincos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s, c = np.empty_like(x), np.empty_like(x)
    _sincos(x, s, c)
    return s, c


def arctan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty_like(x)
    _arctan2(y, x, out)
    return out


def ulps(got: np.ndarray, want: np.ndarray) -> float:
    """Largest |got − want| in units of the last place of want (subnormal spacing at zero)."""
    unit = np.spacing(np.abs(want)).clip(min=np.spacing(0.0))
    return float(np.max(np.abs(got - want) / unit))


@pytest.mark.parametrize("limit", [math.pi / 4, 10.0, 1e3, kernels.TRIG_RANGE])
def test_sin_and_cos_are_within_two_ulp_of_libm(limit):
    rng = np.random.default_rng(7)
    x = np.concatenate([np.linspace(-limit, limit, 400_001), rng.uniform(-limit, limit, 200_000)])
    # multiples of π/2 (and their neighbours): the reduction's hardest arguments
    k = np.arange(-2000, 2001) * (limit / 2000.0 // (math.pi / 2) or 1.0)
    near = np.concatenate([k * (math.pi / 2) + d for d in (0.0, 1e-9, -1e-9)])
    x = np.concatenate([x, near[np.abs(near) <= limit]])
    s, c = sincos(x)
    assert ulps(s, np.sin(x)) <= kernels.TRIG_ULP
    assert ulps(c, np.cos(x)) <= kernels.TRIG_ULP
    assert np.max(np.abs(s - np.sin(x))) <= 2.3e-16
    assert np.max(np.abs(c - np.cos(x))) <= 2.3e-16


def test_sin_and_cos_edge_cases():
    x = np.array([0.0, -0.0, 5e-324, -5e-324, 1e-300, math.pi, -math.pi, math.pi / 2])
    s, c = sincos(x)
    assert np.array_equal(s, np.sin(x)) and np.array_equal(np.signbit(s), np.signbit(np.sin(x)))
    assert ulps(c, np.cos(x)) <= kernels.TRIG_ULP
    # NaN and ±inf propagate (divergence detection relies on it); out of range gives NaN, never
    # a wrong number
    bad = np.array([np.nan, np.inf, -np.inf, 1.0001 * kernels.TRIG_RANGE, -1e22, 1e300])
    s, c = sincos(bad)
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))


def test_atan2_is_within_two_ulp_of_libm():
    rng = np.random.default_rng(11)
    n = 400_000
    y = rng.standard_normal(n) * np.exp(rng.uniform(-30, 30, n))
    x = rng.standard_normal(n) * np.exp(rng.uniform(-30, 30, n))
    a = np.linspace(-math.pi, math.pi, 400_001)  # every direction, unit length
    y = np.concatenate([y, np.sin(a), np.full(5, 1.0)])
    x = np.concatenate([x, np.cos(a), 1.0 + np.arange(5) * 1e-16])
    got = arctan2(y, x)
    assert ulps(got, np.arctan2(y, x)) <= kernels.TRIG_ULP
    assert np.max(np.abs(got - np.arctan2(y, x))) <= 4.5e-16


def test_atan2_edge_cases_are_c99s():
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.0, 5e-324, -1e300]
    y = np.repeat(special, len(special))
    x = np.tile(special, len(special))
    got, want = arctan2(y, x), np.arctan2(y, x)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    assert np.array_equal(np.signbit(got[ok]), np.signbit(want[ok]))
    assert ulps(got[ok], want[ok]) <= kernels.TRIG_ULP
