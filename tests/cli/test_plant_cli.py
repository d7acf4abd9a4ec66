"""The plant through the command line: the measured e-puck scenario passes, a plant override
runs, and a bad plant value is one line with exit code 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("camera", ["as shipped", "1.5x camera delay"])
def test_epuck3_real_passes_on_twenty_seeds(tmp_path, camera):
    """The bundled e-puck scenario's verdict holds on noise seeds 1–20, and with a camera 1.5×
    slower than the file says (0.15 s instead of 0.1: the stable edge moves from μ = 0.205 to
    0.305, docs/explanation/stability.md); the baseline fails on every seed."""
    args = ["run", str(ROOT / "formctl" / "scenarios" / "epuck3-real.yaml"), "--out", str(tmp_path)]
    sets = ["--set", "plant.pose_delay=0.15"] if camera != "as shipped" else []
    result = CliRunner().invoke(
        app, [*args, *sets, "--no-plots", "--json", "--check", "--seeds", "20"]
    )
    assert result.exit_code == 0, result.output
    spread = json.loads(result.stdout)["seeds"]
    assert spread["seeds"] == list(range(1, 21))
    adaptive, baseline = spread["variants"]["adaptive"], spread["variants"]["baseline"]
    assert adaptive["passed"] == 20 and adaptive["diverged"] == 0
    assert baseline["passed"] == 0


def test_a_negative_delay_is_one_line_and_exit_2(tmp_path):
    args = ["run", str(ROOT / "formctl" / "scenarios" / "column3.yaml"), "--out", str(tmp_path)]
    result = CliRunner().invoke(app, [*args, "--set", "plant.command_delay=-0.1"])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "plant.command_delay" in lines[0]
    assert not any(tmp_path.iterdir())
