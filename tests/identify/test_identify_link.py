"""`formctl identify` on a drive folder reads the commands the robots were sent, ``link.csv``'s
wheels, not the controller's (v, ω) of ``timeseries.csv``.

The recording: one e-puck2 at 50 Hz commanded square waves in v (0.06 ± 0.03 m/s, period 1.3 s)
and ω (±1.2 rad/s, period 2.1 s) through `WheelCommander` with epuck3's rate limits (0.5 m/s²,
10 rad/s²: a 0.06 m/s step takes 6 ticks, a 2.4 rad/s one 12), its poses those of the sent
wheels through the plant of 2 ticks' delay, a 0.05 s lag and efficiency v 0.85. From link.csv
identify's model is that plant exactly (within 2 %, the delay exact); from the controller's
commands the ramps are a lag and delay the robot does not have: here 4 ticks and τ 0.12 s
(0.197 s of delay and lag against the plant's 0.09 s; on a 25 s emulated drive of excite3 with
these limits 0.08 s and τ 0.063 s, against 0.04 s and 0.056 s from its link.csv).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from formctl import identify as ident
from formctl.backends.epuck.wheels import WheelCommander
from formctl.cli import app

DT, R, L, SPR = 0.02, 0.0205, 0.053, 1000
MPS = 2 * np.pi * R / SPR


def truth() -> ident.Identified:
    def one(v: float) -> ident.Estimate:
        return ident.Estimate(v, v, v)

    chans = {
        name: ident.ChannelFit(tau=one(0.05), efficiency=one(k), bias=None, r2=1.0, rms=0.0)
        for name, k in (("v", 0.85), ("omega", 1.0))
    }
    return ident.Identified(DT, one(2.0), chans, 0, 1, True)


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t = np.arange(2000) * DT
    u = np.stack(
        [
            0.06 + 0.03 * np.sign(np.sin(2 * np.pi * t / 1.3)),
            1.2 * np.sign(np.sin(2 * np.pi * t / 2.1)),
        ],
        1,
    )
    cmd = WheelCommander([R], [L], [SPR], [1000.0], accel_v=0.5, accel_omega=10.0, dt=DT)
    wheels = np.array([np.ravel(cmd(u[k])[:2]) for k in range(len(t))])  # (T, 2) steps/s
    sent = ident.to_body(wheels[None] * MPS, np.array([[L / 2]]))
    rest = ident.Recording(dt=DT, pose=np.zeros((1, len(t), 3)), u=sent, m=None)
    pose = ident.replay(rest, truth())[0]
    folder = tmp_path_factory.mktemp("drive")
    pd.DataFrame(
        {"t": t, "robot": 0, "x": pose[:, 0], "y": pose[:, 1], "psi": pose[:, 2],
         "v": u[:, 0], "omega": u[:, 1]}
    ).to_csv(folder / "timeseries.csv", index=False)  # fmt: skip
    pd.DataFrame(
        {"tick": np.arange(1, len(t) + 1), "t": t + DT, "robot": 0, "left": wheels[:, 0],
         "right": wheels[:, 1]}
    ).to_csv(folder / "link.csv", index=False)  # fmt: skip
    (folder / "summary.json").write_text(json.dumps({"backend": "robots"}))
    (folder / "scenario.yaml").write_text(yaml.safe_dump({"time": {"dt": DT}}))
    return folder


def identified(folder: Path) -> dict:
    result = CliRunner().invoke(app, ["identify", str(folder), "--resamples", "30", "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_the_sent_wheels_give_the_plant(drive: Path) -> None:
    fit = identified(drive)
    assert fit["commands"] == "link.csv"
    assert fit["command_delay_ticks"]["value"] == 2
    assert fit["plant"]["actuator_tau"] == pytest.approx(0.05, rel=0.02)
    assert fit["channels"]["v"]["efficiency"]["value"] == pytest.approx(0.85, rel=0.02)
    assert fit["channels"]["omega"]["efficiency"]["value"] == pytest.approx(1.0, rel=0.02)


def test_the_controllers_commands_take_the_ramps_for_lag(drive: Path, tmp_path: Path) -> None:
    bare = tmp_path / "bare"
    shutil.copytree(drive, bare)
    (bare / "link.csv").unlink()
    fit = identified(bare)
    assert fit["commands"] == "timeseries.csv"
    late = fit["command_delay_s"]["value"] + fit["plant"]["actuator_tau"]
    assert late > 1.5 * (2 * DT + 0.05)


def test_a_link_csv_that_misses_ticks_is_one_line_and_exit_2(drive: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(drive, bad)
    link = pd.read_csv(bad / "link.csv")
    link.iloc[:-5].to_csv(bad / "link.csv", index=False)
    result = CliRunner().invoke(app, ["identify", str(bad), "--resamples", "20"])
    assert result.exit_code == 2
    assert "link.csv: robot 0 has 1995 ticks" in result.output
