"""formctl.sweep.grid: parameter names and value forms."""

from __future__ import annotations

import pytest

from formctl.errors import InputError
from formctl.sweep.grid import parse_values, resolve_param

# ---------------------------------------------------------------------------------- names


@pytest.mark.parametrize(
    ("name", "field"),
    [
        ("mu", "controller.mu"),
        ("dt", "time.dt"),
        ("spacing", "formation.spacing"),
        ("speed", "trajectory.speed"),
        ("noise", "sensing.noise_xy"),
        ("scale", "disturbance.scale"),
        ("controller.differentiator.tau", "controller.differentiator.tau"),
        ("robots.0.axle", "robots.0.axle"),
        ("disturbance.robots.1.v.bias", "disturbance.robots.1.v.bias"),
        ("controller.A", "controller.A"),
    ],
)
def test_parameter_names_resolve_to_dotted_fields(name, field):
    assert resolve_param(name) == field


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("controller.mux", "did you mean 'controller.mu'?"),
        ("mue", "did you mean 'mu'?"),
        ("contrller.mu", "did you mean 'controller.mu'?"),
        ("time.dtt", "did you mean 'time.dt'?"),
        ("controller", "is a section"),
        ("controller.mu.x", "controller.mu is a value"),
        ("robots.axle", "give an index"),
        ("zzz", "unknown field"),
    ],
)
def test_unknown_or_wrong_fields_are_named_with_a_hint(name, message):
    with pytest.raises(InputError) as exc:
        resolve_param(name)
    assert len(exc.value.problems) == 1
    assert message in exc.value.problems[0]


# ---------------------------------------------------------------------------------- values


def test_value_forms():
    assert parse_values("0.01,0.05, 0.1") == [0.01, 0.05, 0.1]
    assert parse_values("0:4:5") == [0, 1, 2, 3, 4]
    assert parse_values("0:1:3") == [0.0, 0.5, 1.0]
    assert parse_values("logspace(-2,0,3)") == [0.01, 0.1, 1.0]
    assert parse_values("logspace(-3, 0, 31)")[10] == 0.01  # rounded, not 0.010000000000000002
    assert parse_values("[0.5,0.5,1.5],[1, 1, 2]") == [[0.5, 0.5, 1.5], [1, 1, 2]]
    assert parse_values("lowpass,tracking") == ["lowpass", "tracking"]
    assert parse_values("1e-3") == [0.001]


@pytest.mark.parametrize(
    "text", ["", "1,,2", "logspace(a,0,3)", "logspace(0,1)", "0:1:x", "0:1:0", "0:1:2.5", "0:inf:3"]
)
def test_unreadable_values_are_input_errors(text):
    with pytest.raises(InputError):
        parse_values(text, "sweep controller.mu")


def test_plain_numbers_are_read_as_yaml_reads_them_without_a_yaml_parse():
    """The fast path of a long --values list (`grid._PLAIN_INT`/`_PLAIN_FLOAT`) gives the
    value (and type) `parse_yaml_value` gives, and leaves what YAML reads otherwise to YAML."""
    import numpy as np

    from formctl.scenario.reader import parse_yaml_value
    from formctl.sweep import grid

    texts = [repr(float(v)) for v in np.logspace(-300, 300, 301)]
    texts += ["1e5", "1E5", "+1e5", "-1.5e-3", ".5", ".5e3", "5.", "-5.", "1.e3", "+1.e3", "0."]
    texts += ["0", "-0", "+0", "12", "+12", "-12", "1.5E+10", "1e400", "0e0", "-0.5e-3"]
    slow = ["+.5", "-.5e3", "00.5", "010", "0x1f", "1_000", "1:30", ".inf", "1e", "true"]
    for text in texts + slow:
        fast = grid._PLAIN_INT.fullmatch(text) or grid._PLAIN_FLOAT.fullmatch(text)
        assert bool(fast) == (text in texts), text
        (value,) = grid.parse_values(text)
        expected = parse_yaml_value(text)
        assert type(value) is type(expected) and value == expected, (text, value, expected)
