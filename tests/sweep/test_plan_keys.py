"""formctl.sweep.keys: the grid's run keys give the plan the JSON digests give.

A plan keyed by the grid (`GridKeys`) must share exactly the runs whose `run_key` texts are
equal: the same batches, the same units and simulated variants, the same shared runs, on grids
of fields each law reads or ignores, seeds, nested and real-robot fields; where a point's
validation keeps an integer as a float, values it makes one are one run; where the grid cannot key
a point, the plan is the digests' plan.
"""

from __future__ import annotations

import pytest

from formctl.scenario import scenario_with
from formctl.sweep import plan as plan_module
from formctl.sweep.keys import DigestKeys, GridKeyError, GridKeys, ignored_by
from formctl.sweep.plan import _plan, plan

#: grid: (tokens, options, runs shared). Shared: a law's runs that differ only in fields it
#: ignores, once per seed (the baseline ignores mu and ki, the adaptive law ki, the integral
#: law mu, every law the real-robot section drive).
GRIDS = {
    "mu, baseline, 2 seeds": (["mu=logspace(-3,-1,7)"], {"seeds": 2}, 2 * 6),
    "mu × scale": (
        ["mu=0.0005,0.01,0.05,0.2", "scale=0.5,1"],
        {"seeds": 2, "batch_size": 6},
        2 * 2 * 3,  # a baseline per scale and seed
    ),
    "feedforward × mu": (["controller.feedforward=true,false", "mu=0.01,0.05"], {}, 2),
    "ki × mu, integral law": (
        ["controller.ki=0.5,1,2", "mu=0.01,0.05"],
        {"law": "integral"},
        3 + 5,  # an integral run per ki, one baseline
    ),
    "ki, adaptive law": (["controller.ki=0.5,1,2"], {}, 2 + 2),
    "a nested field": (["controller.differentiator.tau=0.02,0.05"], {}, 0),
    "a real-robot field × mu": (
        ["drive.stale_after=0.2,0.5,1", "mu=0.01,0.05"],
        {},
        4 + 5,  # an adaptive run per mu, one baseline
    ),
    "mu, no baseline": (["mu=0.01,0.02,0.05"], {"baseline": False}, 0),
}


def _spec(base, spec_of, tokens, options):
    options = dict(options)
    law = options.pop("law", None)
    if law is not None:
        base = scenario_with(base, {"controller.law": law})
    return spec_of(base, *tokens, **options)


def _described(spec, tasks):
    return (
        [(t.index, t.units, t.variants, t.work, t.memory, t.rows, t.params) for t in tasks],
        dict(spec.shared),
    )


@pytest.mark.parametrize("grid", GRIDS)
def test_the_grids_keys_share_what_the_digests_share(base, spec_of, monkeypatch, grid):
    tokens, options, shared = GRIDS[grid]
    spec = _spec(base, spec_of, tokens, options)
    assert GridKeys.of(spec) is not None
    reference = _described(spec, _plan(spec, DigestKeys(spec), as_values=False))

    def no_digests(spec):
        raise AssertionError("the grid's keys declined")

    monkeypatch.setattr(plan_module, "DigestKeys", no_digests)
    assert _described(spec, plan(spec)) == reference
    assert len(reference[1]) == shared


def test_what_each_law_ignores_is_shared_and_nothing_else(base, spec_of):
    """mu × ki on the integral law: its runs ignore μ, the baseline's both: 6 points give
    3 integral runs and 1 baseline."""
    tokens, options, _ = GRIDS["ki × mu, integral law"]
    spec = _spec(base, spec_of, tokens, options)
    assert sum(t.rows for t in spec.tasks) == 4
    assert ignored_by("controller.mu", "integral") and not ignored_by("controller.ki", "integral")
    assert ignored_by("drive.stale_after", "adaptive")
    assert not ignored_by("controller.differentiator.tau", "none")


def test_values_validation_makes_one_are_one_run(base, spec_of, monkeypatch):
    """disturbance.scale=1,1.0,2: the integer is kept as the float 1.0, so points 0 and 1
    are one scenario and their runs one run, as the digests find."""
    spec = spec_of(base, "disturbance.scale=1,1.0,2")
    reference = _described(spec, _plan(spec, DigestKeys(spec), as_values=False))
    monkeypatch.setattr(plan_module, "DigestKeys", None)
    assert _described(spec, plan(spec)) == reference
    assert spec.shared[(1, base.seed, "adaptive")] == (0, base.seed, "adaptive")


def test_a_point_the_grid_cannot_key_leaves_the_plan_to_the_digests(base, spec_of, monkeypatch):
    """A non-finite kept value (which pydantic writes as null, like any other) is not keyed by
    the grid; the plan then is the digests' plan."""
    spec = spec_of(base, "mu=0.01,0.02")
    point = spec.assignment(0)
    infinite = base.controller.model_copy(update={"mu": float("inf")})
    with pytest.raises(GridKeyError):
        GridKeys(spec).add(point, base.model_copy(update={"controller": infinite}))
    reference = _described(spec, _plan(spec, DigestKeys(spec), as_values=False))

    def declines(self, point, s):
        raise GridKeyError

    monkeypatch.setattr(GridKeys, "add", declines)
    assert _described(spec, plan(spec)) == reference


def test_a_swept_seed_or_law_is_keyed_by_the_digests(base, spec_of):
    assert GridKeys.of(spec_of(base, "seed=1,2,3")) is None
    assert GridKeys.of(spec_of(base, "controller.law=adaptive,integral")) is None
