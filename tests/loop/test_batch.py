"""formctl.loop.batch: batches of one sweep share the path tables they would build alike."""

from __future__ import annotations

import numpy as np

from formctl.loop.batch import build_batch
from formctl.scenario import load_scenario, scenario_with
from formctl.trajectory import PathTable


def test_equal_geometry_reuses_the_table_other_geometry_builds_its_own():
    base = load_scenario("formctl/scenarios/column3.yaml")
    one = build_batch([scenario_with(base, {"controller.mu": m}) for m in (0.01, 0.02)])
    two = build_batch([scenario_with(base, {"trajectory.speed": 0.09})])  # speed: same table
    other = build_batch([scenario_with(base, {"trajectory.amplitude": 0.3})])
    assert two.paths is one.paths
    assert other.paths is not one.paths
    fresh = PathTable.build([base.trajectory], before=2.4, after=2.4)  # reach: 0.4 m + 2 m
    assert np.array_equal(one.paths.table, fresh.table)
    assert np.array_equal(one.paths.delta, fresh.delta)
    assert not np.array_equal(other.paths.table[:, 1], fresh.table[:, 1])


def test_shared_disturbance_sections_build_what_copies_build():
    """`Disturbance.build` builds the variants holding the very same section once: the values
    every variant sees are those of a build from equal copies."""
    from formctl.disturbance import Disturbance

    base = load_scenario("formctl/scenarios/column3.yaml")
    other = scenario_with(base, {"disturbance.scale": 0.5})
    shared = [base.disturbance, other.disturbance, base.disturbance, base.disturbance]
    copies = [c.model_copy(deep=True) for c in shared]
    a, b = Disturbance.build(shared, 3), Disturbance.build(copies, 3)
    t = np.linspace(0.0, 30.0, 7)
    assert np.array_equal(a(t), b(t))
    assert np.array_equal(a.index, b.index) and a.amplitude.shape[0] == 2
    assert np.array_equal(a(t)[:, 1], 0.5 * a(t)[:, 0])


def test_shared_plant_and_robot_sections_build_what_copies_build():
    """epuck3-real (delays, motor lag, wheel noise, efficiency terms) at four μ, its plant,
    robots and formation shared as a sweep's points share them, and one point with a slower
    motor: the batch's arrays are those of a batch whose every scenario holds its own deep
    copy, and each section's row is made once (`per_distinct`)."""
    from dataclasses import fields

    from formctl.loop.distinct import per_distinct

    base = load_scenario(
        "formctl/scenarios/epuck3-real.yaml",
        ["plant.efficiency=[{v: {bias: 0.8}}]", "plant.slip=[{bias: 0.01}]"],
    )
    shared = [scenario_with(base, {"controller.mu": m}) for m in (0.01, 0.02, 0.04, 0.08)]
    shared.append(scenario_with(base, {"plant.actuator_tau": 0.05}))
    copies = [s.model_copy(deep=True) for s in shared]
    a, b = build_batch(shared), build_batch(copies)
    for name in ("A", "mu", "lead", "ahead", "wheel_radius", "axle", "wheel_limit"):
        assert np.array_equal(getattr(a.params, name), getattr(b.params, name)), name
    assert np.array_equal(a.offsets, b.offsets)
    for f in fields(a.plant):
        x, y = getattr(a.plant, f.name), getattr(b.plant, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y), f.name
        elif hasattr(x, "bias"):  # the efficiency and slip signals: the values they give
            t = np.linspace(0.0, 20.0, 5)
            assert np.array_equal(x(t), y(t)), f.name
        else:
            assert x == y, f.name
    assert a.plant.tau.tolist() == [base.plant.actuator_tau] * 4 + [0.05]
    calls: list[int] = []
    rows = per_distinct(shared, lambda s: id(s.plant), lambda s: calls.append(1) or s.plant)
    assert len(calls) == 2 and rows[0] is rows[3] is shared[0].plant


def test_large_path_tables_are_not_kept(monkeypatch):
    from formctl.loop import batch

    monkeypatch.setattr(batch, "_PATHS_MAX_BYTES", 0)
    base = load_scenario("formctl/scenarios/column3.yaml")
    s = scenario_with(base, {"trajectory.amplitude": 0.21})
    assert build_batch([s]).paths is not build_batch([s]).paths
