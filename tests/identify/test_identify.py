"""`formctl identify` recovers the plant a run was simulated on, refuses what a recording does
not excite, and its replay tells the identified plant from the ideal one.

The known plant: a 0.03 s link delay (3 ticks at dt = 0.01 s), a 0.05 s motor lag and 15 % of
the forward velocity lost (efficiency v 0.85), with no disturbance. The run's poses are the
simulator's true ones (`formctl.kernels.plant_tick`: the same delay, lag and efficiency), so
identify's model is that plant exactly: 10 % on τ and K, one tick on the delay is the
done-when tolerance, far above what the fit leaves on noise-free poses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from formctl import identify as ident
from formctl.cli import app

PLANT = [
    "--set", "plant.command_delay=0.03",
    "--set", "plant.actuator_tau=0.05",
    "--set", "plant.efficiency=[{v: {bias: 0.85}}]",
    "--set", "disturbance.scale=0",
]  # fmt: skip


def simulate(tmp: Path, scenario: str, duration: float = 10.0, plant: list[str] = PLANT) -> Path:
    """The run folder of ``scenario`` simulated for ``duration`` s with the ``plant`` overrides."""
    result = CliRunner().invoke(
        app,
        ["run", scenario, *plant, "--set", f"time.duration={duration:g}", "--set", "time.settle=5",
         "--out", str(tmp), "--no-plots", "--json"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    return Path(json.loads(result.stdout)["run_dir"])


@pytest.fixture(scope="module")
def column3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(tmp_path_factory.mktemp("column3"), "column3")


@pytest.fixture(scope="module")
def excite3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(tmp_path_factory.mktemp("excite3"), "excite3", duration=50.0)


def recovered(result: dict) -> None:
    """Each parameter within 10 %, the delay within one tick (0.03 s is 3 ticks of column3's
    0.01 s, 1.5 of excite3's 0.02 s, which the simulator rounds to 2)."""
    assert abs(result["command_delay_s"]["value"] - 0.03) <= result["dt"] + 1e-9
    for name in ("v", "omega"):
        assert result["channels"][name]["actuator_tau"]["value"] == pytest.approx(0.05, rel=0.1)
    assert result["channels"]["v"]["efficiency"]["value"] == pytest.approx(0.85, rel=0.1)
    assert result["channels"]["omega"]["efficiency"]["value"] == pytest.approx(1.0, rel=0.1)
    plant = result["plant"]
    assert abs(plant["command_delay"] - 0.03) <= result["dt"] + 1e-9
    assert plant["actuator_tau"] == pytest.approx(0.05, rel=0.1)


def test_identify_recovers_the_simulated_plant_on_column3(column3: Path) -> None:
    result = CliRunner().invoke(app, ["identify", str(column3), "--json", "--check"])
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    recovered(got)
    # The replay through the identified plant follows the recording; the ideal plant, which
    # keeps the 15 % of v the robot loses, falls behind by ~0.15 · 0.06 m/s · 10 s ≈ 0.09 m.
    assert got["check"]["identified"]["position_max_m"] < 1e-3
    assert got["check"]["ideal"]["position_max_m"] > 0.05
    assert Path(got["fragment"]) == column3 / ident.FRAGMENT


def test_identify_recovers_the_simulated_plant_on_the_excitation_scenario(excite3: Path) -> None:
    args = ["identify", str(excite3), "--json", "--check", "--resamples", "20"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    recovered(got)
    assert got["check"]["identified"]["position_max_m"] < 1e-3
    assert got["check"]["ideal"]["position_max_m"] > 0.05


def test_the_fragment_is_a_plant_section_the_scenario_accepts(column3: Path) -> None:
    import yaml

    from formctl.scenario import PlantConfig

    out = CliRunner().invoke(app, ["identify", str(column3), "--resamples", "20"])
    assert out.exit_code == 0, out.output
    plant = PlantConfig.model_validate(
        yaml.safe_load((column3 / ident.FRAGMENT).read_text())["plant"]
    )
    assert plant.delay_ticks(0.01) == (3, 0)
    assert plant.efficiency_for(0).v.bias == pytest.approx(0.85, rel=0.1)


def test_a_file_formctl_did_not_write_is_not_replaced(column3: Path, tmp_path: Path) -> None:
    mine = tmp_path / "plant.yaml"
    mine.write_text("mine\n")
    args = ["identify", str(column3), "--out", str(mine), "--resamples", "20"]
    refused = CliRunner().invoke(app, args)
    assert refused.exit_code == 2
    assert mine.read_text() == "mine\n"
    forced = CliRunner().invoke(app, [*args, "--force"])
    assert forced.exit_code == 0, forced.output
    assert "plant:" in mine.read_text()


def recording(u: np.ndarray, m: np.ndarray | None, truth: ident.Identified) -> ident.Recording:
    """Poses of one robot driven by commands u (T, 2) through plant ``truth`` with m (T, 2)."""
    rest = np.zeros((1, u.shape[0], 3))
    rec = ident.Recording(dt=0.01, pose=rest, u=u[None], m=None if m is None else m[None])
    return ident.Recording(dt=0.01, pose=ident.replay(rec, truth), u=u[None], m=rec.m)


def plant(delay: int, tau: float, kv: float, kw: float) -> ident.Identified:
    def one(v: float) -> ident.Estimate:
        return ident.Estimate(v, v, v)

    chans = {
        name: ident.ChannelFit(tau=one(tau), efficiency=one(k), bias=None, r2=1.0, rms=0.0)
        for name, k in (("v", kv), ("omega", kw))
    }
    return ident.Identified(0.01, one(float(delay)), chans, 0, 1, True)


def test_constant_commands_say_nothing_of_the_lag() -> None:
    """A straight run at constant speed and turn rate: after the start from rest, the lag and
    the delay change nothing of the motion."""
    u = np.tile([0.08, 0.3], (3000, 1))
    rec = recording(u, np.zeros_like(u), plant(3, 0.05, 0.85, 1.0))
    with pytest.raises(ident.NotExcitedError, match="lag"):
        ident.identify(rec, resamples=20)


def test_a_channel_never_commanded_is_refused() -> None:
    rng = np.random.default_rng(3)
    u = np.stack([0.05 + 0.02 * np.sign(np.sin(np.arange(3000) / 50)), np.zeros(3000)], 1)
    u[:, 0] += 0.002 * rng.standard_normal(3000)
    rec = recording(u, np.zeros_like(u), plant(2, 0.04, 0.9, 1.0))
    with pytest.raises(ident.NotExcitedError, match="omega channel"):
        ident.identify(rec, resamples=20)


def test_an_unknown_constant_disturbance_is_identified_as_a_bias() -> None:
    """Square waves in v and ω (periods 1.3 s and 2.1 s), m = (0.01 m/s, −0.2 rad/s) not
    recorded: the fit finds the plant and the bias; with a recorded m there is none."""
    t = np.arange(2000) * 0.01
    u = np.stack(
        [
            0.06 + 0.03 * np.sign(np.sin(2 * np.pi * t / 1.3)),
            0.8 * np.sign(np.sin(2 * np.pi * t / 2.1)),
        ],
        1,
    )
    m = np.tile([0.01, -0.2], (len(t), 1))
    truth = plant(4, 0.08, 0.9, 0.8)
    rec = recording(u, m, truth)
    blind = ident.Recording(dt=rec.dt, pose=rec.pose, u=rec.u, m=None)
    fit = ident.identify(blind, resamples=50)
    assert fit.delay_ticks.value == 4
    for name, k, bias in (("v", 0.9, 0.01), ("omega", 0.8, -0.2)):
        c = fit.channels[name]
        assert c.tau.value == pytest.approx(0.08, rel=0.02)
        assert c.efficiency.value == pytest.approx(k, rel=0.02)
        assert c.bias is not None and c.bias.value == pytest.approx(bias, rel=0.05)
        assert c.tau.low <= c.tau.value <= c.tau.high
    # Averaging velocity and prediction alike over 0.1 s keeps the model exact.
    smooth = ident.identify(blind, resamples=20, smooth=0.1)
    assert smooth.delay_ticks.value == 4
    assert smooth.channels["omega"].tau.value == pytest.approx(0.08, rel=0.02)
    assert smooth.channels["v"].efficiency.value == pytest.approx(0.9, rel=0.02)
    known = ident.identify(rec, resamples=20)
    assert all(c.bias is None for c in known.channels.values())
    assert known.channels["v"].efficiency.value == pytest.approx(0.9, rel=0.02)


def test_a_folder_without_a_timeseries_is_one_line_and_exit_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["identify", str(tmp_path)])
    assert result.exit_code == 2
    assert "no timeseries.csv" in result.output


def write_run(folder: Path, rec: ident.Recording) -> None:
    """``rec`` (one robot) as a formctl timeseries.csv with m columns of zeros."""
    t = np.arange(rec.pose.shape[1]) * rec.dt
    rows = ["t,variant,robot,x,y,psi,v,omega,m_v,m_omega"] + [
        f"{t[k]:.6f},adaptive,0,{float(p[0])!r},{float(p[1])!r},{float(p[2])!r},"
        f"{float(u[0])!r},{float(u[1])!r},0,0"
        for k, (p, u) in enumerate(zip(rec.pose[0], rec.u[0], strict=True))
    ]
    (folder / "timeseries.csv").write_text("\n".join(rows) + "\n")


def test_a_refusal_is_one_line_and_exit_2(tmp_path: Path) -> None:
    u = np.tile([0.08, 0.3], (3000, 1))
    write_run(tmp_path, recording(u, np.zeros_like(u), plant(3, 0.05, 0.85, 1.0)))
    result = CliRunner().invoke(app, ["identify", str(tmp_path)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "does not excite" in lines[0], result.output
    assert not (tmp_path / ident.FRAGMENT).exists()


def test_a_drive_of_real_robots_has_its_disturbance_fitted_as_a_bias(tmp_path: Path) -> None:
    """Real robots do not report m: a drive folder's m columns (zeros) are not taken as m."""
    t = np.arange(3000) * 0.01
    u = np.stack([0.06 + 0.03 * np.sign(np.sin(t / 0.3)), 0.8 * np.sign(np.sin(t / 0.5))], 1)
    write_run(tmp_path, recording(u, np.tile([0.01, 0.0], (len(t), 1)), plant(3, 0.05, 1, 1)))
    (tmp_path / "summary.json").write_text(json.dumps({"backend": "robots"}))
    result = CliRunner().invoke(app, ["identify", str(tmp_path), "--json", "--resamples", "20"])
    assert result.exit_code == 0, result.output
    got = json.loads(result.stdout)
    assert got["disturbance"] == "unknown (bias fitted)"
    assert got["channels"]["v"]["bias"]["value"] == pytest.approx(0.01, rel=0.05)
    assert got["channels"]["v"]["efficiency"]["value"] == pytest.approx(1.0, rel=0.02)


def test_a_timeseries_without_rows_is_one_line_and_exit_2(tmp_path: Path) -> None:
    (tmp_path / "timeseries.csv").write_text("t,robot,x,y,psi,v,omega\n")
    result = CliRunner().invoke(app, ["identify", str(tmp_path)])
    assert result.exit_code == 2
    assert "no rows" in result.output


def test_a_column_that_is_not_numbers_is_one_line_and_exit_2(tmp_path: Path) -> None:
    rows = ["t,robot,x,y,psi,v,omega"] + [f"{k / 100},0,{k},0,0,fast,0" for k in range(60)]
    (tmp_path / "timeseries.csv").write_text("\n".join(rows) + "\n")
    result = CliRunner().invoke(app, ["identify", str(tmp_path)])
    assert result.exit_code == 2
    assert "v, omega: not numbers" in result.output
