"""`formctl report --json`: what the report reads from the fixture folders (`folders`) —
every folder once, verdicts against each run's own criteria, improvement factors, the states of
unfinished and broken folders, sweeps with and without their summary's fields."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from .folders import Tree, cli


def entry(index: dict[str, Any], path: Path) -> dict[str, Any]:
    (e,) = [e for e in index["entries"] if Path(e["path"]) == path]
    return e


def summary_of(run: Path) -> dict[str, Any]:
    return json.loads((run / "summary.json").read_text())


# ------------------------------------------------------------------------------------------
# the index


def test_every_folder_is_listed_once_newest_first(tree: Tree, index: dict[str, Any]) -> None:
    paths = [Path(e["path"]) for e in index["entries"]]
    expected = [
        tree.plotted,
        tree.mu01,
        tree.strict,
        tree.diverged,
        tree.interrupted,
        tree.crashed,
        tree.broken,
        tree.junk,
        tree.sweep_full,
        tree.sweep_bare,
        tree.sweep_running,
        tree.sweep_2d,
    ]
    assert sorted(paths) == sorted(expected)
    dated = [e["created"] for e in index["entries"] if e["created"]]
    assert dated == sorted(dated, reverse=True)
    assert index["counts"]["run"] == 7 and index["counts"]["sweep"] == 4


def test_verdicts_follow_each_runs_own_criteria(tree: Tree, index: dict[str, Any]) -> None:
    for run in (tree.plotted, tree.mu01, tree.strict):
        e, s = entry(index, run), summary_of(run)
        assert e["state"] == "complete"
        for variant, v in s["variants"].items():
            want = "PASS" if v["pass"] else "FAIL"
            assert e["verdicts"][variant] == want, (run, variant)
        assert e["verdict"] == e["verdicts"]["adaptive"]
    assert entry(index, tree.plotted)["verdict"] == "PASS"
    assert entry(index, tree.plotted)["verdicts"]["baseline"] == "FAIL"
    strict = entry(index, tree.strict)
    assert strict["criteria"]["path_deviation_m"] == 0.0005
    assert strict["verdict"] == "FAIL"  # same numbers as a passing run, stricter criterion
    assert strict["metrics"]["adaptive"]["path_deviation_max_m"] > 0.0005


def test_improvement_factor_is_baseline_over_adaptive(tree: Tree, index: dict[str, Any]) -> None:
    e, s = entry(index, tree.plotted), summary_of(tree.plotted)["variants"]
    a, b = s["adaptive"], s["baseline"]
    assert e["improvement"]["path_deviation"] == pytest.approx(
        b["path_deviation_max_m"] / a["path_deviation_max_m"]
    )
    assert e["improvement"]["formation_error"] == pytest.approx(
        b["formation_error_max_pct"] / a["formation_error_max_pct"]
    )
    assert e["improvement"]["path_deviation"] > 5
    assert e["parameters"]["mu"] == 0.05 and e["parameters"]["A_diag"] == [0.5, 0.5, 1.5]
    assert e["parameters"]["m_v_max"] == pytest.approx(0.035)
    assert entry(index, tree.mu01)["parameters"]["m_omega_max"] == pytest.approx(0.45 * 1.5)


def test_diverged_interrupted_incomplete_and_unreadable(tree: Tree, index: dict[str, Any]) -> None:
    div = entry(index, tree.diverged)
    assert div["state"] == "complete" and div["verdict"] == "DIVERGED"
    assert div["metrics"]["adaptive"]["diverged_at_s"] > 0
    assert div["improvement"]["path_deviation"] is None  # no factor against a diverged variant
    stopped = entry(index, tree.interrupted)
    assert stopped["state"] == "interrupted" and stopped["verdict"] == "INTERRUPTED"
    assert "stopped after" in stopped["reason"]
    crashed = entry(index, tree.crashed)
    assert crashed["state"] == "incomplete" and crashed["verdict"] == "INCOMPLETE"
    assert crashed["metrics"]["adaptive"]["path_deviation_max_m"] == pytest.approx(
        summary_of(tree.plotted)["variants"]["adaptive"]["path_deviation_max_m"]
    )
    assert crashed["parameters"]["mu"] == 0.05  # from scenario.yaml
    broken = entry(index, tree.broken)
    assert broken["state"] == "unreadable" and "summary.json: not valid JSON" in broken["reason"]
    junk = entry(index, tree.junk)
    assert junk["state"] == "unreadable" and "not a run or sweep folder" in junk["reason"]


def test_sweeps_complete_bare_running_and_diverged(tree: Tree, index: dict[str, Any]) -> None:
    full = entry(index, tree.sweep_full)  # 2 of its 6 points pass: PARTIAL, never PASS
    assert full["state"] == "complete" and full["verdict"] == "PARTIAL"
    assert full["points"] == 6 and full["diverged"] == 2 and full["points_passing"] == 2
    assert full["stable_interval"] == {"low": 0.01, "high": 0.5} and full["computed"] == []
    assert full["plots"] == ["sweep.png"]
    bare = entry(index, tree.sweep_bare)  # no plots, no stable interval / best in summary.json
    assert bare["state"] == "complete"
    assert bare["stable_interval"] == {"low": 0.01, "high": 0.5}
    assert bare["best"]["controller.mu"] == 0.01
    assert set(bare["computed"]) == {"stable_interval", "best"}
    running = entry(index, tree.sweep_running)
    assert running["state"] == "incomplete" and running["verdict"] == "INCOMPLETE"
    assert any("3 finished batches (12 rows)" in n for n in running["notes"])
    assert running["points"] == 3 and "points" in running["computed"]
    assert running["params"] == ["controller.mu"] and running["seeds"] == [1, 2]
    two = entry(index, tree.sweep_2d)
    assert two["params"] == ["controller.mu", "time.dt"]
    assert two["points"] == 6 and two["diverged"] == 2 and two["points_passing"] == 4


def test_subset_of_folders(tree: Tree) -> None:
    doc = json.loads(cli("report", str(tree.root / "sweeps"), str(tree.plotted), "--json").stdout)
    kinds = sorted(e["kind"] for e in doc["entries"])
    assert kinds == ["run", "sweep", "sweep", "sweep", "sweep"]


def test_unknown_path_is_an_input_error(tmp_path: Path) -> None:
    result = cli("report", str(tmp_path / "nope"), ok=False)
    assert result.exit_code == 2
    assert "no such file or folder" in result.output


def test_summary_that_does_not_validate_is_unreadable_with_the_reason(
    tree: Tree, tmp_path: Path
) -> None:
    run = tmp_path / "column3" / "20200101-000002"
    shutil.copytree(tree.plotted, run)
    doc = summary_of(run)
    doc["variants"]["adaptive"]["path_deviation_max_m"] = "small"
    (run / "summary.json").write_text(json.dumps(doc))
    no_variants = tmp_path / "column3" / "20200101-000003"
    shutil.copytree(tree.mu01, no_variants)
    doc = summary_of(no_variants)
    del doc["variants"]
    (no_variants / "summary.json").write_text(json.dumps(doc))
    sweep = tmp_path / "sweeps" / "column3-mu" / tree.sweep_full.name
    shutil.copytree(tree.sweep_full, sweep)
    doc = json.loads((sweep / "summary.json").read_text())
    doc["points"] = "six"
    (sweep / "summary.json").write_text(json.dumps(doc))
    index = json.loads(cli("report", str(tmp_path), "--json").stdout)
    assert [e["state"] for e in index["entries"]] == ["unreadable"] * 3
    assert entry(index, run)["reason"] == (
        "summary.json: variants.adaptive.path_deviation_max_m: "
        "Input should be a valid number, unable to parse string as a number"
    )
    assert entry(index, no_variants)["reason"] == "summary.json: variants: Field required"
    assert entry(index, sweep)["kind"] == "sweep"
    assert entry(index, sweep)["reason"] == (
        "summary.json: points: Input should be a valid integer, unable to parse string as an "
        "integer"
    )


def test_unknown_summary_fields_are_ignored(tree: Tree, tmp_path: Path) -> None:
    """A summary.json of a later version (more fields, a new metric) still reads."""
    run = tmp_path / "column3" / tree.strict.name
    shutil.copytree(tree.strict, run)
    doc = summary_of(run)
    doc["calibration"] = {"camera": "overhead"}
    doc["variants"]["adaptive"]["jerk_max"] = 3.5
    (run / "summary.json").write_text(json.dumps(doc))
    e = entry(json.loads(cli("report", str(run), "--json").stdout), run)
    assert e["state"] == "complete" and e["notes"] == []
    assert e["verdict"] == "FAIL"  # its own criteria still apply
    assert e["metrics"]["adaptive"]["path_deviation_max_m"] == pytest.approx(
        doc["variants"]["adaptive"]["path_deviation_max_m"]
    )
    assert "jerk_max" not in e["metrics"]["adaptive"]
