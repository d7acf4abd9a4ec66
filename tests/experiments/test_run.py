"""`formctl run` end to end: the paper's claims, results folders, determinism, divergence."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "formctl" / "scenarios"
runner = CliRunner()


def cli(*args):
    return runner.invoke(app, [str(a) for a in args])


def run_json(scenario, out, *sets):
    args = ["run", SCENARIOS / scenario, "--json", "--no-plots", "--out", out]
    for s in sets:
        args += ["--set", s]
    res = cli(*args)
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


@pytest.mark.parametrize("scenario", ["column3.yaml", "polyline3.yaml", "wedge5-spline.yaml"])
def test_paper_claims_hold_with_theta_and_fail_without(scenario, tmp_path):
    doc = run_json(scenario, tmp_path)
    a, b = doc["variants"]["adaptive"], doc["variants"]["baseline"]
    assert a["pass"] and a["formation_error_max_pct"] <= 5 and a["path_deviation_max_m"] <= 0.01
    assert not b["pass"]
    assert 0.03 <= b["path_deviation_max_m"] <= 0.08  # the paper's "about 0.05 m"
    assert b["formation_error_max_pct"] > 5
    assert not a["diverged"] and not b["diverged"]


def test_run_folder_holds_every_file_and_is_never_reused(tmp_path):
    res = cli(
        "run",
        SCENARIOS / "column3.yaml",
        "--out",
        tmp_path,
        "--set",
        "time.duration=6",
        "--set",
        "time.settle=2",
    )
    assert res.exit_code == 0, res.output
    assert "PASS" in res.stdout and "FAIL" in res.stdout
    res2 = cli(
        "run",
        SCENARIOS / "column3.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--set",
        "time.duration=6",
        "--set",
        "time.settle=2",
    )
    folders = sorted((tmp_path / "column3").iterdir())
    assert res2.exit_code == 0 and len(folders) == 2
    files = {p.name for p in folders[0].iterdir()}
    assert files == {
        "scenario.yaml",
        "timeseries.csv",
        "metrics.csv",
        "summary.json",
        "fig2_trajectories.png",
        "fig3a_deviations.png",
        "fig3b_heading_theta.png",
    }
    ts = pd.read_csv(folders[0] / "timeseries.csv")
    assert list(ts.columns[:3]) == ["t", "variant", "robot"]
    assert len(ts) == 2 * 3 * 600 and ts["t"].dtype == float
    metrics = pd.read_csv(folders[0] / "metrics.csv", dtype={"robot": "Int64"})
    # typed columns: a group row per variant marked by `group`, robots 0..2 as integers,
    # the verdict columns whole booleans (repeated on each row of the variant)
    assert metrics["group"].dtype == bool and metrics["group"].sum() == 2
    assert list(metrics[~metrics["group"]]["robot"]) == [0, 1, 2, 0, 1, 2]
    assert metrics[metrics["group"]]["robot"].isna().all()
    assert metrics["diverged"].dtype == bool and metrics["pass"].dtype == bool
    assert metrics["steady_ticks"].dtype == "int64"
    summary = json.loads((folders[0] / "summary.json").read_text())
    assert summary["backend"] == "sim" and summary["status"] == "complete"
    assert summary["disturbance_bounds"][0]["m_v_max"] == pytest.approx(0.035)
    # The resolved scenario reloads to the same experiment.
    again = load_scenario(folders[0] / "scenario.yaml")
    assert again.time.duration == 6 and again.controller.mu == 0.05


def test_same_scenario_and_seed_give_the_same_bytes(tmp_path):
    for out in ("a", "b"):
        assert (
            cli(
                "run",
                SCENARIOS / "column3.yaml",
                "--no-plots",
                "--out",
                tmp_path / out,
                "--set",
                "time.duration=8",
                "--set",
                "time.settle=2",
            ).exit_code
            == 0
        )
    a, b = (next((tmp_path / o / "column3").iterdir()) for o in ("a", "b"))
    for name in ("timeseries.csv", "metrics.csv", "scenario.yaml"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    other = run_json("column3.yaml", tmp_path / "c", "time.duration=8", "time.settle=2", "seed=2")
    first = json.loads((a / "summary.json").read_text())["variants"]["adaptive"]
    assert other["variants"]["adaptive"]["path_deviation_max_m"] != first["path_deviation_max_m"]


def test_overrides_reach_the_run(tmp_path):
    doc = run_json(
        "column3.yaml",
        tmp_path,
        "controller.mu=0.1",
        "disturbance.scale=2",
        "time.duration=20",
        "time.settle=10",
    )
    folder = Path(doc["run_dir"])
    s = load_scenario(folder / "scenario.yaml")
    assert s.controller.mu == 0.1 and s.disturbance.scale == 2
    assert doc["variants"]["baseline"]["path_deviation_max_m"] > 0.06  # twice the disturbance


def test_divergence_is_a_result_not_a_crash(tmp_path):
    doc = run_json(
        "column3.yaml", tmp_path, "controller.mu=0.0005", "time.duration=6", "time.settle=2"
    )
    a = doc["variants"]["adaptive"]
    assert a["diverged"] and not a["pass"] and 0 < a["diverged_at_s"] < 6
    assert not doc["variants"]["baseline"]["diverged"]
    ts = pd.read_csv(Path(doc["run_dir"]) / "timeseries.csv")
    assert np.isfinite(ts.select_dtypes("number").to_numpy()).all()
    assert ts[ts["variant"] == "adaptive"]["t"].max() < a["diverged_at_s"]
    checked = cli(
        "run",
        SCENARIOS / "column3.yaml",
        "--no-plots",
        "--check",
        "--out",
        tmp_path,
        "--set",
        "controller.mu=0.0005",
        "--set",
        "time.duration=6",
        "--set",
        "time.settle=2",
    )
    assert checked.exit_code == 1


def test_check_passes_on_the_paper_scenario(tmp_path):
    res = cli("run", SCENARIOS / "column3.yaml", "--no-plots", "--check", "--out", tmp_path)
    assert res.exit_code == 0, res.output


def test_interrupts_are_held_while_the_results_folder_is_written():
    import os
    import signal

    from formctl.cli.common import InterruptsHeld

    before = signal.getsignal(signal.SIGTERM)
    holder = InterruptsHeld("the test")
    with holder:
        os.kill(os.getpid(), signal.SIGTERM)  # held: the block goes on
        done = True
    assert done and holder.held == [signal.SIGTERM]
    assert signal.getsignal(signal.SIGTERM) is before
    with pytest.raises(KeyboardInterrupt), InterruptsHeld("the test"):
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)  # a second one abandons the block
