"""The results store fails with one line and exit 3 when the disk is full or read-only, before
anything runs, and never leaves a half-written file that looks finished."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.errors import RunError
from formctl.results.store import INCOMPLETE, ResultFolder

ROOT = Path(__file__).resolve().parents[2]


def _tmpfs(path: Path, options: str):
    """A real tmpfs at ``path`` (a real ENOSPC or EROFS, not a mock), unmounted afterwards."""
    path.mkdir()
    cmd = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)]
    if subprocess.run(cmd, capture_output=True).returncode != 0:
        pytest.skip("mounting a tmpfs needs root and CAP_SYS_ADMIN")
    yield path
    subprocess.run(["umount", "-l", str(path)], check=False)


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB file system."""
    yield from _tmpfs(tmp_path / "small", "size=256k")


@pytest.fixture
def read_only_disk(tmp_path):
    yield from _tmpfs(tmp_path / "ro", "size=256k,ro")


def test_a_full_disk_is_one_line_and_exit_3_before_the_run(small_disk):
    res = CliRunner().invoke(
        app, ["run", str(ROOT / "formctl/scenarios/column3.yaml"), "--out", str(small_disk)]
    )
    assert res.exit_code == 3, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {small_disk}: ")
    assert "MB free" in lines[0] and "need about" in lines[0]
    assert not any(small_disk.iterdir())  # no folder, no probe left behind


def test_a_read_only_results_root_is_one_line_and_exit_3(read_only_disk):
    res = CliRunner().invoke(
        app,
        ["run", str(ROOT / "formctl/scenarios/column3.yaml"), "--out", str(read_only_disk / "r")],
    )
    assert res.exit_code == 3, res.output
    assert res.output.strip().count("\n") == 0
    assert "Read-only file system" in res.output


def test_a_write_that_runs_out_of_space_leaves_no_file(small_disk):
    folder = ResultFolder.create(small_disk, "run")
    with pytest.raises(RunError, match="timeseries.csv: cannot write: No space left on device"):
        folder.write_bytes("timeseries.csv", b"x" * 1_000_000)
    assert sorted(p.name for p in folder.path.iterdir()) == [INCOMPLETE]
    with pytest.raises(RunError, match="cannot append"):
        for _ in range(10_000):
            folder.append_line("ledger.jsonl", {"rows": ["y" * 1000]})


def test_preflight_passes_where_there_is_room(tmp_path):
    ResultFolder.preflight(tmp_path / "new" / "root", 1000)
    assert (tmp_path / "new" / "root").is_dir()
    assert not any((tmp_path / "new" / "root").iterdir())
