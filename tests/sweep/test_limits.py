"""Input to `sweep`: sizes, non-finite values and damaged resume folders are one line,
exit 2, and nothing is written (or nothing more is written to the folder resumed)."""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.loop import budget
from formctl.results.store import INCOMPLETE

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["--set", "time.duration=6", "--set", "time.settle=3"]
LIMIT = int(1.5 * 2**30)  # address space of the hostile-input subprocess [bytes]
runner = CliRunner()


def sweep(out: Path, *args: str):
    return runner.invoke(
        app, ["sweep", *args, "--scenario", str(COLUMN3), *SHORT, "--out", str(out)]
    )


def one_error(res, *fragments):
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["time.duration=5,1e9"], "value 1000000000.0: time.duration: Input should be less"),
        (["trajectory.amplitude=0.1,.nan"], "value nan: trajectory.amplitude: Input should be a"),
        (["trajectory.amplitude=.inf"], "trajectory.amplitude: Input should be a finite number"),
        (["time.dt=0.01,1e-320"], "time.dt: Input should be greater than or equal to 0.00001"),
        (["sensing.rate=1e-320"], "sensing.rate: Input should be greater than or equal"),
        (["formation.spacing=0.2,1e6"], "formation.spacing: Input should be less than or equal"),
        (["controller.mu=true"], "controller.mu: Input should be a valid number"),
        (["robots.999999999.axle=0.05"], "index 999999999 is beyond the last allowed"),
        (["mu=[&a [1,1], *a]"], "controller.mu: Input should be a valid number"),
    ],
)
def test_bad_values_are_one_line_and_write_nothing(tmp_path, args, fragment):
    one_error(sweep(tmp_path, *args, "--no-plots"), fragment)
    assert not (tmp_path / "sweeps").exists()


def test_points_times_ticks_are_bounded(tmp_path):
    """2000 points of 6 h at 10 ms: (2000 adaptive + 1 shared baseline) × 2.16e6 ticks × 3
    robots = 1.3e10 (the baseline ignores μ: run once, `formctl.sweep.plan`)."""
    args = ["sweep", "mu=0.01:1:2000", "--scenario", str(COLUMN3), "--out", str(tmp_path)]
    args += ["--set", "time.duration=21600", "--no-plots"]
    line = one_error(runner.invoke(app, args), "1.3e+10 robot-ticks", "pass --yes")
    assert f"over {budget.MAX_SWEEP_ROBOT_TICKS:.3g}" in line
    assert not (tmp_path / "sweeps").exists()


def test_a_batch_too_large_for_memory_names_the_batch_size(tmp_path):
    """512 scenarios × 500 robots × 40 kB ≈ 10 GB in one batch."""
    args = [
        "mu=0.01:0.1:512",
        "--no-baseline",
        "--set",
        "formation.robots=500",
        "--set",
        "formation.spacing=0.1",
    ]
    args += ["--set", "disturbance.robots=[]", "--no-plots", "--batch-size", "512"]
    line = one_error(sweep(tmp_path, *args), "of memory, over the 2 GB limit", "--batch-size")
    assert "512 result rows and a batch of 10.3 GB" in line
    assert not (tmp_path / "sweeps").exists()


def test_a_billion_points_with_yes_is_refused_before_any_value_is_made(tmp_path):
    """`mu=0.001:1:1000000000 --yes` was a MemoryError; now one line, in a 1.5 GiB process."""
    code = f"""
import resource
from typer.testing import CliRunner
from formctl.cli import app
res = CliRunner().invoke(app, ["sweep", "mu=0.001:1:1000000000", "--yes", "--no-plots",
                                "--out", {str(tmp_path)!r}])
print(res.exit_code, res.stderr.strip().replace(chr(10), " | "))
print(open("/proc/self/status").read().split("VmHWM:")[1].split()[0])
"""

    def cap() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        preexec_fn=cap,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    first, rss = proc.stdout.splitlines()
    assert first.startswith("2 error: sweep: 1,000,000,000 runs (points × seeds) × 2 variants")
    assert "of memory; this machine has" in first and " | " not in first
    assert int(rss) < 600_000
    assert not (tmp_path / "sweeps").exists()


