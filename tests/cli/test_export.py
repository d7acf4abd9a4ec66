"""formctl export / animate / evaluate, as a user runs them, read back with each
format's own library and compared with timeseries.csv.

One short run (3 s at dt = 10 ms: 300 ticks per variant, adaptive and baseline) with noise-free
sensing, so that a recording of its true poses is exactly what its controller saw and
`formctl evaluate` must give its metrics back (to the CSV's 9 significant digits, far inside the
issue's 1 %).
"""

from __future__ import annotations

import json
import shutil
import time
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app

TICKS = 300
ROBOTS = 3
RUN_ARGS = [
    "--set",
    "time.duration=3",
    "--set",
    "time.settle=1",
    "--set",
    "sensing.noise_xy=0",
    "--set",
    "sensing.noise_psi=0",
    "--no-plots",
    "--json",
]


def cli(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("results")
    code, stdout, stderr = cli("run", "--out", str(root), *RUN_ARGS)
    assert code == 0, stderr
    return Path(json.loads(stdout)["run_dir"])


@pytest.fixture(scope="module")
def ts(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(run_dir / "timeseries.csv")


def series(ts: pd.DataFrame, variant: str, robot: int, column: str) -> np.ndarray:
    d = ts[(ts["variant"] == variant) & (ts["robot"] == robot)]
    return d[column].to_numpy(float)


def export(run_dir: Path, fmt: str, out: Path | None = None) -> Path:
    code, stdout, stderr = cli(
        "export", str(run_dir), "--format", fmt, *(["--out", str(out)] if out else [])
    )
    assert code == 0, stderr
    return Path(stdout.strip())


@pytest.fixture(scope="module")
def mcap(run_dir: Path) -> Path:
    """The run exported to MCAP, at its default target."""
    return export(run_dir, "mcap")


@pytest.fixture(scope="module")
def bag(run_dir: Path) -> Path:
    """The run exported to rosbag2, at its default target."""
    return export(run_dir, "rosbag2")


def test_mcap_has_foxglove_topics_schemas_and_one_message_per_tick(run_dir, ts, mcap):
    from mcap.reader import make_reader

    path = mcap
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {
            summary.channels[k].topic: n
            for k, n in summary.statistics.channel_message_counts.items()
        }
        signals = [
            (m.log_time, json.loads(m.data))
            for _, _, m in reader.iter_messages(topics=["/adaptive/robot1/signals"])
        ]
    assert topics["/path"] == "foxglove.SceneUpdate" and counts["/path"] == 1
    for v in ("adaptive", "baseline"):
        assert topics[f"/{v}/scene"] == "foxglove.SceneUpdate"
        assert counts[f"/{v}/scene"] == TICKS
        for i in range(ROBOTS):
            assert topics[f"/{v}/robot{i}/pose"] == "foxglove.PoseInFrame"
            assert topics[f"/{v}/robot{i}/reference"] == "foxglove.PoseInFrame"
            assert topics[f"/{v}/robot{i}/signals"] == "formctl.Signals"
            for kind in ("pose", "reference", "signals"):
                assert counts[f"/{v}/robot{i}/{kind}"] == TICKS
    assert topics["/tf"] == "foxglove.FrameTransforms" and counts["/tf"] == 2 * TICKS
    assert len(topics) == 2 + 2 * (1 + 3 * ROBOTS)
    t = series(ts, "adaptive", 1, "t")
    start = started_ns(run_dir)
    assert [ns for ns, _ in signals] == [start + round(x * 1e9) for x in t]
    np.testing.assert_allclose(
        [s["formation_error"] for _, s in signals],
        series(ts, "adaptive", 1, "formation_error"),
        rtol=1e-12,
    )
    assert path.read_bytes() == export(run_dir, "mcap", run_dir / "again.mcap").read_bytes()


def started_ns(run_dir: Path) -> int:
    """The run's start as its summary.json records it (ISO 8601, to the second), Unix ns; a
    run made by this test, so within the last hour."""
    started = json.loads((run_dir / "summary.json").read_text())["provenance"]["started"]
    epoch = datetime.fromisoformat(started).timestamp()
    assert abs(epoch - time.time()) < 3600
    return round(epoch) * 10**9


def tf_messages(path: Path) -> list[tuple[int, object]]:
    """(log time [ns], decoded foxglove.FrameTransforms) of every /tf message of an MCAP."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=["/tf"])]


def test_mcap_tf_puts_each_robots_frame_in_world_at_its_pose(run_dir, ts, mcap):
    tf = tf_messages(mcap)
    start = started_ns(run_dir)
    frames = {(x.parent_frame_id, x.child_frame_id) for _, m in tf for x in m.transforms}
    assert frames == {("world", f"{v}/robot{i}") for v in ("adaptive", "baseline")
                      for i in range(ROBOTS)}  # fmt: skip
    x, y, psi = (series(ts, "baseline", 2, c) for c in ("x", "y", "psi"))
    mine = [(ns, f) for ns, m in tf for f in m.transforms if f.child_frame_id == "baseline/robot2"]
    t = series(ts, "baseline", 2, "t")
    assert [ns for ns, _ in mine] == [start + round(v * 1e9) for v in t]
    assert all(f.timestamp.seconds * 10**9 + f.timestamp.nanos == ns for ns, f in mine)
    np.testing.assert_allclose([f.translation.x for _, f in mine], x, rtol=1e-12)
    np.testing.assert_allclose([f.translation.y for _, f in mine], y, rtol=1e-12)
    turn = [2 * np.arctan2(f.rotation.z, f.rotation.w) for _, f in mine]
    np.testing.assert_allclose(np.angle(np.exp(1j * (np.array(turn) - psi))), 0, atol=1e-9)


def test_mcap_stamps_a_drive_from_its_epoch_column(run_dir, tmp_path):
    """A drive records each tick's Unix time (µs) after t: the MCAP starts there, not at the
    second summary.json records."""
    copy = tmp_path / "drive"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("*.mcap"))
    ts = pd.read_csv(copy / "timeseries.csv", dtype=str, keep_default_na=False)
    epoch0 = 1_766_000_000.123456
    ts.insert(1, "epoch", [f"{epoch0 + float(t):.6f}" for t in ts["t"]])
    ts.to_csv(copy / "timeseries.csv", index=False)
    tf = tf_messages(export(copy, "mcap"))
    ns = sorted({n for n, _ in tf})  # one message per variant per tick
    assert ns[0] == 1_766_000_000_123_456_000
    assert ns[1] - ns[0] == 10_000_000 and len(ns) == TICKS  # dt = 10 ms


def test_a_start_that_is_no_time_is_refused_in_one_line(run_dir, tmp_path):
    copy = tmp_path / "edited"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("*.mcap"))
    summary = json.loads((copy / "summary.json").read_text())
    summary["provenance"]["started"] = "yesterday"
    (copy / "summary.json").write_text(json.dumps(summary))
    code, _, stderr = cli("export", str(copy), "--format", "mcap")
    assert code == 2
    assert stderr.strip().splitlines() == [
        f"error: {copy / 'summary.json'}: provenance.started 'yesterday' is not an ISO 8601 time"
    ]


def test_rosbag2_reads_back_with_rosbags(run_dir, ts, bag):
    from rosbags.highlevel import AnyReader

    path = bag
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        conns = [
            c
            for c in reader.connections
            if c.topic in ("/baseline/robot2/pose", "/baseline/robot2/formation_error")
        ]
        got: dict[str, list] = {c.topic: [] for c in conns}
        for conn, _, raw in reader.messages(connections=conns):
            got[conn.topic].append(reader.deserialize(raw, conn.msgtype))
    assert types["/path"] == "nav_msgs/msg/Path" and counts["/path"] == 1
    for v in ("adaptive", "baseline"):
        for i in range(ROBOTS):
            assert types[f"/{v}/robot{i}/pose"] == "geometry_msgs/msg/PoseStamped"
            assert types[f"/{v}/robot{i}/reference"] == "geometry_msgs/msg/PoseStamped"
            for c in ("formation_error", "path_deviation", "theta_v", "theta_omega"):
                assert types[f"/{v}/robot{i}/{c}"] == "std_msgs/msg/Float64"
                assert counts[f"/{v}/robot{i}/{c}"] == TICKS
            assert counts[f"/{v}/robot{i}/pose"] == TICKS
    poses = got["/baseline/robot2/pose"]
    start = started_ns(run_dir)
    stamps = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in poses]
    assert stamps == [start + round(t * 1e9) for t in series(ts, "baseline", 2, "t")]
    np.testing.assert_allclose([p.pose.position.x for p in poses], series(ts, "baseline", 2, "x"))
    psi = [2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w) for p in poses]
    np.testing.assert_allclose(
        np.angle(np.exp(1j * (np.array(psi) - series(ts, "baseline", 2, "psi")))), 0, atol=1e-9
    )
    np.testing.assert_allclose(
        [m.data for m in got["/baseline/robot2/formation_error"]],
        series(ts, "baseline", 2, "formation_error"),
    )


def test_parquet_is_the_time_series_typed(run_dir, ts):
    back = pd.read_parquet(export(run_dir, "parquet"))
    assert list(back.columns) == list(ts.columns)
    assert back["variant"].tolist() == ts["variant"].tolist()
    np.testing.assert_array_equal(back["robot"], ts["robot"])
    num = [c for c in ts.columns if c not in ("variant", "robot")]
    np.testing.assert_allclose(back[num].to_numpy(float), ts[num].to_numpy(float), equal_nan=True)


def test_wide_csv_has_one_row_per_tick_and_a_column_per_variant_robot_channel(run_dir, ts):
    wide = pd.read_csv(export(run_dir, "csv-wide"))
    assert len(wide) == TICKS and np.all(np.diff(wide["t"]) > 0)  # one clock, never restarting
    assert len(wide.columns) == 1 + 2 * ROBOTS * (len(ts.columns) - 3)
    for v in ("adaptive", "baseline"):
        for i in range(ROBOTS):
            np.testing.assert_allclose(wide[f"{v}/robot{i}/y"], series(ts, v, i, "y"))


def test_export_refuses_bad_input_in_one_line(run_dir, tmp_path):
    for args in (["export", str(run_dir), "--format", "hdf5"], ["export", str(tmp_path)]):
        code, _, stderr = cli(*args)
        assert code == 2 and len(stderr.strip().splitlines()) == 1, stderr


def test_export_without_the_extra_names_it(run_dir, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags → ImportError
    code, _, stderr = cli("export", str(run_dir), "--format", "rosbag2")
    assert code == 2 and "pip install 'formctl[interop]'" in stderr


def _frames(data_dir: Path, fps: float, speed: float, width: int) -> list[np.ndarray]:
    from formctl.figures.animation import frames
    from formctl.results.export.run_data import read_run

    return list(frames(read_run(data_dir), fps, speed, width))


def test_animate_writes_a_playable_mp4_and_gif(run_dir, tmp_path):
    import imageio_ffmpeg
    from PIL import Image

    # 3 s at 6× speed and 10 fps: frames at t = 0, 0.6, … 2.4 s (the last tick is 2.99 s).
    expected = _frames(run_dir, 10, 6, 480)
    assert len(expected) == 5 and expected[0].shape == (256, 480, 3)
    assert np.abs(expected[0].astype(int) - expected[-1]).mean() > 1  # the robots moved
    code, stdout, stderr = cli(
        "animate",
        str(run_dir),
        "--fps",
        "10",
        "--speed",
        "6",
        "--width",
        "480",
        "--out",
        str(tmp_path / "a.mp4"),
    )
    assert code == 0, stderr
    reader = imageio_ffmpeg.read_frames(stdout.strip())
    meta = reader.__next__()
    assert tuple(meta["size"]) == (480, 256) and meta["fps"] == 10
    video = [np.frombuffer(b, np.uint8).reshape(256, 480, 3) for b in reader]
    assert len(video) == 5
    for got, want in ((video[0], expected[0]), (video[-1], expected[-1])):
        assert np.abs(got.astype(int) - want).mean() < 4  # lossy H.264, same picture
    assert (
        np.abs(video[-1].astype(int) - expected[0]).mean()
        > np.abs(video[-1].astype(int) - expected[-1]).mean()
    )
    code, stdout, stderr = cli(
        "animate",
        str(run_dir),
        "--gif",
        "--fps",
        "10",
        "--speed",
        "6",
        "--width",
        "480",
        "--out",
        str(tmp_path / "a.gif"),
    )
    assert code == 0, stderr
    with Image.open(stdout.strip()) as gif:
        assert gif.n_frames == 5 and gif.size == (480, 256)
        first = np.asarray(gif.convert("RGB"), int)
        gif.seek(gif.n_frames - 1)
        last = np.asarray(gif.convert("RGB"), int)
    assert np.abs(first - expected[0]).mean() < 4 and np.abs(last - expected[-1]).mean() < 4


def _metrics(run: Path, variant: str) -> dict:
    return json.loads((run / "summary.json").read_text())["variants"][variant]


JUDGED = (
    "formation_error_max_pct",
    "formation_error_rms_pct",
    "interdistance_error_max_pct",
    "path_deviation_max_m",
    "path_deviation_rms_m",
    "leader_tracking_error_max_m",
)


def test_evaluate_a_recording_of_a_sim_run_gives_its_metrics_back(run_dir, ts, bag, tmp_path):
    jsonl = tmp_path / "rec.jsonl"
    d = ts[ts["variant"] == "baseline"]
    jsonl.write_text(
        "".join(
            json.dumps({"t": 100 + t, "robot": int(r), "x": x, "y": y, "psi": p}) + "\n"
            for t, r, x, y, p in zip(d["t"], d["robot"], d["x"], d["y"], d["psi"], strict=True)
        )
    )
    cases = [
        (bag, [f"--map=/adaptive/robot{i}/pose={i}" for i in range(ROBOTS)], "adaptive"),
        (jsonl, [], "baseline"),  # a clock starting at 100 s: t = 0 is the first pose
    ]
    for rec, extra, variant in cases:
        code, stdout, stderr = cli(
            "evaluate",
            str(rec),
            "--scenario",
            str(run_dir / "scenario.yaml"),
            *extra,
            "--out",
            str(tmp_path),
            "--no-plots",
            "--json",
        )
        assert code == 0, stderr
        out = Path(json.loads(stdout)["run_dir"])
        summary = json.loads((out / "summary.json").read_text())
        assert summary["backend"] == "recording" and summary["ticks"] == TICKS
        want, got = _metrics(run_dir, variant), summary["variants"]["recording"]
        for key in JUDGED:
            assert got[key] == pytest.approx(want[key], rel=0.01), key
        assert got["pass"] == want["pass"]
        assert got["theta_residual_v_max"] is None  # the recording has no Θ nor m


def test_evaluate_bad_map_is_one_line(run_dir, bag, tmp_path):
    for extra in (["--map", "/nope=0"], ["--map", "/adaptive/robot0/pose"]):
        code, _, stderr = cli(
            "evaluate",
            str(bag),
            "--scenario",
            str(run_dir / "scenario.yaml"),
            *extra,
            "--out",
            str(tmp_path),
        )
        assert code == 2 and len(stderr.strip().splitlines()) == 1, stderr
