"""`formctl identify` on a recording made elsewhere: the commands and poses of a simulated run
written as a rosbag2 (``geometry_msgs/Twist`` on cmd_vel, its time the log time), an MCAP
(``TwistStamped``) and a CSV (pose rows and command rows apart), read by evaluate's readers.

The run is column3 on the plant of tests/identify/test_identify.py (command delay 0.03 s, motor
lag 0.05 s, efficiency v 0.85, no disturbance). Each command is stamped at the tick the
controller sent it and held to the next, so the tick means identify takes of the hold are the
run's commands, and its poses are the run's true ones: the plant must come back within the
done-when's tolerances (10 %, the delay within a tick), the unknown disturbance fitted as a
bias near zero.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

pytest.importorskip("mcap")  # the interop extra (the recording builders write MCAP and bags)
pytest.importorskip("rosbags")

from formctl.cli import app  # noqa: E402
from formctl.identify.external import held  # noqa: E402
from tests.experiments import recording_files as rf  # noqa: E402
from tests.identify.test_identify import recovered, simulate  # noqa: E402

T0 = 100.0  # the recording's time of the run's t = 0 [s]
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
MAPS = [a for i in range(3)
        for a in ("--map", f"/robot{i}/pose={i}", "--map", f"/robot{i}/cmd_vel={i}")]  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulate(tmp_path_factory.mktemp("column3"), "column3")


@pytest.fixture(scope="module")
def run(folder: Path) -> pd.DataFrame:
    ts = pd.read_csv(folder / "timeseries.csv")
    return ts[ts["variant"] == "adaptive"].sort_values(["t", "robot"])


def twist(v: float, omega: float, t: float | None = None) -> bytes:
    """A CDR Twist, or a TwistStamped stamped ``t``."""
    store = rf._store()
    ts = store.types
    msg = ts[TWIST](
        linear=ts["geometry_msgs/msg/Vector3"](x=v, y=0.0, z=0.0),
        angular=ts["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=omega),
    )
    if t is None:
        return bytes(store.serialize_cdr(msg, TWIST))
    sec = int(t)
    stamped = ts[TWIST_STAMPED](
        header=ts["std_msgs/msg/Header"](
            stamp=ts["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
            frame_id="base_link",
        ),
        twist=msg,
    )
    return bytes(store.serialize_cdr(stamped, TWIST_STAMPED))


def rows(run: pd.DataFrame):
    for r in run.itertuples():
        yield int(r.robot), T0 + r.t, r


def rosbag2(path: Path, run: pd.DataFrame) -> Path:
    """PoseStamped on /robot<i>/pose, Twist on /robot<i>/cmd_vel (sqlite3, by rosbags)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = rf._store()
    with Writer(path, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        poses = [w.add_connection(f"/robot{i}/pose", rf.POSE, typestore=store) for i in range(3)]
        cmds = [w.add_connection(f"/robot{i}/cmd_vel", TWIST, typestore=store) for i in range(3)]
        for i, t, r in rows(run):
            ns = int(round(t * 1e9))
            w.write(poses[i], ns, rf.pose_cdr(t, r.x, r.y, r.psi))
            w.write(cmds[i], ns, twist(r.v, r.omega))
    return path


def mcap(path: Path, run: pd.DataFrame) -> Path:
    """PoseStamped and TwistStamped (header stamps; log times 5 ms late), by mcap."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="test")
        ps, cs = (w.register_schema(n, "ros2msg", b"") for n in (rf.POSE, TWIST_STAMPED))
        poses = [w.register_channel(f"/robot{i}/pose", "cdr", ps) for i in range(3)]
        cmds = [w.register_channel(f"/robot{i}/cmd_vel", "cdr", cs) for i in range(3)]
        for i, t, r in rows(run):
            ns = int(round((t + 0.005) * 1e9))
            w.add_message(poses[i], log_time=ns, data=rf.pose_cdr(t, r.x, r.y, r.psi),
                          publish_time=ns)  # fmt: skip
            w.add_message(cmds[i], log_time=ns, data=twist(r.v, r.omega, t), publish_time=ns)
        w.finish()
    return path


def bag1(path: Path, run: pd.DataFrame) -> Path:
    """A ROS 1 bag (lz4 chunks) of PoseStamped and Twist, by rosbags."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    ts = store.types
    w = Writer(path)
    w.set_compression(Writer.CompressionFormat.LZ4)
    with w:
        poses = [w.add_connection(f"/robot{i}/pose", rf.POSE, typestore=store) for i in range(3)]
        cmds = [w.add_connection(f"/robot{i}/cmd_vel", TWIST, typestore=store) for i in range(3)]
        for i, t, r in rows(run):
            sec, ns = int(t), int(round(t * 1e9))
            pose = ts[rf.POSE](
                header=ts["std_msgs/msg/Header"](seq=0, frame_id="world",
                    stamp=ts["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns - sec * 10**9)),
                pose=ts["geometry_msgs/msg/Pose"](
                    position=ts["geometry_msgs/msg/Point"](x=r.x, y=r.y, z=0.0),
                    orientation=ts["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=np.sin(r.psi / 2), w=np.cos(r.psi / 2))),
            )  # fmt: skip
            vec = ts["geometry_msgs/msg/Vector3"]
            cmd = ts[TWIST](linear=vec(x=r.v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=r.omega))
            w.write(poses[i], ns, store.serialize_ros1(pose, rf.POSE))
            w.write(cmds[i], ns, store.serialize_ros1(cmd, TWIST))
    return path


def table(path: Path, run: pd.DataFrame) -> Path:
    """A CSV of named robots: a pose row and a command row (x, y blank) per tick."""
    names = np.array(["east", "north", "west"])[run["robot"].to_numpy()]
    t = (T0 + run["t"]).to_numpy()
    pose = pd.DataFrame({"t": t, "robot": names, "x": run["x"], "y": run["y"],
                         "psi": run["psi"], "v": np.nan, "omega": np.nan})  # fmt: skip
    cmd = pose.assign(x=np.nan, y=np.nan, psi=np.nan, v=run["v"].to_numpy(),
                      omega=run["omega"].to_numpy())  # fmt: skip
    pd.concat([pose, cmd]).sort_values("t", kind="stable").to_csv(
        path, index=False, float_format="%.12g"
    )
    return path


def jsonl(path: Path, run: pd.DataFrame) -> Path:
    """JSON lines of robots 0 … 2: a pose and its command in one object per tick."""
    with open(path, "w") as f:
        for i, t, r in rows(run):
            obj = {"t": t, "robot": i, "x": r.x, "y": r.y, "psi": r.psi, "v": r.v,
                   "omega": r.omega}  # fmt: skip
            f.write(json.dumps(obj) + "\n")
    return path


def identify(rec: Path, *extra: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(app, ["identify", str(rec), "-S", "column3", "--json", *extra])
    return r.exit_code, r.stdout, r.stderr


def recovered_with_bias(out: str) -> dict:
    got = json.loads(out)
    recovered(got)
    for name in ("v", "omega"):
        bias = got["channels"][name]["bias"]["value"]
        assert abs(bias) < 1e-3, (name, bias)  # no disturbance: a bias of nothing
    return got


def test_a_rosbag2_of_twists_gives_the_plant(run: pd.DataFrame, tmp_path: Path) -> None:
    bag = rosbag2(tmp_path / "bag", run)
    code, out, err = identify(bag, *MAPS, "--check")
    assert code == 0, err
    got = recovered_with_bias(out)
    assert got["commands"] == "bag (rosbag2)"
    # the replay through the identified plant follows the recording; the ideal plant keeps
    # the 15 % of v the robot loses and falls behind (tests/identify/test_identify.py)
    assert got["check"]["identified"]["position_max_m"] < 1e-3
    assert got["check"]["ideal"]["position_max_m"] > 0.05
    assert Path(got["fragment"]) == tmp_path / "bag-identified-plant.yaml"
    assert "plant:" in (tmp_path / "bag-identified-plant.yaml").read_text()


def test_an_mcap_of_stamped_twists_gives_the_plant(run: pd.DataFrame, tmp_path: Path) -> None:
    code, out, err = identify(mcap(tmp_path / "drive.mcap", run), *MAPS, "--resamples", "50")
    assert code == 0, err
    assert recovered_with_bias(out)["commands"] == "drive.mcap (mcap)"


def test_a_ros1_bag_of_twists_gives_the_plant(run: pd.DataFrame, tmp_path: Path) -> None:
    code, out, err = identify(bag1(tmp_path / "run.bag", run), *MAPS, "--resamples", "50")
    assert code == 0, err
    assert recovered_with_bias(out)["commands"] == "run.bag (bag)"


def test_a_csv_with_v_and_omega_gives_the_plant(run: pd.DataFrame, tmp_path: Path) -> None:
    maps = ["--map", "east=0", "--map", "north=1", "--map", "west=2"]
    code, out, err = identify(table(tmp_path / "run.csv", run), *maps, "--resamples", "50")
    assert code == 0, err
    recovered_with_bias(out)


def test_json_lines_with_v_and_omega_give_the_plant(run: pd.DataFrame, tmp_path: Path) -> None:
    code, out, err = identify(jsonl(tmp_path / "run.jsonl", run), "--resamples", "50")
    assert code == 0, err
    recovered_with_bias(out)


def test_a_run_folder_takes_no_recording_options(folder: Path) -> None:
    r = CliRunner().invoke(app, ["identify", str(folder), "-S", "column3"])
    assert "are for a recording" in one_line(r.exit_code, r.stderr)
    assert not (folder / "identified-plant.yaml").exists()


def test_the_hold_is_averaged_over_each_tick() -> None:
    """Commands 1 at 0.25 s and 3 at 1.5 s on ticks of 1 s: tick 0 holds nothing for a
    quarter, then 1 (0.75); tick 1 holds 1 for half and 3 for half (2); tick 2 holds 3."""
    u = held(np.array([0.25, 1.5]), np.array([[1.0, -1.0], [3.0, 0.0]]), np.arange(4.0))
    np.testing.assert_allclose(u, [[0.75, -0.75], [2.0, -0.5], [3.0, 0.0]])
    # sent on the ticks, each tick's mean is the command of its tick
    np.testing.assert_allclose(held(np.arange(3.0), np.arange(6.0).reshape(3, 2), np.arange(4.0)),
                               np.arange(6.0).reshape(3, 2))  # fmt: skip


def one_line(code: int, err: str) -> str:
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_a_recording_without_commands_says_identify_needs_them(tmp_path: Path) -> None:
    rec = rf.pose_mcap(tmp_path / "poses.mcap")
    line = one_line(*identify(rec, "--map", "/robot0/pose=0", "--map", "/robot1/pose=1",
                              "--map", "/robot2/pose=2")[::2])  # fmt: skip
    assert "poses.mcap: no commands" in line and "identify needs the commands" in line


def small(run: pd.DataFrame) -> pd.DataFrame:
    return run[run["t"] < 2.0][["t", "robot", "x", "y", "psi", "v", "omega"]]


@pytest.mark.parametrize(
    ("edit", "says"),
    [
        (lambda df: df.drop(columns="omega"), "a column v but none omega"),
        (lambda df: df.assign(v=df["v"].astype(object).where(df.index != df.index[7], "fast")),
         "line 9: v, omega"),
        (lambda df: df.assign(omega=df["omega"].where(df.index != df.index[4])),
         "line 6: v, omega"),
        (lambda df: df.assign(v=df["v"].where(df.index != df.index[3], 1e6)), "line 5: command v"),
        (lambda df: df.drop(columns=["v", "omega"]), "no commands"),
        (lambda df: df[~((df["robot"] == 2) & (df["t"] < 0.05))],
         "robot 2 has no pose within dt/2 of t = 0"),
        (lambda df: df[~((df["robot"] == 1) & (df["t"] > 0.5) & (df["t"] < 1.0))],
         "robot 1 has no pose from 0.510 s"),
    ],
)  # fmt: skip
def test_bad_commands_and_gaps_are_one_line_naming_the_file(run, tmp_path, edit, says) -> None:
    path = tmp_path / "rec.csv"
    edit(small(run)).to_csv(path, index=False)
    line = one_line(*identify(path)[::2])
    assert "rec.csv" in line and says in line, line


def test_a_robot_without_commands_mapped_is_named(run: pd.DataFrame, tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    df = small(run)
    df.assign(v=df["v"].where(df["robot"] != 2), omega=df["omega"].where(df["robot"] != 2)).to_csv(
        path, index=False
    )
    line = one_line(*identify(path)[::2])
    assert "no commands for robot(s) [2]" in line and "sources with commands: 0, 1" in line


def test_a_recording_needs_a_scenario_and_a_run_folder_none(run, tmp_path: Path) -> None:
    path = tmp_path / "rec.csv"
    small(run).to_csv(path, index=False)
    r = CliRunner().invoke(app, ["identify", str(path)])
    assert "identify needs --scenario" in one_line(r.exit_code, r.stderr)


def test_the_commands_are_read_within_the_limits(run, tmp_path: Path, monkeypatch) -> None:
    import formctl.experiments.recording.commands as commands

    monkeypatch.setattr(commands, "MAX_COMMANDS", 100)
    path = tmp_path / "rec.csv"
    small(run).to_csv(path, index=False)
    assert "more than 100 commands" in one_line(*identify(path)[::2])


def test_a_recording_is_read_before_the_fit_loads(run: pd.DataFrame, tmp_path: Path) -> None:
    """Reading (and refusing) a recording loads neither scipy nor the compiled kernels: a
    hostile file ends within the readers' bounds, not after the fit's libraries."""
    import subprocess
    import sys

    path = tmp_path / "rec.csv"
    small(run).to_csv(path, index=False)
    code = (
        "import sys; from formctl import identify as ident; "
        "from formctl.scenario import load_scenario; "
        f"rec = ident.read_external(__import__('pathlib').Path({str(path)!r}), "
        "load_scenario('formctl/scenarios/column3.yaml'), None); "
        "print(rec.pose.shape, sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'numba'}))"
    )
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                         check=True).stdout  # fmt: skip
    assert out.split() == ["(3,", "200,", "3)", "[]"], out
