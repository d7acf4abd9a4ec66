"""formctl.scenario_update: a scenario with fields replaced, validated section by section, is
the scenario the whole validation gives, and a bad value is named as a ``--set`` names it."""

from __future__ import annotations

from pathlib import Path

import pytest

from formctl.errors import ScenarioError
from formctl.scenario import load_scenario
from formctl.scenario_update import _by_sections, revalidated, scenario_with

FILES = sorted(Path("scenarios").glob("*.yaml"))

#: Assignments a sweep or a drive makes: one leaf, nested leaves, two sections, a list, a path
#: through a list, an int for a float, text, a section's cross-field check.
GOOD = [
    {"controller.mu": 0.013},
    {"controller.mu": 1},
    {"controller.differentiator.tau": 0.02, "time.dt": 0.02},
    {"controller.differentiator.kind": "tracking", "disturbance.scale": 0.5},
    {"controller.A": [1.0, 1.0, 2.0]},
    {"disturbance.robots.0.v.bias": 0.01},
    {"plant.command_delay": 0.05, "sensing.noise_xy": 0.0},
    {"formation.spacing": 0.3},
    {"trajectory.speed": 0.08, "criteria.path_deviation_m": 0.02},
    {"controller.adaptive": False},
]
BAD = [
    {"controller.mu": -1.0},  # a field's bound
    {"controller.mu": True},  # strict: a bool is not a number
    {"controller.nu": 0.1},  # no such field (with its "did you mean")
    {"controller.A": [1.0, 1.0]},  # a section's own check
    {"formation.robots": 7},  # the scenario's check across sections
    {"time.duration": 1e9},  # a limit
    {"controller.mu.x": 1.0},  # through a value
]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
@pytest.mark.parametrize("values", GOOD)
def test_sections_validated_alone_give_the_whole_validations_scenario(path, values):
    base = load_scenario(path)
    try:
        whole = revalidated(base, values)
    except ScenarioError:  # not a valid change of this file: the next test's case
        with pytest.raises(ScenarioError):
            scenario_with(base, values)
        return
    fast = _by_sections(base, values)
    assert fast is not None  # section leaves never need the whole validation
    assert fast == whole
    assert fast.model_dump_json() == whole.model_dump_json()
    assert load_scenario(path) == base  # the base is left as it was


@pytest.mark.parametrize("values", BAD)
def test_a_bad_value_is_reported_as_the_whole_validation_reports_it(values):
    base = load_scenario("scenarios/column3.yaml")
    with pytest.raises(ScenarioError) as whole:
        revalidated(base, values)
    with pytest.raises(ScenarioError) as got:
        scenario_with(base, values)
    assert got.value.problems == whole.value.problems
    assert got.value.problems[0].startswith("--set ")


@pytest.mark.parametrize(
    "values", [{"seed": 3}, {"name": "x"}, {"robots": [{"axle": 0.05}]}, {"time": {"dt": 0.02}}]
)
def test_top_level_fields_and_whole_sections_are_validated_whole(values):
    base = load_scenario("scenarios/column3.yaml")
    assert _by_sections(base, values) is None
    assert scenario_with(base, values) == revalidated(base, values)


def test_untouched_sections_are_the_bases_own():
    base = load_scenario("scenarios/column3.yaml")
    s = scenario_with(base, {"controller.mu": 0.02})
    assert s.controller.mu == 0.02 and base.controller.mu == 0.05
    assert s.trajectory is base.trajectory and s.disturbance is base.disturbance
