"""The MCAP and rosbag2 exports, assembled in bulk, against the same files written message by
message through the libraries' own writers (``mcap.writer.Writer.add_message`` with
`formctl.results.export.scene`'s messages, rosbags' ``Writer.write`` with its CDR serializer):
byte for byte, on a 5 s column3 run (500 ticks a variant), on the same run with poses not
known (NaN), exact zeros and −0 in it and a variant cut short (as a diverged one is), and on its
first 120 ticks in small chunks and blocks, so that chunk and block boundaries fall everywhere.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("mcap")  # the interop extra: pip install 'formctl[interop]'
pytest.importorskip("rosbags")

from formctl.cli import app  # noqa: E402
from formctl.errors import InputError  # noqa: E402
from formctl.loop.columns import COLUMNS  # noqa: E402
from formctl.results.export import mcap_chunks, mcap_file, rosbag, scene, wire  # noqa: E402
from formctl.results.export.run_data import RunData, read_run  # noqa: E402
from formctl.trajectory import dense_points  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> RunData:
    root = tmp_path_factory.mktemp("results")
    args = [
        "run",
        "column3",
        "--out",
        str(root),
        "--set",
        "time.duration=5",
        "--set",
        "time.settle=2.5",
    ]
    r = CliRunner().invoke(app, [*args, "--no-plots", "--json"])
    assert r.exit_code == 0, r.stderr
    return read_run(json.loads(r.stdout)["run_dir"])


def head(data: RunData, ticks: int) -> RunData:
    """The run's first ``ticks`` ticks of each variant."""
    cut = [dataclasses.replace(v, t=v.t[:ticks], values=v.values[:ticks]) for v in data.variants]
    return dataclasses.replace(data, variants=tuple(cut))


def hostile(data: RunData, cut_to: int = 259) -> RunData:
    """The run with robot 0's pose unknown at ticks 3…5, exact zeros and −0 in poses,
    references and signals, and the second variant cut to ``cut_to`` ticks."""
    a, b = data.variants
    values = a.values.copy()
    ix, iy, ip = (COLUMNS.index(c) for c in ("x", "y", "psi"))
    values[3:6, 0, [ix, iy, ip]] = np.nan
    values[7, 1, ix], values[8, 2, iy], values[9, 0, ip] = 0.0, -0.0, 0.0
    values[10, 1, ip] = math.pi  # cos(ψ/2) rounds to 6e-17, not 0
    values[11, :, COLUMNS.index("x_ref")] = 0.0
    values[12, 0, COLUMNS.index("theta_v")] = np.inf
    values[13, 2, COLUMNS.index("formation_error")] = -0.0
    cut = dataclasses.replace(b, t=b.t[:cut_to], values=b.values[:cut_to])
    return dataclasses.replace(data, variants=(dataclasses.replace(a, values=values), cut))


def mcap_one_by_one(data: RunData, chunk_size: int) -> bytes:
    """The MCAP file through ``Writer.add_message``, one message at a time."""
    from foxglove import messages as fm
    from mcap.writer import CompressionType, Writer

    f = io.BytesIO()
    w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start(profile=mcap_file.PROFILE, library=mcap_file.LIBRARY)
    ids = {}
    for cls in (fm.SceneUpdate, fm.FrameTransforms, fm.PoseInFrame):
        s = cls.get_schema()
        ids[s.name] = w.register_schema(s.name, s.encoding, s.data)
    sig = json.dumps(scene.signals_schema()).encode()
    ids["formctl.Signals"] = w.register_schema("formctl.Signals", "jsonschema", sig)
    ch = {}
    for topic, name in mcap_file.topics(data).items():
        ch[topic] = w.register_channel(
            topic, "json" if "Signals" in name else "protobuf", ids[name]
        )

    def put(topic: str, ns: int, payload: bytes) -> None:
        w.add_message(ch[topic], log_time=ns, data=payload, publish_time=ns, sequence=0)

    start = scene.start_ns(data.epoch0 or 0.0)
    put(
        "/path",
        start,
        scene.path_scene(dense_points(data.scenario.trajectory)[::10], start).encode(),
    )
    c = [COLUMNS.index(k) for k in ("x", "y", "psi", "x_ref", "y_ref", "psi_ref")]
    for v in data.variants:
        for k, t in enumerate(v.t):
            row, ns = v.values[k], start + scene.nanoseconds(t)
            put("/tf", ns, scene.frame_transforms(v.name, ns, row[:, c[:3]]).encode())
            tick = scene.tick_scene(v.name, ns, row[:, c[:3]], row[:, c[3:5]])
            put(f"/{v.name}/scene", ns, tick.encode())
            for i, r in enumerate(row):
                base = f"/{v.name}/robot{i}"
                put(f"{base}/pose", ns, scene.pose_in_frame(ns, *r[c[:3]]).encode())
                put(f"{base}/reference", ns, scene.pose_in_frame(ns, *r[c[3:]]).encode())
                msg = scene.signals(t, r, COLUMNS)
                put(f"{base}/signals", ns, json.dumps(msg, allow_nan=False).encode())
    w.finish()
    return f.getvalue()


