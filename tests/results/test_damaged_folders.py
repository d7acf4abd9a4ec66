"""`formctl export` on damaged run folders: a ``timeseries.csv`` cut mid-line, cut at a line
(the baseline missing, or short), a header alone, rows of a robot or a variant removed or
added, t = 1e308, a ``summary.json`` nested 100,000 deep. Each is one line naming the file,
exit 2, and nothing is written; the intact folder exports.

The run: column3, 2 s at dt = 10 ms (200 ticks), 3 robots, adaptive then baseline, so its
``timeseries.csv`` has 2 × 200 × 3 = 1200 rows after the header.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app

TICKS, ROBOTS = 200, 3


def cli(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("results")
    code, stdout, stderr = cli(
        "run", "--out", str(root), "--set", "time.duration=2", "--set", "time.settle=1",
        "--no-plots", "--json",
    )  # fmt: skip
    assert code == 0, stderr
    return Path(json.loads(stdout)["run_dir"])


def _lines(p: Path) -> list[str]:
    return p.read_text().splitlines(keepends=True)


def _keep(n: int) -> Callable[[Path], None]:
    """Keep the header and the first n rows of timeseries.csv."""

    def damage(d: Path) -> None:
        ts = d / "timeseries.csv"
        ts.write_text("".join(_lines(ts)[: n + 1]))

    return damage


def _cut_mid_line(d: Path) -> None:
    ts = d / "timeseries.csv"
    data = ts.read_bytes()
    ts.write_bytes(data[: int(len(data) * 0.7)])  # 70 %: inside a row of the baseline
    assert not ts.read_bytes().endswith(b"\n")


def _rows(keep: Callable[[list[str]], bool]) -> Callable[[Path], None]:
    def damage(d: Path) -> None:
        ts = d / "timeseries.csv"
        head, *rows = _lines(ts)
        ts.write_text(head + "".join(r for r in rows if keep(r.split(","))))

    return damage


def _t_huge(d: Path) -> None:
    ts = d / "timeseries.csv"
    lines = _lines(ts)
    cells = lines[-3].split(",")
    lines[-3] = ",".join(["1e308", *cells[1:]])
    ts.write_text("".join(lines))


def _extra_variant(d: Path) -> None:
    ts = d / "timeseries.csv"
    head, *rows = _lines(ts)
    ts.write_text(
        head
        + "".join(rows)
        + "".join(r.replace(",baseline,", ",other,") for r in rows if ",baseline," in r)
    )


def _nested(d: Path) -> None:
    (d / "summary.json").write_text("[" * 100_000 + "]" * 100_000)


def _summary_ticks(d: Path) -> None:
    s = json.loads((d / "summary.json").read_text())
    s["ticks"] = 2 * TICKS
    (d / "summary.json").write_text(json.dumps(s))


#: case → (damage, a fragment of the one line)
CASES: dict[str, tuple[Callable[[Path], None], str]] = {
    "cut mid-line": (_cut_mid_line, "timeseries.csv: truncated"),
    "cut after the adaptive variant": (
        _keep(TICKS * ROBOTS),
        "holds variant(s) adaptive; summary.json claims adaptive, baseline",
    ),
    "cut inside the baseline": (
        _keep(TICKS * ROBOTS + 100 * ROBOTS),
        "variant 'baseline' holds 100 ticks; summary.json claims 200",
    ),
    "header alone": (_keep(0), "timeseries.csv: no rows (a header alone)"),
    "empty file": (lambda d: (d / "timeseries.csv").write_text(""), "empty"),
    "robot 2 removed": (_rows(lambda c: c[2] != "2"), "holds 2 robots; scenario.yaml has 3"),
    "an extra variant": (
        _extra_variant,
        "holds variant(s) adaptive, baseline, other; summary.json claims adaptive, baseline",
    ),
    "t = 1e308": (_t_huge, "t = 1e+308 is not a time of a run"),
    "summary nested 100,000 deep": (_nested, "summary.json: unreadable: nested too deep"),
    "summary claiming 400 ticks": (_summary_ticks, "holds 200 ticks; summary.json claims 400"),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("fmt", ["mcap", "csv-wide"])
def test_a_damaged_run_folder_is_one_line_and_writes_nothing(run_dir, tmp_path, case, fmt):
    damage, says = CASES[case]
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    damage(d)
    before = sorted(p.name for p in d.iterdir())
    out = tmp_path / "out"
    out.mkdir()
    code, _, stderr = cli("export", str(d), "-f", fmt, "--out", str(out / f"x.{fmt}"))
    assert code == 2, stderr
    assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
    assert says in stderr, stderr
    assert sorted(p.name for p in d.iterdir()) == before and not list(out.iterdir())


def test_the_intact_folder_exports_every_tick(run_dir, tmp_path):
    code, _, stderr = cli(
        "export", str(run_dir), "-f", "csv-wide", "--out", str(tmp_path / "w.csv")
    )
    assert code == 0, stderr
    assert f"csv-wide: {TICKS} rows" in stderr  # one row a tick, both variants' columns
    head = (tmp_path / "w.csv").read_text().splitlines()[0]
    assert "adaptive/robot2/x" in head and "baseline/robot2/x" in head


def test_a_drive_folder_with_its_epoch_column_exports(run_dir, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    ts = d / "timeseries.csv"
    head, *rows = _lines(ts)  # drive writes the Unix time of each tick after t
    ts.write_text(
        head.replace("t,", "t,epoch,", 1)
        + "".join(r.replace(",", f",{1.7e9 + float(r.split(',')[0]):.6f},", 1) for r in rows)
    )
    code, _, stderr = cli("export", str(d), "-f", "csv-wide", "--out", str(tmp_path / "w.csv"))
    assert code == 0, stderr
    assert f"csv-wide: {TICKS} rows" in stderr


def test_a_diverged_variant_may_hold_fewer_ticks(run_dir, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    _keep(TICKS * ROBOTS + 100 * ROBOTS)(d)  # the baseline stops after 100 ticks
    s = json.loads((d / "summary.json").read_text())
    s["variants"]["baseline"] |= {"diverged": True, "diverged_at_s": 0.99}
    (d / "summary.json").write_text(json.dumps(s))
    code, _, stderr = cli("export", str(d), "-f", "mcap", "--out", str(tmp_path / "x.mcap"))
    assert code == 0, stderr
