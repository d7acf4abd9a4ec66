"""`formctl identify --wheels` on a MuJoCo run whose wheels are not the controller's: the
kinematic simulator with the identified plant gives the physics run's metrics.

The plant: column3 on ``--backend physics`` with the left wheel's radius 5 % large and the
right's 5 % small (``physics.robots[].wheel_radius_error``). Each wheel's ground speed is then
(1 ± 0.05) times its command: a per-wheel efficiency of the kinematic plant exactly, and, as
v = (l + r)/2, ω = (r − l)/L, a coupling of v and ω that no per-channel efficiency represents
(a forward command turns the robot at 0.05·2v/L ≈ 0.11 rad/s at 0.06 m/s). The whole identified
plant goes to the kinematic simulator: delay, lag, the wheels' efficiencies and the wheel noise,
which here stands for what the rigid body adds beyond model (1) (contacts, the wheel
commander's acceleration limit: 127 steps/s of residual). The baseline, whose controller has no
adaptation to absorb the turn, leaves the path by 55.4 mm at its worst on physics, by 53.8 mm
(−3 %) on the identified plant and by 37.8 mm (−32 %) on the ideal one: 15 % is the done-when
tolerance. The adaptive variant absorbs the wheels (its Θ is the turn): on the identified plant
each of its metrics lies within 25 % (measured: peak and RMS formation error +4 %, −4 %, peak
interdistance error −11 %, path deviation +7 %, 0 %); on the ideal plant its peak formation
error is 32 % low, the rigid body's jitter missing.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app

pytest.importorskip("mujoco")

RADII = "physics.robots=[{wheel_radius_error: [0.05, -0.05]}]"
ADAPTIVE = (
    "formation_error_max_pct",
    "formation_error_rms_pct",
    "interdistance_error_max_pct",
    "path_deviation_max_m",
    "path_deviation_rms_m",
)


def run(tmp: Path, *args: str) -> dict:
    result = CliRunner().invoke(
        app, ["run", "column3", *args, "--out", str(tmp), "--no-plots", "--json"]
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def physics(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return run(tmp_path_factory.mktemp("physics"), "--backend", "physics", "--set", RADII)


@pytest.fixture(scope="module")
def identified(physics: dict) -> dict:
    """The plant of the physics run, its command delay (measured: two ticks) looked for up to
    0.1 s."""
    result = CliRunner().invoke(
        app, ["identify", physics["run_dir"], "--wheels", "--check", "--resamples", "50",
              "--max-delay", "0.1", "--json"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def sets(plant: dict) -> list[str]:
    """The identified ``plant:`` section, whole, as one override."""
    return ["--set", "plant=" + json.dumps(plant)]


def off(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def test_each_wheel_is_identified_within_its_radius_error(identified: dict) -> None:
    """1.05 and 0.95 within 2 % (measured 1.047, 0.964: the body's pitch and the contacts'
    give-and-take move the effective radius by well under a millimetre)."""
    ch = identified["channels"]
    assert ch["left"]["efficiency"]["value"] == pytest.approx(1.05, rel=0.02)
    assert ch["right"]["efficiency"]["value"] == pytest.approx(0.95, rel=0.02)
    ck = identified["check"]
    assert ck["identified"]["position_rms_m"] < 0.5 * ck["ideal"]["position_rms_m"]


def test_the_identified_plant_reproduces_the_physics_run(
    physics: dict, identified: dict, tmp_path: Path
) -> None:
    sim = run(tmp_path, *sets(identified["plant"]))["variants"]
    ideal = run(tmp_path, "--set", "time.duration=60")["variants"]
    phy = physics["variants"]
    key = "path_deviation_max_m"
    assert off(sim["baseline"][key], phy["baseline"][key]) <= 0.15
    assert off(ideal["baseline"][key], phy["baseline"][key]) > 0.25
    for key in ADAPTIVE:
        assert off(sim["adaptive"][key], phy["adaptive"][key]) <= 0.25, key
    assert (
        off(
            ideal["adaptive"]["formation_error_max_pct"], phy["adaptive"]["formation_error_max_pct"]
        )
        > 0.25
    )
