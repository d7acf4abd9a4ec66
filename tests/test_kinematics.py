"""Wheel-speed conversion and the unicycle model (1), against hand-computed e-puck numbers."""

import numpy as np
import pytest

from formctl.kernels import wrap
from formctl.kinematics import (
    arc_step,
    saturate,
    step_length,
    unicycle_to_wheels,
    wheels_to_unicycle,
)

R, L = 0.0205, 0.053  # e-puck2 wheel radius and axle [m]


def test_step_length_is_circumference_over_steps():
    assert step_length(R) == pytest.approx(2 * np.pi * 0.0205 / 1000)  # 0.1288 mm
    assert step_length(R) == pytest.approx(1.288e-4, rel=1e-3)


def test_1000_steps_per_second_is_0129_m_per_s_and_spin_is_486_rad_per_s():
    v, w = wheels_to_unicycle(1000, 1000, R, L)
    assert v == pytest.approx(0.1288, rel=1e-3) and w == pytest.approx(0.0)
    v, w = wheels_to_unicycle(-1000, 1000, R, L)
    assert v == pytest.approx(0.0) and w == pytest.approx(4.86, rel=2e-3)


def test_conversion_round_trip_and_sign():
    left, right = unicycle_to_wheels(0.05, 1.0, R, L)
    assert right > left  # turning left: the right wheel is faster
    v, w = wheels_to_unicycle(left, right, R, L)
    assert (v, w) == pytest.approx((0.05, 1.0))


def test_saturation_keeps_curvature_and_limits_the_faster_wheel():
    v, w, sat = saturate(np.array([0.2, 0.01]), np.array([2.0, 0.1]), R, L, 1000)
    assert sat.tolist() == [True, False]
    left, right = unicycle_to_wheels(v, w, R, L)
    assert max(abs(left[0]), abs(right[0])) == pytest.approx(1000)
    assert w[0] / v[0] == pytest.approx(2.0 / 0.2)  # same curvature
    assert (v[1], w[1]) == pytest.approx((0.01, 0.1))


def test_arc_step_is_exact_against_fine_euler():
    x, y, p = np.zeros(2), np.zeros(2), np.array([0.3, -1.0])
    v, w = np.array([0.1, 0.08]), np.array([0.0, 2.5])
    ax, ay, ap = arc_step(x, y, p, v, w, 0.5)
    ex, ey, ep = x.copy(), y.copy(), p.copy()
    n = 200_000
    h = 0.5 / n
    for _ in range(n // 1000):  # Euler with 1000-step chunks, vectorised
        t = np.arange(1000)[:, None] * h
        ex = ex + (v * np.cos(ep + w * t) * h).sum(0)
        ey = ey + (v * np.sin(ep + w * t) * h).sum(0)
        ep = ep + w * 1000 * h
    assert np.allclose([ax, ay, ap], [ex, ey, ep], atol=1e-6)
    # A circle closes on itself: radius v/ω, one revolution in 2π/ω.
    cx, cy, cp = arc_step(
        np.zeros(1), np.zeros(1), np.zeros(1), np.array([0.1]), np.array([1.0]), 2 * np.pi
    )
    assert np.allclose([cx[0], cy[0]], [0, 0], atol=1e-12)


def test_wrap_angle():
    assert [wrap(a) for a in (3 * np.pi / 2, -3 * np.pi / 2, 0.1, 7.0)] == pytest.approx(
        [-np.pi / 2, np.pi / 2, 0.1, 7.0 - 2 * np.pi]
    )
