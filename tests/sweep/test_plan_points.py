"""formctl.sweep.point_scenarios.PointScenarios: a grid point's scenario is `scenario_with`'s, each
section validated once per content, and everything it cannot decide is left to `scenario_with`."""

from __future__ import annotations

import itertools

import pytest

from formctl.errors import InputError, ScenarioError
from formctl.scenario import scenario_with
from formctl.sweep.keys import run_key
from formctl.sweep.point_scenarios import PointScenarios


def _grid(axes: dict[str, list[object]]) -> list[dict[str, object]]:
    return [dict(zip(axes, combo, strict=True)) for combo in itertools.product(*axes.values())]


@pytest.mark.parametrize(
    "axes",
    [
        {"controller.mu": [1e-4, 3.7e-3, 0.05, 1.0, 2]},  # an int for a float field
        {"controller.mu": [1e-3, 0.1], "formation.spacing": [0.1, 0.2, 0.3]},
        {"controller.mu": [1e-3, 0.1], "controller.differentiator.tau": [0.01, 0.05]},
        {"seed": [1, 2, 3]},  # a top-level field: scenario_with's whole validation
        {"trajectory.speed": [0.02, 0.05], "sensing.noise_xy": [0.0, 0.001]},
    ],
)
def test_each_point_is_scenario_withs_scenario(base, axes):
    """Field for field and run key for run key, on 1-D and 2-D grids, nested fields, fields of
    one section and of two; the fast road is taken for every point of a grid of section
    leaves."""
    points = PointScenarios(base, list(axes))
    for point in _grid(axes):
        got = points(point)
        want = scenario_with(base, point)
        if "seed" in point:
            assert got is None
            continue
        assert got is not None
        assert got == want and run_key(got) == run_key(want)


def test_a_section_a_swept_field_leaves_alone_is_validated_once_per_value(base, monkeypatch):
    """μ × spacing: 3 × 4 points validate 3 controllers and 4 formations, which the points of
    one value share (scenarios are never changed in place)."""
    calls: list[str] = []
    for section in (base.controller, base.formation):
        model = type(section)
        real = model.model_validate_json

        def counted(text, *a, real=real, name=model.__name__, **kw):
            calls.append(name)
            return real(text, *a, **kw)

        monkeypatch.setattr(model, "model_validate_json", counted)
    axes = {"controller.mu": [1e-3, 0.01, 0.1], "formation.spacing": [0.1, 0.15, 0.2, 0.3]}
    points = PointScenarios(base, list(axes))
    scenarios = [points(p) for p in _grid(axes)]
    assert sorted(calls) == ["ControllerConfig"] * 3 + ["FormationConfig"] * 4
    assert scenarios[0].formation is scenarios[4].formation  # same spacing, next μ
    assert scenarios[0].controller is scenarios[1].controller  # same μ, next spacing
    assert scenarios[0].formation.spacing == 0.1 and scenarios[4].controller.mu == 0.01


def test_a_1d_grid_keeps_no_section(base):
    """Each value of a 1-D grid is its own section: none is kept (memory flat in the points)."""
    points = PointScenarios(base, ["controller.mu"])
    for mu in (1e-3, 2e-3, 3e-3):
        assert points({"controller.mu": mu}).controller.mu == mu
    assert points._sections == {}


@pytest.mark.parametrize(
    "point",
    [
        {"controller.mu": -1.0},  # refused by the section
        {"controller.mu": "0.1"},  # a string is not a number in strict JSON mode
        {"controller.mu": float("nan")},
        {"controller.nope": 1.0},  # not in the section's data
        {"formation.robots": 0},  # refused by the section
    ],
)
def test_what_fails_is_left_to_scenario_with_which_names_it(base, point):
    assert PointScenarios(base, list(point))(point) is None
    ((key, _),) = point.items()
    with pytest.raises(ScenarioError, match=f"--set {key}="):
        scenario_with(base, point)


def test_a_bad_value_of_a_1d_grid_is_named_as_its_value(base, spec_of):
    with pytest.raises(InputError, match=r"^sweep controller.mu: value -0.5: "):
        spec_of(base, "mu=0.01,-0.5")
