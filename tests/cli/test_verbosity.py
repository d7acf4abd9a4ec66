"""``-q`` and ``-v`` on every command: quiet prints at most the path of what was written on
stdout and nothing on stderr; verbose logs the parameters, the phases' times and the total
through the ``formctl`` logger; the two exclude each other."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import COMMANDS, app

runner = CliRunner()
SHORT = ["--set", "time.duration=1", "--set", "time.settle=0.5"]


def cli(*args: object):
    return runner.invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("name", [n for n, _, _ in COMMANDS] + ["track markers"])
def test_every_command_lists_quiet_and_verbose(name):
    res = cli(*name.split(), "--help")
    assert res.exit_code == 0, res.output
    assert "-q, --quiet" in res.stdout and "-v, --verbose" in res.stdout


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("results")
    res = cli("run", "column3", "-q", "--out", root, "--no-plots", *SHORT)
    assert res.exit_code == 0, res.output
    return Path(res.stdout.strip())


def quiet_line(*args: object) -> str:
    """The one stdout line of a ``-q`` command that succeeded (nothing on stderr)."""
    res = cli(*args, "-q")
    assert res.exit_code == 0, res.output
    assert res.stderr == ""
    lines = res.stdout.splitlines()
    assert len(lines) <= 1, res.stdout
    return lines[0] if lines else ""


def test_quiet_prints_one_path_or_nothing(run_dir, tmp_path):
    assert quiet_line("validate", "column3") == ""
    swept = quiet_line("sweep", "mu=0.01,0.05", *SHORT, "--out", tmp_path / "sweeps", "--no-plots")
    assert (Path(swept) / "summary.json").is_file()
    judged = quiet_line(
        "evaluate", run_dir / "timeseries.csv", "--scenario", run_dir / "scenario.yaml",
        "--variant", "adaptive", "--out", tmp_path / "judged", "--no-plots",
    )  # fmt: skip
    assert (Path(judged) / "summary.json").is_file()
    wide = quiet_line("export", run_dir, "--format", "csv-wide", "--out", tmp_path / "wide.csv")
    assert Path(wide) == tmp_path / "wide.csv" and Path(wide).stat().st_size > 0
    report = ["report", "--results", run_dir.parent.parent, "--out", tmp_path / "rep"]
    page = quiet_line(*report, "--no-regenerate")  # the run's figures are not drawn for it
    assert Path(page) == tmp_path / "rep" and (Path(page) / "index.html").is_file()
    steps = quiet_line(
        "run",
        "excite3",
        "--set",
        "time.duration=20",
        "--set",
        "time.settle=5",
        "--set",
        "plant.command_delay=0.03",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-baseline",
    )  # fmt: skip: steps in v and ω, which identify needs
    plant = quiet_line("identify", steps, "--resamples", 20, "--out", tmp_path / "plant.yaml")
    assert Path(plant) == tmp_path / "plant.yaml" and Path(plant).is_file()


def test_quiet_keeps_the_error_line():
    res = cli("validate", "no-such-scenario", "-q")
    assert res.exit_code == 2 and res.stdout == ""
    (line,) = res.stderr.splitlines()
    assert line.startswith("error: no-such-scenario")


def test_quiet_and_verbose_exclude_each_other():
    res = cli("validate", "column3", "-q", "-v")
    assert res.exit_code == 2
    assert "exclude each other" in res.stderr


def test_verbose_logs_parameters_phases_and_total(tmp_path):
    res = cli("run", "column3", "-v", "--out", tmp_path, "--no-plots", *SHORT)
    assert res.exit_code == 0, res.output
    log = res.stderr
    assert "formctl.cli: run: scenario=PosixPath('column3')" in log
    assert "'mu': 0.05" in log  # the resolved scenario parameters
    phases = [ln for ln in log.splitlines() if "formctl.experiments.run: simulate 2 variants" in ln]
    (simulate,) = phases
    assert "100 ticks" in simulate  # 1 s at dt = 0.01 s
    total = next(ln for ln in log.splitlines() if ln.endswith(" s in all"))
    spent = float(simulate.rsplit(": ", 1)[1].removesuffix(" s"))
    assert 0 < spent <= float(total.rsplit(": ", 1)[1].split()[0])
    assert not logging.getLogger("formctl").handlers  # the command's handler is gone again


def test_a_quiet_command_leaves_the_process_as_it_found_it():
    from formctl.cli import verbosity
    from formctl.cli.common import err, out

    assert cli("validate", "column3", "-q").exit_code == 0
    assert not (verbosity.quiet() or err.quiet or out.quiet)


def test_quiet_init_and_markers_print_what_they_made(tmp_path):
    lab = quiet_line("init", tmp_path / "lab")
    assert Path(lab) == tmp_path / "lab" and (Path(lab) / "scenarios" / "column3.yaml").is_file()
    pytest.importorskip("cv2")  # the camera extra draws the markers
    sheet = quiet_line("track", "markers", "--ids", "0-1", "--out", tmp_path / "m.pdf")
    assert Path(sheet) == tmp_path / "m.pdf" and Path(sheet).stat().st_size > 0
