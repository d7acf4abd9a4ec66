"""`formctl list`: the folders under a results root by name, tag, scenario and date, read from
their summary.json alone; a damaged folder is listed as such, never a crash."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.report.read.files import MAX_DOCUMENT_BYTES

runner = CliRunner()
SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5", "--no-plots", "-q"]


def cli(*args: object):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("results")
    made = [
        cli("run", "column3", "--out", root, "--name", "floor baseline", "--tag", "floor",
            "--tag", "week3", *SHORT),
        cli("run", "polyline3", "--out", root, "--name", "corners", "--tag", "floor", *SHORT),
        cli("sweep", "mu=0.01,0.05", "--out", root, "--name", "mu scan", "--tag", "week3",
            *SHORT),
    ]  # fmt: skip
    for res in made:
        assert res.exit_code == 0, res.output
    drive = root / "epuck3" / "20261101-090000-lab"  # a drive's summary, as `drive` writes it
    drive.mkdir(parents=True)
    (drive / "summary.json").write_text(json.dumps({
        "scenario": "epuck3", "created": "2026-11-01T09:00:00+00:00", "backend": "robots",
        "status": "interrupted", "name": "lab", "tags": ["floor"],
        "variants": {"adaptive": {"pass": False, "diverged": False}},
    }))  # fmt: skip
    bad = root / "column3" / "20261001-120000"
    bad.mkdir()
    (bad / "summary.json").write_text('{"scenario": "column3", ')  # cut off mid-write
    (root / "column3" / "20261002-120000").mkdir()
    (root / "column3" / "20261002-120000" / "INCOMPLETE").write_text("")
    listed = root / "column3" / "20261003-120000"
    listed.mkdir()
    (listed / "summary.json").write_text("[1, 2]")
    huge = root / "column3" / "20261004-120000"
    huge.mkdir()
    with open(huge / "summary.json", "wb") as f:
        f.truncate(MAX_DOCUMENT_BYTES + 1)  # sparse: too large to be read
    fifo = root / "column3" / "20261005-120000"
    fifo.mkdir()
    os.mkfifo(fifo / "summary.json")  # reading it would block forever
    return root


def rows(*args: object) -> list[dict]:
    res = cli("list", *args, "--json")
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)


def test_every_kind_is_found_newest_first_and_the_damaged_with_reasons(root):
    found = rows("--results", root)
    kinds = [r["kind"] for r in found]
    assert sorted(kinds) == sorted(["run", "run", "sweep", "drive"] + ["damaged"] * 5)
    made = [r["created"] for r in found]
    assert made == sorted(made, reverse=True)
    damaged = {Path(r["path"]).name: r["reason"] for r in found if r["kind"] == "damaged"}
    assert "not valid JSON" in damaged["20261001-120000"]
    assert damaged["20261002-120000"] == "no summary.json (marked INCOMPLETE)"
    assert damaged["20261003-120000"] == "summary.json: expected a JSON object, found list"
    assert "too large" in damaged["20261004-120000"]
    assert "not a regular file" in damaged["20261005-120000"]
    drive = next(r for r in found if r["kind"] == "drive")
    assert (drive["status"], drive["verdict"]) == ("interrupted", "FAIL")
    sweep = next(r for r in found if r["kind"] == "sweep")
    assert sweep["verdict"] == "2/2 runs" and sweep["name"] == "mu scan"


def test_filters_by_name_tags_scenario_and_dates(root):
    def names(*args: object) -> list[str | None]:
        return sorted(r["name"] or "" for r in rows("--results", root, *args))

    assert names("--name", "BASE") == ["floor baseline"]
    assert names("--tag", "floor") == ["corners", "floor baseline", "lab"]
    assert names("--tag", "floor", "--tag", "week3") == ["floor baseline"]
    assert names("--scenario", "polyline3") == ["corners"]
    # column3's damaged folders are judged by their parent folder and their stamps
    assert names("--scenario", "column3", "--until", "2026-10-03") == ["", "", ""]
    assert names("--since", "2026-11-01", "--until", "2026-11-01") == ["lab"]
    assert "lab" not in names("--since", "1d")


def test_the_table_names_each_folder_and_bad_input_is_one_line(root, tmp_path):
    res = cli("list", "--results", root, "--tag", "week3")
    assert res.exit_code == 0, res.output
    assert "2 folders under" in res.stdout and "mu scan" in res.stdout
    nothing = cli("list", "--results", root, "--name", "no such run")
    assert nothing.exit_code == 0 and nothing.stdout == ""
    bad = cli("list", "--results", tmp_path / "none")
    assert bad.exit_code == 2 and bad.stderr.startswith("error: --results")
    when = cli("list", "--results", root, "--since", "yesterday")
    assert when.exit_code == 2 and len(when.stderr.splitlines()) == 1
