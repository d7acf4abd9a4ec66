"""formctl.scenario.overrides: a scenario with fields replaced, validated section by section, is
the scenario the whole validation gives, and a bad value is named as a ``--set`` names it."""

from __future__ import annotations

from pathlib import Path

import pytest

from formctl.errors import ScenarioError
from formctl.scenario import load_scenario
from formctl.scenario.overrides import _by_sections, revalidated, scenario_with

FILES = sorted(Path("formctl/scenarios").glob("*.yaml"))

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
    base = load_scenario("formctl/scenarios/column3.yaml")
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
    base = load_scenario("formctl/scenarios/column3.yaml")
    assert _by_sections(base, values) is None
    assert scenario_with(base, values) == revalidated(base, values)


def test_untouched_sections_are_the_bases_own():
    base = load_scenario("formctl/scenarios/column3.yaml")
    s = scenario_with(base, {"controller.mu": 0.02})
    assert s.controller.mu == 0.02 and base.controller.mu == 0.05
    assert s.trajectory is base.trajectory and s.disturbance is base.disturbance


def _leaves(data: object, prefix: str = "") -> list[str]:
    """Every dotted path to a value in a dumped scenario (list items by index)."""
    if isinstance(data, dict):
        return [p for k, v in data.items() for p in _leaves(v, f"{prefix}{k}.")]
    if isinstance(data, list) and data:
        return [p for i, v in enumerate(data) for p in _leaves(v, f"{prefix}{i}.")]
    return [prefix[:-1]]


_NONE = object()


def _child(node: object, part: str) -> object:
    if isinstance(node, dict):
        return node.get(part, _NONE)
    if isinstance(node, list) and part.isdigit() and int(part) < len(node):
        return node[int(part)]
    return _NONE


def test_any_value_at_any_field_gives_what_the_whole_validation_gives():
    """Hypothesis: a value of any kind (numbers out of range, NaN, text, null, lists) at any
    field of every bundled scenario, or at a field that does not exist: `scenario_with` and the
    whole validation agree on the scenario, or on the problem they report."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    bases = [load_scenario(path) for path in FILES]
    leaves = {id(b): _leaves(b.model_dump(mode="json")) for b in bases}
    paths = sorted({p for b in bases for p in leaves[id(b)]})
    paths += ["controller.nu", "time.dt.x", "plant.efficiency.0.v", "formation"]
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**6), 10**6),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0.0, 0.02, 0.5, 3, "lowpass", "column", "x"]),
    )
    values = st.one_of(scalars, st.lists(scalars, max_size=3))

    @settings(
        max_examples=300,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def near(current: object) -> st.SearchStrategy[object]:
        """Values like the one there: mostly valid, so the section path is exercised."""
        if type(current) is float:
            return st.sampled_from([current, current * 0.5, current * 2.0, current + 0.01])
        if type(current) is int:
            return st.sampled_from([current, current + 1, max(current - 1, 0)])
        return st.just(current)

    @given(st.sampled_from(bases), st.data())
    def agree(base, data):
        dumped = base.model_dump(mode="json")
        assignments = {}
        own = st.sampled_from(leaves[id(base)])  # mostly its own fields, some of others'
        fields = st.one_of(own, own, st.sampled_from(paths))
        for path in data.draw(st.lists(fields, min_size=1, max_size=3)):
            node: object = dumped
            for part in path.split("."):
                node = _child(node, part)
            assignments[path] = data.draw(
                st.one_of(near(node), near(node), near(node), values)
                if node is not _NONE
                else values
            )
        try:
            whole = revalidated(base, assignments)
        except ScenarioError as exc:
            with pytest.raises(ScenarioError) as got:
                scenario_with(base, assignments)
            assert got.value.problems == exc.problems
            return
        assert scenario_with(base, assignments).model_dump_json() == whole.model_dump_json()

    agree()
