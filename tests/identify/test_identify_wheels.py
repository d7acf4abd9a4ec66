"""`formctl identify --wheels`: the efficiency per wheel, for wheels that are not alike.

The known plant: column3 simulated with a 0.03 s link delay, a 0.05 s motor lag and the left
wheel 5 % fast, the right 5 % slow (``plant.efficiency`` left/right 1.05/0.95, no disturbance),
on the simulator's true poses (`formctl.kernels.plant_tick`). In the wheel channels
(l, r) = v ∓ ω·L/2 that plant is identify's model exactly, so each number is recovered within
the done-when tolerances (10 %, one tick) and far inside them; in the body channels it is not:
a forward command turns the robot (ω = (k_r − k_l)·v/L), which no per-channel efficiency
represents, and the replay of the commands through the body fit drifts far from the
recording's poses (measured: 0.31 m at its worst in 10 s) while the wheel fit's stays on
them (1.4 µm: what the fit's rounding leaves, far below 0.1 mm).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from formctl import identify as ident
from formctl.cli import app
from tests.identify.test_identify import simulate

PLANT = [
    "--set", "plant.command_delay=0.03",
    "--set", "plant.actuator_tau=0.05",
    "--set", "plant.efficiency=[{left: {bias: 1.05}, right: {bias: 0.95}}]",
    "--set", "disturbance.scale=0",
]  # fmt: skip


@pytest.fixture(scope="module")
def column3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(tmp_path_factory.mktemp("wheels"), "column3", plant=PLANT)


def identified(folder: Path, *args: str) -> dict:
    result = CliRunner().invoke(
        app, ["identify", str(folder), "--check", "--resamples", "30", "--force", "--json", *args]
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def per_wheel(column3: Path) -> dict:
    """``identify --wheels --check`` of the run, as JSON."""
    return identified(column3, "--wheels")


def test_the_wheels_are_identified(column3: Path, per_wheel: dict) -> None:
    result = per_wheel
    assert abs(result["command_delay_s"]["value"] - 0.03) <= result["dt"] + 1e-9
    for name, k in (("left", 1.05), ("right", 0.95)):
        ch = result["channels"][name]
        assert ch["efficiency"]["value"] == pytest.approx(k, rel=0.01)
        assert ch["actuator_tau"]["value"] == pytest.approx(0.05, rel=0.1)
    plant = result["plant"]
    assert plant["efficiency"] == [
        {"left": {"bias": pytest.approx(1.05, rel=0.01)},
         "right": {"bias": pytest.approx(0.95, rel=0.01)}}
    ]  # fmt: skip
    body = identified(column3)
    assert result["check"]["identified"]["position_max_m"] < 1e-4
    assert body["check"]["identified"]["position_max_m"] > 0.1


def test_the_wheel_fragment_is_a_plant_the_scenario_accepts(column3: Path, per_wheel: dict) -> None:
    """The fragment's --set arguments run, and the wheels they give are the identified ones."""
    result = per_wheel
    fit = ident.identify(ident.read_run(column3), resamples=20, wheels=True)
    args = [a for s in ident.set_args(fit) for a in ("--set", s)]
    assert fit.plant() == result["plant"]
    assert any("left" in a for a in args)
    from formctl.scenario import load_scenario

    s = load_scenario(Path(ident.__file__).parents[1] / "scenarios" / "column3.yaml",
                      [a for a in args if a != "--set"])  # fmt: skip
    eff = s.plant.efficiency_for(0)
    assert eff.left.bias == pytest.approx(1.05, rel=0.01)
    assert eff.right.bias == pytest.approx(0.95, rel=0.01)
    assert eff.v.bias == 1.0 and eff.omega.bias == 1.0


def test_wheel_speeds_and_body_velocities_convert_both_ways() -> None:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((3, 40, 2))
    L2 = np.array([[0.0265], [0.03], [0.05]])
    w = ident.to_wheels(a, L2)
    assert np.allclose(w[..., 1] - w[..., 0], 2 * a[..., 1] * L2)
    assert np.allclose(ident.to_body(w, L2), a)
