"""`formctl report` over folders that fight back: special files, unreadable folders, alias
bombs, non-standard JSON, and an --out that would hide a run. It lists what it cannot read with
the reason and never hangs, crashes or writes into a results folder."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from .folders import REPO, cli, fresh_run


def _report(*args: str, timeout: float = 60, unprivileged: bool = False):
    """formctl report in a subprocess (a hang fails the test instead of the suite), 1.5 GiB."""
    limit = "import resource; resource.setrlimit(resource.RLIMIT_AS, (3 << 29, 3 << 29)); "
    code = limit + "from formctl.cli import main; main()"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-c", code, "report", *args]
    if unprivileged:  # root without the capabilities that let it read anything
        cmd = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("hostile")
    fresh_run(root, "--no-plots")
    return root


def _entry(index: dict, name: str) -> dict:
    (e,) = [e for e in index["entries"] if e["name"] == name]
    return e


@pytest.fixture(scope="module")
def hostile(results, tmp_path_factory) -> subprocess.CompletedProcess[str]:
    """formctl report --json (a subprocess) of a copy of `results` beside two folders that
    fight back: ``special/20200101-000000``, whose summary.json and timeseries.csv are FIFOs and
    whose metrics.csv is a link to /dev/zero, and ``bomb/20200101-000000``, whose scenario.yaml
    is a YAML alias bomb (10^12 leaves when expanded)."""
    root = tmp_path_factory.mktemp("fights") / "results"
    shutil.copytree(results, root)
    special = root / "special" / "20200101-000000"
    special.mkdir(parents=True)
    os.mkfifo(special / "summary.json")
    os.mkfifo(special / "timeseries.csv")
    (special / "metrics.csv").symlink_to("/dev/zero")
    bomb = root / "bomb" / "20200101-000000"
    bomb.mkdir(parents=True)
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 12)]
    (bomb / "scenario.yaml").write_text("\n".join(lines) + "\n")
    try:
        return _report(str(root), "--json", timeout=60)
    finally:
        shutil.rmtree(root)


def test_fifos_and_devices_are_listed_as_unreadable_not_read(hostile):
    assert hostile.returncode == 0, hostile.stderr
    e = _entry(json.loads(hostile.stdout), "special/20200101-000000")
    assert e["state"] == "unreadable" and e["reason"] == "summary.json: not a regular file"


def test_a_yaml_alias_bomb_in_a_folder_is_refused_without_expanding_it(hostile):
    assert hostile.returncode == 0, hostile.stderr
    e = _entry(json.loads(hostile.stdout), "bomb/20200101-000000")
    assert "scenario.yaml: uses YAML aliases" in " ".join(e["notes"])


def test_an_unreadable_folder_is_one_entry_with_the_reason():
    """Root reads anything, so as root the test drops the capabilities that let it."""
    if os.geteuid() == 0 and shutil.which("setpriv") is None:
        pytest.skip("needs setpriv to drop root's capabilities")
    top = Path(tempfile.mkdtemp(prefix="formctl-locked-"))
    try:
        top.chmod(0o755)
        fresh_run(top, "--no-plots")
        locked = top / "locked" / "20200101-000000"
        locked.mkdir(parents=True)
        locked.chmod(0)
        res = _report(str(top), "--json", unprivileged=os.geteuid() == 0)
    finally:
        for p in top.rglob("*"):
            p.chmod(0o755) if p.is_dir() else None
        shutil.rmtree(top)
    assert res.returncode == 0, res.stderr
    index = json.loads(res.stdout)
    e = _entry(index, "locked/20200101-000000")
    assert e["state"] == "unreadable" and "Permission denied" in e["reason"]
    assert sum(x["kind"] == "run" and x["state"] == "complete" for x in index["entries"]) == 1


def test_out_inside_a_run_folder_is_refused_and_writes_nothing(results):
    run = next(results.glob("column3/*"))
    before = sorted(p.name for p in run.iterdir())
    res = cli("report", str(results), "--out", str(run / "report"), ok=False)
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --out {run / 'report'}: inside the run")
    assert sorted(p.name for p in run.iterdir()) == before
    assert cli("report", str(results), "--out", str(run), ok=False).exit_code == 2


def test_the_index_is_standard_json_even_over_files_with_nan(results):
    run = next(results.glob("column3/*"))
    summary = run / "summary.json"
    original = summary.read_text()
    doc = json.loads(original)
    doc["variants"]["adaptive"]["settle_time_s"] = float("nan")
    doc["parameters"]["mu"] = float("inf")
    summary.write_text(json.dumps(doc))  # Python writes NaN / Infinity: not standard JSON
    try:
        out = cli("report", str(results), "--json").stdout
    finally:
        summary.write_text(original)

    def refuse(name: str) -> None:
        raise AssertionError(f"non-standard JSON constant {name}")

    index = json.loads(out, parse_constant=refuse)
    e = [x for x in index["entries"] if x["kind"] == "run"][0]
    assert e["metrics"]["adaptive"]["settle_time_s"] is None
    assert e["parameters"]["mu"] is None
