"""formctl.sweep.spec: grids, bad input, the batch plan, the fingerprint."""

from __future__ import annotations

import pytest

from formctl.errors import InputError
from formctl.scenario import load_scenario
from formctl.sweep.spec import plan


def test_grid_is_a_cartesian_product_first_parameter_slowest(base, spec_of):
    spec = spec_of(base, "mu=0.01,0.1", "dt=0.01,0.02,0.05")
    points = list(spec.assignments())
    assert spec.points == 6 and len(points) == 6
    assert points[0] == {"controller.mu": 0.01, "time.dt": 0.01}
    assert points[1] == {"controller.mu": 0.01, "time.dt": 0.02}
    assert points[3] == {"controller.mu": 0.1, "time.dt": 0.01}
    assert spec.label == "column3-mu-dt"
    assert spec.seeds == [base.seed]
    assert spec_of(base, "mu=0.1", seeds=3).seeds == [base.seed, base.seed + 1, base.seed + 2]


def test_bare_shorthand_takes_default_values_and_values_option(base, spec_of):
    assert len(spec_of(base, "mu").grid["controller.mu"]) == 41
    assert spec_of(base, "mu", values="0.02,0.2").grid == {"controller.mu": [0.02, 0.2]}
    with pytest.raises(InputError, match="no values given"):
        spec_of(base, "controller.differentiator.tau")
    with pytest.raises(InputError, match="exactly one parameter"):
        spec_of(base, "mu", "dt", values="0.1")


@pytest.mark.parametrize(
    ("tokens", "message"),
    [
        (["mu=-1"], "greater than 0"),
        (["mu=abc"], "valid number"),
        (["mu=0.1,0.1"], "appears twice"),
        (["mu=0.1", "controller.mu=0.2"], "swept twice"),
        ([], "no parameter to sweep"),
        (["time.dt=2.5", "time.duration=4"], "sweep point 0 (time.dt=2.5, time.duration=4)"),
        (["time.duration=0.08"], "value 0.08: time: settle (3.0 s) must be shorter"),
        (["mu=logspace(-3,0,2000000)"], "pass --yes"),
        (["mu=logspace(-3,0,1001)", "dt=0:1:1001"], "1,002,001 runs"),
    ],
)
def test_bad_grids_fail_before_anything_runs(base, tokens, message, spec_of):
    with pytest.raises(InputError) as exc:
        spec_of(base, *tokens)
    assert len(exc.value.problems) == 1
    assert message in exc.value.problems[0]


# ---------------------------------------------------------------------------------- planning


def test_plan_groups_by_shape_and_bounds_batches(base, spec_of):
    spec = spec_of(base, "mu=0.01,0.02,0.05,0.1,0.2", "dt=0.01,0.02", batch_size=4)
    tasks = plan(spec)
    units = sorted((p, s) for t in tasks for p, s, _ in t.units)
    assert units == [(p, base.seed) for p in range(10)]
    for t in tasks:
        assert t.rows <= 4  # simulated runs: adaptive, and the baseline where not shared
        assert len({t.values_of(v)["time.dt"] for _, _, v in t.units}) == 1  # one shape group
    again = plan(spec)
    assert [[u[:2] for u in t.units] for t in again] == [[u[:2] for u in t.units] for t in tasks]
    # Without a baseline a batch holds twice the units.
    lean = plan(spec_of(base, "mu=0.01,0.02,0.05,0.1", baseline=False, batch_size=4))
    assert [len(t.units) for t in lean] == [4]


def test_fingerprint_covers_base_grid_seeds_and_baseline(base, spec_of, source):
    column3, short = source
    ref = spec_of(base, "mu=0.01,0.1").fingerprint
    assert spec_of(base, "mu=0.01,0.1").fingerprint == ref
    assert spec_of(base, "mu=0.01,0.2").fingerprint != ref
    assert spec_of(base, "mu=0.01,0.1", seeds=2).fingerprint != ref
    assert spec_of(base, "mu=0.01,0.1", baseline=False).fingerprint != ref
    other = load_scenario(column3, [*short, "trajectory.speed=0.05"])
    assert spec_of(other, "mu=0.01,0.1").fingerprint != ref
    assert spec_of(base, "mu=0.01,0.1", batch_size=2).fingerprint == ref  # plan detail only
