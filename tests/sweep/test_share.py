"""formctl.sweep.plan: identical runs are simulated once and shared; the results do not change."""

from __future__ import annotations

import json

from formctl.experiments.run import variants_of
from formctl.sweep.keys import run_key
from formctl.sweep.plan import plan
from formctl.sweep.run import LEDGER, run_sweep


def test_the_baseline_ignores_mu_the_adaptive_variant_does_not(base):
    fast = base.model_copy(update={"controller": base.controller.model_copy(update={"mu": 0.2})})
    ad, bl = variants_of(base)[1]
    ad2, bl2 = variants_of(fast)[1]
    assert run_key(bl) == run_key(bl2)  # Θ ≡ 0: μ never enters the loop
    assert run_key(ad) != run_key(ad2)
    assert run_key(bl) != run_key(bl.model_copy(update={"seed": 7}))  # the noise differs
    renamed = base.model_copy(update={"name": "other", "description": "x"})
    assert run_key(renamed) == run_key(base)  # the folder name is not an input of the loop


def test_shared_runs_give_byte_identical_points_and_half_the_runs(base, tmp_path, spec_of):
    """μ × scale with 2 seeds: 4 μ × 2 scales × 2 seeds = 16 units; every run simulated is 32,
    shared are 16 adaptive + one baseline per (scale, seed) = 20."""
    tokens = ["mu=0.0005,0.01,0.05,0.2", "scale=0.5,1"]
    full = spec_of(base, *tokens, seeds=2, batch_size=6)
    full.tasks = plan(full, share=False)
    assert sum(t.rows for t in full.tasks) == 32 and not full.shared
    lean = spec_of(base, *tokens, seeds=2, batch_size=6)
    assert sum(t.rows for t in lean.tasks) == 20 and len(lean.shared) == 12
    a = run_sweep(full, tmp_path / "a", plots=False).folder
    b = run_sweep(lean, tmp_path / "b", plots=False).folder
    assert (a / "points.csv").read_bytes() == (b / "points.csv").read_bytes()
    ledger = [json.loads(line) for line in (b / LEDGER).read_text().splitlines()]
    assert sum(len(e["rows"]) for e in ledger) == 20  # the ledger holds each run once
    assert all(sum(len(v) for v in t.variants or []) == t.rows <= 6 for t in lean.tasks)


def test_the_plan_of_many_points_holds_a_couple_of_hundred_bytes_a_point(base, spec_of):
    """10⁴ μ points without the baseline: what the plan holds per point (its unit: the point
    number, a tuple of its value, a list slot each in its task; the grid's float: ≈ 140 B;
    the tasks and their shared variant lists are a few per 128 points) and its peak while
    planning (the keys as 16-byte digests, the costs and the runs' numbers in arrays, then the
    units, each rewritten in place): measured 216 and 484 B. The plan of a dict of values per
    point and dicts of keys and costs held 398 B and peaked at 816 B."""
    import tracemalloc

    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        spec = spec_of(base, "mu=logspace(-4,0,10000)", baseline=False)
        held, peak = (m - before for m in tracemalloc.get_traced_memory())
    finally:
        tracemalloc.stop()
    assert sum(len(t.units) for t in spec.tasks) == 10_000 and not spec.shared
    assert held / 10_000 < 300, held / 10_000
    assert peak / 10_000 < 560, peak / 10_000


def test_the_plans_key_text_is_run_keys_text():
    """`_KeyText` joins the JSON of each section, kept by the section's object, into run_key's
    text: on every bundled scenario, its variants, robots listed or not, sections shared with a
    base or not, the same text in every order of calls."""
    from pathlib import Path

    from formctl.scenario import load_scenario, scenario_with
    from formctl.sweep.keys import _KeyText

    text = _KeyText()
    scenarios = []
    for path in sorted(Path("formctl/scenarios").glob("*.yaml")):
        base = load_scenario(path)
        for values in ({}, {"controller.mu": 0.02}, {"robots.0.port": "/dev/ttyX", "seed": 4}):
            scenarios += variants_of(scenario_with(base, values))[1]
    for s in scenarios + scenarios[::-1]:
        assert text(s) + b"/seed=%d" % s.seed == run_key(s)
