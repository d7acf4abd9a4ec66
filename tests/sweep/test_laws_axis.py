"""controller.law as a sweep axis: a point per (law, delay) pair, laws batched together."""

from __future__ import annotations

import json

import pandas as pd
from typer.testing import CliRunner

from formctl.cli import app
from formctl.sweep.run import run_sweep


def test_a_sweep_of_law_by_delay_has_a_point_per_pair_judged_by_its_own_law(
    base, tmp_path, spec_of
):
    spec = spec_of(base, "controller.law=adaptive,integral", "plant.command_delay=0,0.05")
    # both laws of one delay in one batch: the law is a per-variant parameter of the kernels
    assert any({"adaptive", "integral"} <= {u[2][0] for u in t.units} for t in spec.tasks)
    outcome = run_sweep(spec, tmp_path, plots=False)
    df = pd.read_csv(outcome.folder / "points.csv")
    laws = df[df["variant"] != "baseline"]
    pairs = set(zip(laws["controller.law"], laws["plant.command_delay"], strict=True))
    assert pairs == {(law, d) for law in ("adaptive", "integral") for d in (0.0, 0.05)}
    assert (laws["variant"] == laws["controller.law"]).all()
    # The baseline ignores the law: one run per delay, shared by both laws' points.
    baseline = df[df["variant"] == "baseline"].set_index(["controller.law", "plant.command_delay"])
    for d in (0.0, 0.05):
        a, i = baseline.loc[("adaptive", d)], baseline.loc[("integral", d)]
        assert a["path_deviation_max_m"] == i["path_deviation_max_m"]
    summary = json.loads((outcome.folder / "summary.json").read_text())
    assert summary["variant"] == "law" and len(summary["point_regimes"]) == 4
    # 5 ticks of delay: k_i = 30 is past the integral law's edge (9.9 s⁻², formctl.stability
    # (25)) and its path deviation grows; Θ at μ = 0.05 is inside its own and holds.
    by = laws.set_index(["controller.law", "plant.command_delay"])["path_deviation_max_m"]
    assert by[("integral", 0.05)] > 3 * by[("integral", 0.0)]
    assert by[("adaptive", 0.05)] < 2 * by[("adaptive", 0.0)]
    # The report counts a point as passing when its own law passes, and tabulates each law.
    report = tmp_path / "report"
    got = CliRunner().invoke(
        app, ["report", str(outcome.folder), "--format", "md", "--out", str(report)]
    )
    assert got.exit_code == 0, got.output
    page = (report / "report.md").read_text()
    passing = int((laws["pass"]).sum())
    assert f"{passing}/4 points pass" in page
    assert "| integral: pass | integral: diverged |" in page


def test_a_ki_sweep_of_the_integral_law_predicts_its_upper_edge(base, spec_of):
    """The predicted bound of a k_i sweep is (25)'s edge, an upper one: 9.89 s⁻² for column3's
    forward channel at 5 ticks of command delay (docs/explanation/laws.md)."""
    from formctl.scenario import scenario_with
    from formctl.sweep.bound import predicted_bound

    s = scenario_with(base, {"controller.law": "integral", "plant.command_delay": 0.05})
    bound = predicted_bound(spec_of(s, "controller.ki=5,10,20"))
    assert bound is not None and abs(bound["controller.ki"] - 9.889) < 1e-3
    assert predicted_bound(spec_of(base, "controller.ki=5,10,20")) is None  # Θ ignores k_i