def bag_one_by_one(data: RunData, target: Path) -> None:
    """The bag through rosbags' ``Writer.write`` and CDR serializer, one message at a time."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    m = rosbag._Messages(rosbag.typestore())
    kinds = rosbag.topics(data)
    with Writer(target, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {t: w.add_connection(t, k, typestore=m.store) for t, k in kinds.items()}
        start = scene.start_ns(data.epoch0 or 0.0)
        path = [m.pose(start, x, y, 0.0) for x, y in dense_points(data.scenario.trajectory)[::10]]
        w.write(
            conns["/path"], start, m.cdr(m.Path(header=m.header(start), poses=path), rosbag.PATH)
        )
        c = [COLUMNS.index(k) for k in ("x", "y", "psi", "x_ref", "y_ref", "psi_ref")]
        for v in data.variants:
            for k, t in enumerate(v.t):
                ns = start + scene.nanoseconds(t)
                for i, r in enumerate(v.values[k]):
                    base = f"/{v.name}/robot{i}"
                    w.write(conns[f"{base}/pose"], ns, m.cdr(m.pose(ns, *r[c[:3]]), rosbag.POSE))
                    w.write(
                        conns[f"{base}/reference"], ns, m.cdr(m.pose(ns, *r[c[3:]]), rosbag.POSE)
                    )
                    for name in rosbag.FLOATS:
                        msg = m.Float64(data=float(r[COLUMNS.index(name)]))
                        w.write(conns[f"{base}/{name}"], ns, m.cdr(msg, rosbag.FLOAT))


#: (chunk size [B], block [ticks], ticks kept of each variant): the whole run in the writer's
#: own sizes (four chunks, the damaged run three), and its first 120 ticks (19 chunks of 20 kB a
#: variant, the cut variant 87 ticks) in blocks of 7 ticks, so block and chunk boundaries fall at
#: every offset of each other. A block costs the writer its numpy calls whatever its length, so
#: small blocks go on a short run.
SIZES = [(mcap_chunks.CHUNK_SIZE, 2000, None), (20_000, 7, 120)]


@pytest.mark.parametrize("chunk_size, block, ticks", SIZES)
@pytest.mark.parametrize("damaged", [False, True])
def test_mcap_is_the_file_add_message_writes(run, monkeypatch, chunk_size, block, ticks, damaged):
    data = run if ticks is None else head(run, ticks)
    if damaged:
        data = hostile(data) if ticks is None else hostile(data, cut_to=87)
    monkeypatch.setattr(mcap_chunks, "CHUNK_SIZE", chunk_size)
    monkeypatch.setattr(mcap_file, "BLOCK_TICKS", block)
    f = io.BytesIO()
    counts = mcap_file.write_mcap(data, f)
    expected = mcap_one_by_one(data, chunk_size)
    assert f.getvalue() == expected
    assert sum(counts.values()) == 1 + sum(len(v.t) * (2 + 3 * v.robots) for v in data.variants)


@pytest.fixture(scope="module")
def bag_by_write(run, tmp_path_factory) -> Callable[[bool], Path]:
    """``bag_by_write(damaged)``: the bag of the run (or of `hostile` of it) through
    `bag_one_by_one`, written once for the block sizes that are compared with it."""

    @functools.cache
    def written(damaged: bool) -> Path:
        bag = tmp_path_factory.mktemp("one-by-one") / "x.rosbag2"
        bag_one_by_one(hostile(run) if damaged else run, bag)
        return bag

    return written


@pytest.mark.parametrize("block", [rosbag.BLOCK_TICKS, 7])
@pytest.mark.parametrize("damaged", [False, True])
def test_bag_is_the_bag_write_writes(run, bag_by_write, tmp_path, monkeypatch, block, damaged):
    data = hostile(run) if damaged else run
    monkeypatch.setattr(rosbag, "BLOCK_TICKS", block)
    (tmp_path / "a").mkdir()
    counts = rosbag.write_rosbag2(data, tmp_path / "a" / "x.rosbag2")
    expected = bag_by_write(damaged)
    for name in ("x.rosbag2.db3", "metadata.yaml"):
        ours = (tmp_path / "a" / "x.rosbag2" / name).read_bytes()
        assert ours == (expected / name).read_bytes(), name
    assert sum(counts.values()) == 1 + sum(len(v.t) * 6 * v.robots for v in data.variants)


def test_a_stamp_beyond_int32_seconds_is_refused(run, tmp_path):
    late = dataclasses.replace(run, epoch0=2.0**31)  # 2038-01-19T03:14:08Z
    with pytest.raises(InputError, match="int32 seconds"):
        rosbag.write_rosbag2(late, tmp_path / "x.rosbag2")


@pytest.mark.parametrize("n", [0, 1, 127, 128, 300, 16383, 16384, 2**35 + 5, 2**63 - 1])
def test_varints_are_protobufs(n):
    col = wire.varint(1, np.array([n]))
    got, _ = wire.flatten(col)
    assert got == (b"\x08" + wire.varint_bytes(n) if n else b"")
    # base-128, least significant group first, high bit on all but the last byte
    digits = wire.varint_bytes(n)
    assert sum((b & 0x7F) << (7 * k) for k, b in enumerate(digits)) == n
    assert all(b & 0x80 for b in digits[:-1]) and not digits[-1] & 0x80


def test_a_tick_before_1970_is_refused(run):
    early = dataclasses.replace(run, epoch0=None)  # t = 0 at the Unix epoch
    a = early.variants[0]
    before = dataclasses.replace(a, t=a.t - 0.5)
    with pytest.raises(InputError, match="before 1970"):
        mcap_file.write_mcap(dataclasses.replace(early, variants=(before,)), io.BytesIO())
