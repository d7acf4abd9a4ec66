"""`scenario_with_checked`, the batch's rebuild of a point the plan validated: the same scenario
as a validated `scenario_with`, by copying, and a fallback wherever a copy could differ."""

from __future__ import annotations

import pytest

from formctl.scenario import load_scenario, scenario_with, scenario_with_checked

BASE = load_scenario("formctl/scenarios/column3.yaml")


@pytest.mark.parametrize(
    "values",
    [
        {"controller.mu": 0.013},
        {"controller.mu": 0.02, "plant.command_delay": 0.05, "seed": 7},
        {"controller.differentiator.kind": "tracking", "disturbance.scale": 0.5},
        {"controller.adaptive": False, "time.dt": 0.02},
    ],
)
def test_scalar_leaves_are_copied_into_the_validated_scenario(values):
    checked = scenario_with_checked(BASE, values)
    assert checked == scenario_with(BASE, values)
    assert load_scenario("formctl/scenarios/column3.yaml") == BASE  # the base is left as it was


@pytest.mark.parametrize(
    "values",
    [
        {"controller.mu": 1},  # an int for a float: validation makes it 1.0
        {"sensing.rate": 20.0},  # None before: no leaf of that type to replace
        {"controller.A": [1.0, 1.0, 2.0]},  # a list
        {"disturbance.robots.0.v.bias": 0.01},  # a path through a list
    ],
)
def test_anything_else_is_validated(values):
    checked = scenario_with_checked(BASE, values)
    assert checked == scenario_with(BASE, values)
    assert checked.model_dump() == scenario_with(BASE, values).model_dump()


def test_an_int_for_a_float_field_comes_back_a_float():
    assert type(scenario_with_checked(BASE, {"controller.mu": 1}).controller.mu) is float
