"""The results format has one owner: the metric table and the summary.json models."""

import json
import math

import numpy as np
import pydantic
import pytest

from formctl.experiments.run import parameters
from formctl.loop.metrics import MetricAccumulator
from formctl.results.schema import (
    BRIEF,
    JUDGED,
    METRICS,
    OUTCOME,
    TABLE,
    RunParameters,
    RunSummary,
    SweepSummary,
    VariantSummary,
    default_criteria,
    jsonable,
    metric,
)
from formctl.results.store import ResultFolder
from formctl.scenario import CriteriaConfig, load_scenario


def _accumulated_summary(diverged: bool = False) -> dict:
    acc = MetricAccumulator(1, 3, np.array([0.2]), np.array([[5.0, 0.01]]), dt=0.01)
    return acc.summary(np.array([diverged]), np.array([1.5]), np.array([True]))[0]


def test_every_metric_the_loop_computes_has_one_row_and_every_row_is_computed():
    """A metric added to the computation without its row (or the reverse) fails here."""
    keys = list(_accumulated_summary())
    assert keys == [m.key for m in METRICS] + list(OUTCOME)
    assert list(VariantSummary.model_fields) == [m.key for m in METRICS] + [
        "steady_ticks",
        "diverged",
        "diverged_at_s",
        "formation_pass",
        "path_pass",
        "passed",
    ]


def test_the_criteria_named_by_metrics_are_the_scenarios_criteria():
    assert set(JUDGED.values()) == set(CriteriaConfig.model_fields)
    assert default_criteria() == {"formation_error_pct": 5.0, "path_deviation_m": 0.01}
    assert JUDGED == {
        "formation_error_max_pct": "formation_error_pct",
        "path_deviation_max_m": "path_deviation_m",
    }


def test_the_comparison_table_rows_are_the_ones_the_readme_shows():
    assert [m.label for m in TABLE] == [
        "formation error, max",
        "formation error, RMS",
        "inter-robot distance error, max",
        "path deviation, max",
        "path deviation, RMS",
        "leader tracking error, max",
        "settle time",
        "|Θ − m| max, v",
        "|Θ − m| max, ω",
    ]
    assert {m.key for m in BRIEF} >= set(JUDGED)
    assert metric("path_deviation_max_m").fmt(0.0009447) == "0.0009447 m"
    assert metric("formation_error_max_pct").fmt(None) == "—"
    assert metric("settle_time_s").fmt(float("nan")) == "—"
    assert metric("formation_error_max_pct").axis == "formation error, max [% of spacing]"
    assert metric("path_deviation_rms_m").axis == "path deviation, RMS [m]"
    assert metric("not_a_metric").label == "not a metric"


def test_a_variant_summary_round_trips_and_keeps_pass_under_its_json_name():
    row = _accumulated_summary()
    doc = {"variants": {"adaptive": row}, "status": "complete", "unknown_future_key": 1}
    out = RunSummary.model_validate(doc).document()
    assert "unknown_future_key" not in out
    assert out["variants"]["adaptive"] == row
    assert list(out["variants"]["adaptive"])[-1] == "pass"
    # fields never given are not invented on write
    assert set(out) == {"variants", "status"}


def test_a_runs_parameters_are_typed_and_an_older_file_reads_with_what_it_has():
    s = load_scenario("formctl/scenarios/column3.yaml")
    given = parameters(s)
    assert list(given) == list(RunParameters.model_fields)  # every field, in the model's order
    row = _accumulated_summary()
    doc = RunSummary.model_validate({"variants": {"adaptive": row}, "parameters": given})
    assert doc.parameters.mu == 0.05 and doc.parameters.A[2][2] == 1.5
    assert doc.document()["parameters"] == given
    old = RunSummary.model_validate({"variants": {"adaptive": row}, "parameters": {"mu": 0.1}})
    assert old.parameters.given() == {"mu": 0.1} and old.parameters.spacing is None
    with pytest.raises(pydantic.ValidationError, match="robots"):
        RunSummary.model_validate({"variants": {}, "parameters": {"robots": "three"}})


def test_a_summary_that_breaks_the_format_does_not_validate():
    row = _accumulated_summary()
    with pytest.raises(pydantic.ValidationError, match="path_deviation_max_m"):
        RunSummary.model_validate({"variants": {"a": {**row, "path_deviation_max_m": "far"}}})
    with pytest.raises(pydantic.ValidationError, match="variants"):
        RunSummary.model_validate({"status": "complete"})
    with pytest.raises(pydantic.ValidationError, match="status"):
        SweepSummary.model_validate({"status": "half-done"})


def test_jsonable_gives_standard_json_for_numpy_and_non_finite_values():
    doc = {
        1: np.float64(0.5),
        "a": np.array([1.0, np.nan, np.inf]),
        "t": (np.int64(3), np.bool_(True)),
        "m": -math.inf,
        "plain": {"f": math.nan, "g": 0.25, "i": 2, "s": "x", "b": False, "n": None},
    }
    out = jsonable(doc)
    plain = {"f": None, "g": 0.25, "i": 2, "s": "x", "b": False, "n": None}
    assert out == {"1": 0.5, "a": [1.0, None, None], "t": [3, True], "m": None, "plain": plain}
    assert type(out["t"][0]) is int and type(out["t"][1]) is bool
    json.dumps(out, allow_nan=False)  # raises on NaN/inf


def test_result_files_hold_standard_json(tmp_path):
    folder = ResultFolder.create(tmp_path, "x")
    folder.write_json("summary.json", {"v": float("nan"), "w": np.float32(2.5)})
    folder.append_line("ledger.jsonl", {"rows": [{"m": float("inf")}]})
    assert json.loads((folder.path / "summary.json").read_text()) == {"v": None, "w": 2.5}
    assert "Infinity" not in (folder.path / "ledger.jsonl").read_text()
    assert "NaN" not in (folder.path / "summary.json").read_text()


def test_a_run_folder_is_written_in_the_format_its_readers_use(tmp_path):
    from pathlib import Path

    import pandas as pd

    from formctl.experiments.run import run_experiment
    from formctl.scenario import load_scenario

    scenario = Path(__file__).resolve().parents[2] / "formctl" / "scenarios" / "column3.yaml"
    s = load_scenario(scenario, ["time.duration=4", "time.settle=1"])
    outcome = run_experiment(s, tmp_path, plots=False)
    on_disk = json.loads((outcome.folder / "summary.json").read_text())
    assert on_disk == outcome.summary
    assert RunSummary.model_validate(on_disk).document() == on_disk
    groups = pd.read_csv(outcome.folder / "metrics.csv").query("robot == 'group'")
    for _, row in groups.iterrows():
        stored = on_disk["variants"][row["variant"]]
        for m in METRICS:
            if stored[m.key] is None:
                assert math.isnan(row[m.key])
            else:
                assert row[m.key] == pytest.approx(stored[m.key], rel=1e-8)
