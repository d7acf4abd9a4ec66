"""`formctl identify` on a `formctl drive` of the emulated e-pucks with a configured plant: the
loop as a lab runs it (the link, the wheel commander, integer wheel steps, the tracker's UDP
frames at 50 Hz, real time), identified to the plant the emulator was given.

The plant: excite3's (50 Hz, its raised rate limits) with a 0.03 s link delay, a 0.05 s motor
lag and 15 % of the forward velocity lost (`formctl.plant.RobotPlant`, the simulator's terms on
the emulator's clock), no disturbance, a noiseless tracker. The tolerances are the done-when's:
10 % on τ and K, one control tick (0.02 s) on the delay, which here includes the tracker frame's
age and the link's own latency (measured over 25 s: 0.04 s, τ 0.048 s, K_v 0.847, K_ω 0.999,
R² 0.85 and 0.999). The drive's ticks jitter against the tracker's frames, so the fit averages
velocity and prediction over 0.1 s (``--smooth``), which keeps the model exact; an R² below 0.5
would say the fit explains little of the drive.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from formctl.backends.epuck.emulator import Emulator, TrackerConfig
from formctl.cli import app
from formctl.loop.runner import build_batch
from formctl.plant import RobotPlant
from formctl.scenario import load_scenario
from tests.cli.test_robots import free_udp_port
from tests.conftest import session_pose_key

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "formctl" / "scenarios" / "excite3.yaml")
PLANT = [
    "plant.command_delay=0.03",
    "plant.actuator_tau=0.05",
    "plant.efficiency=[{v: {bias: 0.85}}]",
    "disturbance.scale=0",
]

pytestmark = pytest.mark.realtime


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    s = load_scenario(SCENARIO, PLANT)
    n = s.formation.robots
    port = free_udp_port()
    tracker = TrackerConfig(
        port=port, rate=50, noise_xy=0.0, noise_psi=0.0, ids=list(range(n)),
        key=session_pose_key(),
    )  # fmt: skip
    emu = Emulator(
        n,
        poses=build_batch([s]).initial[0],
        tracker=tracker,
        plants=[RobotPlant(s, i) for i in range(n)],
    )
    out = tmp_path_factory.mktemp("drive")
    with emu:
        args = ["drive", SCENARIO, "--out", str(out), "--no-plots", "--duration", "25",
                "--poses", f"udp://127.0.0.1:{port}"]  # fmt: skip
        for url in emu.urls:
            args += ["-p", url]
        for a in PLANT:
            args += ["--set", a]
        result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    (folder,) = (out / "excite3").iterdir()
    return folder


def test_the_emulated_plant_is_identified(drive: Path) -> None:
    result = CliRunner().invoke(
        app, ["identify", str(drive), "--smooth", "0.1", "--resamples", "50", "--json"]
    )
    assert result.exit_code == 0, result.output
    fit = json.loads(result.stdout)
    assert abs(fit["command_delay_s"]["value"] - 0.03) <= fit["dt"] + 1e-9
    assert fit["plant"]["actuator_tau"] == pytest.approx(0.05, rel=0.1)
    ch = fit["channels"]
    assert ch["v"]["efficiency"]["value"] == pytest.approx(0.85, rel=0.1)
    assert ch["omega"]["efficiency"]["value"] == pytest.approx(1.0, rel=0.1)
    assert np.isfinite(ch["v"]["r2"]) and ch["v"]["r2"] > 0.5