# ---------------------------------------------------------------------------------------------
# damaged folders given to --resume


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A complete two-batch sweep folder."""
    out = tmp_path_factory.mktemp("finished")
    r = sweep(out, "mu=0.02,0.05", "--batch-size", "2", "--no-plots")
    assert r.exit_code == 0, r.output
    (folder,) = [p for p in (out / "sweeps").glob("*/*") if p.is_dir()]
    assert len((folder / "ledger.jsonl").read_text().splitlines()) == 2
    return folder


def interrupted(finished: Path, tmp_path: Path) -> Path:
    """A copy of the folder as a kill after its first batch would leave it."""
    folder = tmp_path / "copy"
    shutil.copytree(finished, folder)
    (folder / INCOMPLETE).write_text("")
    (folder / "summary.json").unlink()
    first = (folder / "ledger.jsonl").read_text().splitlines()[0]
    (folder / "ledger.jsonl").write_text(first + "\n")
    return folder


def resume(folder: Path):
    return runner.invoke(app, ["sweep", "--resume", str(folder), "--no-plots"])


def test_resume_of_a_sound_copy_finishes(finished, tmp_path):
    folder = interrupted(finished, tmp_path)
    r = resume(folder)
    assert r.exit_code == 0, r.output
    assert (folder / "points.csv").read_bytes() == (finished / "points.csv").read_bytes()


@pytest.mark.parametrize(
    "damage,fragment",
    [
        ("doc:name: x\n\xff\n", "sweep.yaml:2: not UTF-8 text"),
        ("grid:5", "sweep.yaml: grid: expected a mapping of fields to value lists, got 5"),
        ("grid:{'controller.mu': 5}", "grid.controller.mu: expected a non-empty list"),
        ("seeds:[true]", "seeds: expected a list of integers"),
        ("batch_size:'x'", "batch_size: expected a whole number"),
        ("baseline:'yes'", "baseline: expected true or false"),
        ("ledger-dir", "ledger.jsonl: not a file"),
        ('line:{"batch": "x", "rows": 5}', "ledger.jsonl: entry 2: batch: expected a batch number"),
        ('line:{"batch": 1, "units": [[1, 1]], "rows": 5}', "entry 2: rows: expected a list"),
        ('line:{"batch": 1, "rows": []}', "entry 2: units: expected a list of [point, seed]"),
        ('line:{"batch": 1, "units": [[1, 1]], "rows": []}', "batch 1 holds 0 rows, its plan"),
        ("line:[1, 2]", "entry 2: expected an object with batch, units and rows"),
    ],
)
def test_damaged_resume_folders_are_one_line(finished, tmp_path, damage, fragment):
    folder = interrupted(finished, tmp_path)
    doc = folder / "sweep.yaml"
    ledger = folder / "ledger.jsonl"
    kind, _, what = damage.partition(":")
    if kind == "doc":
        doc.write_bytes(what.encode("latin-1"))
    elif kind == "ledger-dir":
        ledger.unlink()
        ledger.mkdir()
    elif kind == "line":
        with ledger.open("a") as f:
            f.write(what + "\n")
    else:
        text = doc.read_text()
        # drop the key and its indented block, then give it the damaged value
        keep, skipping = [], False
        for ln in text.splitlines():
            if ln.startswith(f"{kind}:"):
                skipping = True
                continue
            if skipping and (ln.startswith(" ") or ln.startswith("- ")):
                continue
            skipping = False
            keep.append(ln)
        assert len(keep) < len(text.splitlines())
        doc.write_text("\n".join(keep) + f"\n{kind}: {what}\n")
    before = sorted(p.name for p in folder.iterdir())
    one_error(resume(folder), fragment)
    assert sorted(p.name for p in folder.iterdir()) == before
    assert (folder / INCOMPLETE).exists()


def test_sweep_json_is_standard_json(finished):
    r = runner.invoke(app, ["sweep", "--resume", str(finished), "--json"])
    assert r.exit_code == 0, r.output
    json.loads(r.stdout, parse_constant=lambda c: pytest.fail(f"non-standard {c}"))
