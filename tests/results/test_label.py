"""Runs one can name and find again: ``--name``, ``--tag`` and ``--note`` of `formctl run` in
summary.json, the folder's name and the report, and the commit of the repository holding the
scenario file in the provenance, beside formctl's own."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from formctl.cli import app
from formctl.results.store import slug

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5", "--no-plots"]
runner = CliRunner()


def _git(repo: Path, *args: str) -> str:
    env = {"GIT_AUTHOR_NAME": "lab", "GIT_AUTHOR_EMAIL": "lab@example.org",
           "GIT_COMMITTER_NAME": "lab", "GIT_COMMITTER_EMAIL": "lab@example.org",
           "HOME": str(repo), "PATH": "/usr/bin:/bin:/usr/local/bin"}  # fmt: skip
    done = subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, env=env, check=True
    )
    return done.stdout.strip()


def _run(scenario: Path, out: Path, *extra: str) -> dict:
    res = runner.invoke(app, ["run", str(scenario), "--out", str(out), *SHORT, *extra])
    assert res.exit_code == 0, res.output
    (folder,) = (out / "column3").iterdir()
    doc = json.loads((folder / "summary.json").read_text())
    assert doc["run_dir"] == str(folder)
    return doc


def test_name_tags_and_note_are_in_the_summary_the_folder_name_and_the_report(tmp_path):
    doc = _run(
        COLUMN3, tmp_path / "results",
        "--name", "μ = 0.05, tuned", "--tag", "paper", "--tag", "fig2", "--tag", "paper",
        "--note", "first try <b>",
    )  # fmt: skip
    assert (doc["name"], doc["tags"], doc["note"]) == ("μ = 0.05, tuned", ["paper", "fig2"],
                                                        "first try <b>")  # fmt: skip
    folder = Path(doc["run_dir"])
    assert folder.name.endswith("-0.05-tuned") and len(folder.name) == len(
        "20261224-061958-0.05-tuned"
    )
    report = tmp_path / "report"
    res = runner.invoke(
        app, ["report", "--results", str(tmp_path / "results"), "--format", "md", "--out",
              str(report), "--no-regenerate"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    page = (report / "report.md").read_text()
    assert "“μ = 0.05, tuned” · tags: paper, fig2" in page
    assert "Note: first try \\<b\\>" in page  # escaped, not markup


def test_a_run_without_them_has_no_such_fields_and_a_bare_stamp(tmp_path):
    doc = _run(COLUMN3, tmp_path)
    assert not {"name", "tags", "note"} & set(doc)
    assert re.fullmatch(r"\d{8}-\d{6}", Path(doc["run_dir"]).name)


@pytest.mark.parametrize(
    ("name", "expect"),
    [("μ = 0.05, tuned", "0.05-tuned"), ("../../etc", "etc"), ("a/b c", "a-b-c"), ("ΘΘ", "run"),
     (".hidden", "hidden"), ("x" * 80, "x" * 60)],
)  # fmt: skip
def test_a_name_slugs_to_one_safe_folder_name_part(name, expect):
    assert slug(name) == expect


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--name", " "], "--name: empty"), (["--tag", ""], "--tag: empty"),
     (["--note", "a\x1b[31m"], "--note 'a\\x1b[31m': control characters"),
     (["--name", "x" * 121], "--name: 121 characters, at most 120")],
)  # fmt: skip
def test_a_bad_label_is_one_line_exit_2_and_nothing_written(tmp_path, args, message):
    res = runner.invoke(app, ["run", "column3", "--out", str(tmp_path / "r"), *SHORT, *args])
    assert res.exit_code == 2
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith("error: ") and message in line, line
    assert not (tmp_path / "r").exists()


def test_provenance_holds_the_commit_of_the_scenarios_repository(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("no git")
    lab = tmp_path / "lab"
    (lab / "scenarios").mkdir(parents=True)
    scenario = lab / "scenarios" / "column3.yaml"
    shutil.copy(COLUMN3, scenario)
    _git(lab, "init", "-q")
    _git(lab, "add", ".")
    _git(lab, "commit", "-q", "-m", "the lab's scenarios")
    head = _git(lab, "rev-parse", "HEAD")
    doc = _run(scenario, tmp_path / "clean")
    assert doc["provenance"]["scenario_git"] == {"commit": head, "dirty": False}
    assert doc["provenance"]["git"] != doc["provenance"]["scenario_git"]  # formctl's own beside
    scenario.write_text(scenario.read_text() + "\n# edited\n")
    assert _run(scenario, tmp_path / "dirty")["provenance"]["scenario_git"] == {
        "commit": head, "dirty": True,
    }  # fmt: skip
    loose = tmp_path / "loose.yaml"  # tmp_path is in no repository
    shutil.copy(COLUMN3, loose)
    assert _run(loose, tmp_path / "none")["provenance"]["scenario_git"] is None


def test_evaluate_takes_the_same_name_tags_and_note(tmp_path):
    """A recording judged by `formctl evaluate` (here a run's own timeseries.csv) is labelled
    as a run is, and its provenance holds the scenario file's repository too."""
    run = _run(COLUMN3, tmp_path / "runs")
    res = runner.invoke(
        app,
        ["evaluate", str(Path(run["run_dir"]) / "timeseries.csv"), "--scenario",
         str(COLUMN3), "--set", "time.duration=1", "--set",
         "time.settle=0.5", "--variant", "adaptive", "--out", str(tmp_path / "judged"),
         "--no-plots", "--name", "bench replay", "--tag", "replay", "--note", "from a run"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    (folder,) = (tmp_path / "judged" / "column3").iterdir()
    assert folder.name.endswith("-bench-replay")
    doc = json.loads((folder / "summary.json").read_text())
    assert (doc["name"], doc["tags"], doc["note"]) == ("bench replay", ["replay"], "from a run")
    assert doc["provenance"]["scenario_git"] == run["provenance"]["scenario_git"]


def test_a_sweep_takes_them_too_and_a_resume_keeps_the_folders(tmp_path):
    res = runner.invoke(
        app,
        ["sweep", "mu=0.02,0.05", "--scenario", str(COLUMN3),
         "--set", "time.duration=1", "--set", "time.settle=0.5", "--no-plots", "--out",
         str(tmp_path), "--name", "mu scan", "--tag", "paper", "--note", "two points"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    (folder,) = (tmp_path / "sweeps" / "column3-mu").iterdir()
    assert re.fullmatch(r"\d{8}-\d{6}-mu-scan", folder.name)
    summary = json.loads((folder / "summary.json").read_text())
    stored = yaml.safe_load((folder / "sweep.yaml").read_text())
    for doc in (summary, stored):
        assert (doc["name"], doc["tags"], doc["note"]) == ("mu scan", ["paper"], "two points")
    again = runner.invoke(app, ["sweep", "--resume", str(folder), "--name", "other"])
    assert again.exit_code == 2
    assert again.stderr.strip() == (
        "error: --name, --tag and --note name a new sweep; a resume keeps the folder's"
    )
    kept = runner.invoke(app, ["sweep", "--resume", str(folder)])
    assert kept.exit_code == 0 and "already complete" in kept.stderr
    report = tmp_path / "report"
    res = runner.invoke(
        app, ["report", "--results", str(tmp_path), "--format", "md", "--out", str(report)]
    )
    assert res.exit_code == 0, res.output
    page = (report / "report.md").read_text()
    assert "“mu scan” · tags: paper" in page and "Note: two points" in page
