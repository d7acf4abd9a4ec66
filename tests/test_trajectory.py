"""Arc-length parametrised paths: length, tangent, curvature, continuity, extensions."""

import numpy as np
import pytest
from scipy.integrate import quad

from formctl.scenario import TrajectoryConfig
from formctl.trajectory import PathTable, dense_points


def table(**kw):
    return PathTable.build([TrajectoryConfig(**kw)])


def test_sinusoid_arc_length_matches_the_integral():
    a, lam, length = 0.25, 2.0, 6.0
    t = table(kind="sinusoid", amplitude=a, wavelength=lam, length=length)
    k = 2 * np.pi / lam
    exact, _ = quad(lambda x: np.sqrt(1 + (a * k * np.cos(k * x)) ** 2), 0, length, limit=200)
    assert t.length[0] == pytest.approx(exact, abs=1e-3)


def test_sinusoid_heading_and_curvature_at_known_points():
    a, lam = 0.25, 2.0
    t = table(kind="sinusoid", amplitude=a, wavelength=lam, length=6.0)
    k = 2 * np.pi / lam
    x, y, h, kap = t.sample(np.array([0.0]))
    assert h[0] == pytest.approx(np.arctan(a * k), abs=1e-3)  # slope a·k at x = 0
    # At the crest x = λ/4 the curvature is −a k² and the heading 0.
    s_crest, _ = quad(lambda u: np.sqrt(1 + (a * k * np.cos(k * u)) ** 2), 0, lam / 4)
    x, y, h, kap = t.sample(np.array([s_crest]))
    assert x[0] == pytest.approx(lam / 4, abs=2e-3) and y[0] == pytest.approx(a, abs=1e-4)
    assert h[0] == pytest.approx(0.0, abs=2e-3)
    assert kap[0] == pytest.approx(-a * k**2, rel=0.02)


def test_polyline_with_fillets_has_the_geometric_length_and_is_continuous():
    r = 0.1
    t = table(kind="polyline", points=[[0, 0], [1, 0], [1, 1]], corner_radius=r)
    # Two legs of 1 m, a 90° corner: minus 2r of straight, plus a quarter circle.
    assert t.length[0] == pytest.approx(2 - 2 * r + np.pi * r / 2, abs=2e-3)
    s = np.linspace(0, t.length[0], 4000)
    x, y, h, kap = t.sample(s)
    steps = np.hypot(np.diff(x), np.diff(y))
    assert steps.max() < 1.01 * (s[1] - s[0])  # no jumps: position continuous
    assert np.abs(np.diff(h)).max() < 0.01  # heading continuous through the fillet
    assert kap.max() == pytest.approx(1 / r, rel=0.05)


def test_sharp_polyline_corner_keeps_the_waypoint():
    t = table(kind="polyline", points=[[0, 0], [1, 0], [1, 1]], corner_radius=0)
    assert t.length[0] == pytest.approx(2.0, abs=2e-3)
    x, y, _, _ = t.sample(np.array([1.0]))
    assert (x[0], y[0]) == pytest.approx((1.0, 0.0), abs=2e-3)


def test_spline_passes_through_its_points():
    pts = [[0, 0], [1, 0.5], [2, 0], [3, -0.5]]
    dense = dense_points(TrajectoryConfig(kind="spline", points=pts))
    for p in pts:
        assert np.hypot(*(dense - p).T).min() < 1e-3


def test_straight_extensions_beyond_the_ends():
    t = PathTable.build([TrajectoryConfig(kind="polyline", points=[[0, 0], [1, 0]])], before=2)
    x, y, h, kap = t.sample(np.array([-0.5, 1.5]))
    assert x.tolist() == pytest.approx([-0.5, 1.5], abs=1e-6)
    assert y.tolist() == pytest.approx([0, 0], abs=1e-9) and kap.tolist() == [0.0, 0.0]
