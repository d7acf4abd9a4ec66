"""Formation geometry and references from the leader's progress."""

import numpy as np
import pytest

from formctl.planning import Planner, formation_offsets
from formctl.scenario import FormationConfig, TrajectoryConfig
from formctl.trajectory import PathTable


def test_offsets_of_each_arrangement():
    col = formation_offsets(FormationConfig(kind="column", robots=3, spacing=0.2))
    assert col.tolist() == [[0, 0], [-0.2, 0], [-0.4, 0]]
    line = formation_offsets(FormationConfig(kind="line", robots=3, spacing=0.2))
    assert line.tolist() == [[0, 0], [0, -0.2], [0, -0.4]]
    wedge = formation_offsets(FormationConfig(kind="wedge", robots=5, spacing=0.2, angle=45))
    dist = np.hypot(*wedge.T)
    assert dist.tolist() == pytest.approx([0, 0.2, 0.2, 0.4, 0.4])
    assert np.sign(wedge[1:, 1]).tolist() == [1, -1, 1, -1]  # alternate left, right
    assert (wedge[1:, 0] < 0).all()  # all behind the leader
    custom = formation_offsets(FormationConfig(kind="custom", robots=2, offsets=[[-0.3, 0.1]]))
    assert custom.tolist() == [[0, 0], [-0.3, 0.1]]


def planner(kind="column", robots=3, path=None):
    path = path or TrajectoryConfig(kind="sinusoid", amplitude=0.25, wavelength=2, length=6)
    table = PathTable.build([path], before=2, after=2)
    off = formation_offsets(FormationConfig(kind=kind, robots=robots))[None]
    return Planner(table, np.array([0]), off, np.array([0.06])), table


def test_column_followers_sit_on_the_path_spacing_behind_the_leader():
    p, table = planner()
    x0, y0, _, _ = table.sample(np.array([1.0]))
    p.reset(x0, y0)
    ref = p.plan(10.0, x0, y0)
    # Leader follows the target at 0.06 m/s · 10 s; followers follow the leader's progress 1.0.
    assert ref.s[0, 0] == pytest.approx(0.6)
    assert ref.s[0, 1:].tolist() == pytest.approx([0.8, 0.6], abs=1e-6)
    px, py, _, _ = table.sample(ref.s[0, 1:])
    assert np.allclose(ref.x[0, 1:], px) and np.allclose(ref.y[0, 1:], py)
    speed = np.hypot(ref.vx, ref.vy)
    assert speed[0].tolist() == pytest.approx([0.06] * 3)  # a column moves at the path speed


def test_line_lane_offsets_are_perpendicular_to_the_path():
    p, table = planner(kind="line", path=TrajectoryConfig(kind="polyline", points=[[0, 0], [5, 0]]))
    p.reset(np.array([1.0]), np.array([0.0]))
    ref = p.plan(0.0, np.array([1.0]), np.array([0.0]))
    assert ref.x[0].tolist() == pytest.approx([0.0, 1.0, 1.0], abs=1e-6)
    assert ref.y[0].tolist() == pytest.approx([0.0, -0.2, -0.4], abs=1e-9)


def test_target_stops_at_the_end_of_the_path():
    p, table = planner()
    end_x, end_y, _, _ = table.sample(table.length)
    p.reset(end_x, end_y)
    ref = p.plan(1e4, end_x, end_y)
    assert ref.s[0, 0] == pytest.approx(table.length[0])
    assert np.hypot(ref.vx, ref.vy).max() == 0.0 and np.abs(ref.rate).max() == 0.0
