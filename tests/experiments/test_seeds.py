"""`formctl run --seeds N`: the verdict over several noise seeds, each judged as its own run."""

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["time.duration=8", "time.settle=2"]
runner = CliRunner()


def run(out, *args, sets=()):
    argv = ["run", str(COLUMN3), "--json", "--no-plots", "--out", str(out), *args]
    for s in [*SHORT, *sets]:
        argv += ["--set", s]
    return runner.invoke(app, argv)


def folder_of(res):
    return Path(json.loads(res.stdout)["run_dir"])


def test_each_seed_of_the_spread_is_the_run_of_that_seed(tmp_path):
    res = run(tmp_path / "spread", "--seeds", "3")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["seeds"]["seeds"] == [1, 2, 3]
    rows = pd.read_csv(folder_of(res) / "seeds.csv")
    assert len(rows) == 6 and set(rows["variant"]) == {"adaptive", "baseline"}
    for seed in (1, 3):
        alone = run(tmp_path / f"seed{seed}", sets=[f"seed={seed}"])
        assert alone.exit_code == 0, alone.output
        for name, v in json.loads(alone.stdout)["variants"].items():
            row = rows[(rows["seed"] == seed) & (rows["variant"] == name)].iloc[0]
            for key in ("formation_error_max_pct", "path_deviation_max_m"):
                assert row[key] == pytest.approx(v[key], rel=1e-8)
            assert bool(row["pass"]) == v["pass"]
    # The worst case is the largest value over the seeds, and names its seed.
    a = rows[rows["variant"] == "adaptive"]
    worst = doc["seeds"]["variants"]["adaptive"]["worst"]["formation_error_max_pct"]
    top = a.loc[a["formation_error_max_pct"].idxmax()]
    assert worst == {"value": pytest.approx(top["formation_error_max_pct"]), "seed": top["seed"]}


def test_check_fails_when_one_seed_fails(tmp_path):
    probe = run(tmp_path / "probe", "--seeds", "4")
    assert probe.exit_code == 0, probe.output
    fe = pd.read_csv(folder_of(probe) / "seeds.csv").query("variant == 'adaptive'")
    errors = sorted(fe["formation_error_max_pct"])
    assert errors[0] < errors[-1]  # the seeds differ: the noise is theirs
    # A criterion between the best and the worst seed: the scenario's own seed may pass, the
    # spread does not, and --check says so.
    between = (errors[-2] + errors[-1]) / 2
    tight = [f"criteria.formation_error_pct={between}"]
    res = run(tmp_path / "tight", "--check", "--seeds", "4", sets=tight)
    assert res.exit_code == 1, res.output
    spread = json.loads(res.stdout)["seeds"]["variants"]["adaptive"]
    assert spread["passed"] == 3 and spread["runs"] == 4
    above = run(
        tmp_path / "loose",
        "--check",
        "--seeds",
        "4",
        sets=[f"criteria.formation_error_pct={errors[-1] * 1.01}"],
    )
    assert above.exit_code == 0, above.output


def test_seed_count_out_of_range_is_one_line(tmp_path):
    res = run(tmp_path, "--seeds", "0")
    assert res.exit_code == 2
    assert "--seeds 0" in res.output
    assert not any(tmp_path.iterdir())
