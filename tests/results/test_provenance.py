"""Every summary.json and sweep.yaml says what produced it (formctl, git, Python, libraries,
command line, host, start and end with their time zone); a formation of one has no formation
metrics."""

from __future__ import annotations

import json
import subprocess
from datetime import datetime
from pathlib import Path

import numpy as np
import yaml
from typer.testing import CliRunner

import formctl
from formctl.cli import app
from formctl.experiments.run import variants_of
from formctl.loop.runner import simulate
from formctl.results.schema import Provenance, RunSummary
from formctl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5"]


def _aware(stamp: str) -> datetime:
    t = datetime.fromisoformat(stamp)
    assert t.utcoffset() is not None, stamp  # a time zone, not a naive local time
    return t


def _check(p: dict, command_has: str) -> None:
    Provenance.model_validate(p)
    assert p["formctl"] == formctl.__version__
    assert p["python"].count(".") == 2 and p["libraries"]["numpy"] == np.__version__
    assert command_has in p["command"] and p["command"].startswith("formctl")
    assert p["host"]
    head = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    if (ROOT / ".git").exists() and head:
        assert p["git"]["commit"] == head and isinstance(p["git"]["dirty"], bool)


def test_a_runs_summary_holds_its_provenance(tmp_path, monkeypatch):
    argv = ["formctl", "run", "column3", "--no-plots"]
    monkeypatch.setattr("sys.argv", argv)
    res = CliRunner().invoke(app, [*argv[1:], "--out", str(tmp_path), *SHORT])
    assert res.exit_code == 0, res.output
    (folder,) = (tmp_path / "column3").iterdir()
    doc = json.loads((folder / "summary.json").read_text())
    _check(doc["provenance"], "formctl run column3")
    start, end = _aware(doc["provenance"]["started"]), _aware(doc["provenance"]["finished"])
    assert start <= end and _aware(doc["created"]) == start
    assert RunSummary.model_validate(doc).provenance is not None


def test_a_sweep_records_its_provenance_in_sweep_yaml_and_summary(tmp_path, monkeypatch):
    argv = ["formctl", "sweep", "mu=0.05,0.1", "--no-plots"]
    monkeypatch.setattr("sys.argv", argv)
    res = CliRunner().invoke(app, [*argv[1:], "--out", str(tmp_path), *SHORT])
    assert res.exit_code == 0, res.output
    (folder,) = [p for p in (tmp_path / "sweeps").rglob("sweep.yaml")]
    spec = yaml.safe_load(folder.read_text())
    _check(spec["provenance"], "formctl sweep mu=0.05,0.1")
    assert spec["provenance"]["finished"] is None  # written first; the summary has the end
    summary = json.loads((folder.parent / "summary.json").read_text())
    _check(summary["provenance"], "formctl sweep")
    assert _aware(summary["provenance"]["finished"]) >= _aware(spec["provenance"]["started"])
    # the base scenario's file, the built-in column3 here, lies in formctl's own checkout
    for doc in (spec, summary):
        assert doc["provenance"]["scenario_git"] == doc["provenance"]["git"]


def test_a_formation_of_one_has_no_formation_metrics_and_is_judged_by_its_path():
    s = load_scenario(None, ["formation.robots=1", "time.duration=4", "time.settle=1"])
    names, variants = variants_of(s)
    adaptive, baseline = simulate(variants, keep=False).summary()
    for v in (adaptive, baseline):
        for key in v:
            if key.startswith(("formation_error", "interdistance_error")):
                assert v[key] is None, key
        assert v["formation_pass"] is None and v["pass"] == v["path_pass"]
    assert adaptive["path_deviation_max_m"] is not None


def test_a_repositorys_state_is_its_commit_and_whether_a_tracked_file_changed(tmp_path):
    from formctl.results.provenance import git_state

    def git(*args: str) -> str:
        done = subprocess.run(["git", "-C", str(tmp_path), *args], capture_output=True,
                              text=True, check=True)  # fmt: skip
        return done.stdout.strip()

    git("init", "-q")
    git("config", "user.email", "lab@example.org")
    git("config", "user.name", "lab")
    (tmp_path / "lab.yaml").write_text("name: lab\n")
    assert git_state(tmp_path) is None  # no commit yet
    git("add", "lab.yaml")
    git("commit", "-q", "-m", "scenarios")
    head = git("rev-parse", "HEAD")
    (tmp_path / "notes.txt").write_text("untracked\n")
    assert git_state(tmp_path) == {"commit": head, "dirty": False}  # untracked files aside
    (tmp_path / "lab.yaml").write_text("name: changed\n")
    assert git_state(tmp_path) == {"commit": head, "dirty": True}
    assert git_state(tmp_path.parent / "nowhere") is None
