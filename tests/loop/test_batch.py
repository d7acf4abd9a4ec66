"""formctl.loop.batch: batches of one sweep share the path tables they would build alike."""

from __future__ import annotations

import numpy as np

from formctl.loop.batch import build_batch
from formctl.scenario import load_scenario
from formctl.scenario_update import scenario_with
from formctl.trajectory import PathTable


def test_equal_geometry_reuses_the_table_other_geometry_builds_its_own():
    base = load_scenario("scenarios/column3.yaml")
    one = build_batch([scenario_with(base, {"controller.mu": m}) for m in (0.01, 0.02)])
    two = build_batch([scenario_with(base, {"trajectory.speed": 0.09})])  # speed: same table
    other = build_batch([scenario_with(base, {"trajectory.amplitude": 0.3})])
    assert two.paths is one.paths
    assert other.paths is not one.paths
    fresh = PathTable.build([base.trajectory], before=2.4, after=2.4)  # reach: 0.4 m + 2 m
    assert np.array_equal(one.paths.table, fresh.table)
    assert np.array_equal(one.paths.delta, fresh.delta)
    assert not np.array_equal(other.paths.table[:, 1], fresh.table[:, 1])
