"""Bad input: one clear line naming file, line and field; exit code 2; nothing written."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()

GOOD = (ROOT / "formctl" / "scenarios" / "column3.yaml").read_text()


def line_of(fragment):
    """1-based line of the first occurrence of fragment in column3.yaml."""
    return GOOD[: GOOD.index(fragment)].count("\n") + 1


def write(tmp_path, text):
    p = tmp_path / "x.yaml"
    p.write_text(text)
    return p


CASES = [
    # (replace this, with this) in column3.yaml, expected fragments of the error line
    (
        "  mu: 0.05 ",
        "  mux: 0.05 ",
        [f"x.yaml:{line_of('  mu: 0.05 ')}:", "controller.mux", "did you mean 'mu'"],
    ),
    (
        "  mu: 0.05 ",
        "  mu: -0.05 ",
        [f"x.yaml:{line_of('  mu: 0.05 ')}:", "controller.mu", "greater than 0"],
    ),
    (
        "  dt: 0.01 ",
        "  dt: fast ",
        [f"x.yaml:{line_of('  dt: 0.01 ')}:", "time.dt", "valid number"],
    ),
    (
        "  A: [0.5, 0.5, 1.5] ",
        "  A: [0.5, 1.5] ",
        [f"x.yaml:{line_of('  A: [0.5')}:", "controller.A", "3x3"],
    ),
    (
        "  kind: sinusoid ",
        "  kind: sinusiod ",
        [f"x.yaml:{line_of('  kind: sinusoid ')}:", "trajectory.kind", "did you mean 'sinusoid'"],
    ),
    (
        "  kind: sinusoid ",
        "  points: []\n  kind: polyline ",
        ["trajectory.points", "at least 2 points"],
    ),
    ("  robots: 3 ", "  robots: 4 ", ["disturbance.robots", "3 entries for 4 robots"]),
    ("  mu: 0.05 ", "  mu: [0.05\n", ["x.yaml:", "malformed YAML"]),
]


@pytest.mark.parametrize("old,new,expected", CASES)
def test_bad_scenario_is_one_clear_line_and_exit_2(tmp_path, old, new, expected):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    out = tmp_path / "results"
    for cmd in (["run", path, "--out", out], ["validate", path]):
        res = runner.invoke(app, [str(c) for c in cmd])
        assert res.exit_code == 2, res.output
        lines = [line for line in res.stderr.splitlines() if line]
        assert len(lines) == 1, lines
        for frag in expected:
            assert frag in lines[0], (frag, lines[0])
    assert not out.exists()


def test_missing_file_and_bad_override(tmp_path):
    res = runner.invoke(app, ["run", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "nope.yaml: no such file" in res.stderr
    res = runner.invoke(
        app,
        [
            "run",
            str(ROOT / "formctl" / "scenarios" / "column3.yaml"),
            "--set",
            "controller.mu=-1",
            "--out",
            str(tmp_path / "r"),
        ],
    )
    assert res.exit_code == 2
    assert "--set controller.mu=-1: controller.mu: Input should be greater than 0" in res.stderr
    res = runner.invoke(
        app,
        [
            "run",
            str(ROOT / "formctl" / "scenarios" / "column3.yaml"),
            "--set",
            "controller.nu=1",
            "--out",
            str(tmp_path / "r"),
        ],
    )
    assert res.exit_code == 2 and "did you mean 'mu'" in res.stderr
    assert not (tmp_path / "r").exists()


def test_exponent_without_dot_is_a_number(tmp_path):
    path = write(tmp_path, GOOD.replace("  mu: 0.05 ", "  mu: 5e-2 ", 1))
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code == 0 and "mu=0.05" in res.stderr


def test_every_shipped_scenario_validates():
    files = sorted((ROOT / "formctl" / "scenarios").glob("*.yaml"))
    assert len(files) >= 3
    res = runner.invoke(app, ["validate", *map(str, files)])
    assert res.exit_code == 0, res.output


def test_schema_describes_the_format():
    res = runner.invoke(app, ["schema"])
    schema = json.loads(res.stdout)
    assert res.exit_code == 0 and schema["title"] == "formctl scenario"
    assert {"time", "trajectory", "formation", "controller", "criteria"} <= set(
        schema["properties"]
    )
    assert schema["additionalProperties"] is False
