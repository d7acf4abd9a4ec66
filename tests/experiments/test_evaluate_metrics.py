"""One metric definition on every path: a run and its exports evaluated as recordings judge the
same poses the same way.

The metrics are functions of the true poses and the scenario (`formctl.loop.metrics`): every
follower's prescribed position is placed from the leader's *true* pose, never from the noisy,
delayed pose its controller saw. A recording holds the true poses and nothing of what the
controller measured, so `formctl evaluate` of a run's own export must give the run's metrics
back, through both of formctl's exports (rosbag2 in cdr, MCAP in protobuf), whose topics name
each robot of each variant without a ``--map``. The exports read the
run's ``timeseries.csv``, whose poses carry 9 significant digits: a rounding of ≤ 5e-9 m on
positions of a few metres against errors of a millimetre, about 1e-6 relative (the worst
measured here: 9.4e-7, on polyline3); the bound held is 1e-5.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from formctl.experiments.evaluate import evaluate_recording
from formctl.experiments.run import run_experiment
from formctl.results.export.write import export_run
from formctl.results.schema import METRICS
from formctl.scenario import load_scenario

BUNDLED = Path(__file__).resolve().parents[2] / "formctl" / "scenarios"
#: What a recording cannot know: Θ and m are not in it, nor the reference the controller chased.
UNKNOWABLE = ("theta_residual", "controller_tracking_error")
RTOL = 1e-5

CASES = {
    # 12 s of the 60 s runs, 6 s of them in the steady regime (600 ticks: every steady
    # metric defined), keep the exports a few seconds each: the recording must give back the
    # run's metrics whatever their values, so a shorter settle decides it as well.
    "column3": ["time.duration=12", "time.settle=6"],
    "polyline3": ["time.duration=12", "time.settle=6"],
    "epuck3-real": [],  # as shipped: delayed 30 frames/s camera, link delay, motor lag
}


def _close(got: object, want: object) -> bool:
    if isinstance(want, float) and isinstance(got, float):
        return abs(got - want) <= RTOL * abs(want) or got == want
    return got == want


@pytest.mark.parametrize("name", list(CASES))
def test_a_run_exported_and_evaluated_gives_every_metric_back(name, tmp_path):
    s = load_scenario(BUNDLED / f"{name}.yaml", CASES[name])
    assert s.sensing.noise_xy > 0 and s.sensing.noise_psi > 0  # the references are noisy
    run = run_experiment(s, root=tmp_path / "runs", plots=False)
    for fmt in ("rosbag2", "mcap"):
        recording = export_run(run.folder, fmt, tmp_path / f"run.{fmt}").path
        for variant in ("adaptive", "baseline"):
            # no --map: the export's topics name the robots; the first variant unless named
            named = None if variant == "adaptive" else variant
            ev = evaluate_recording(
                recording, s, None, tmp_path / "evaluated", variant=named, plots=False
            )
            mapping = {f"/{variant}/robot{i}/pose": i for i in range(s.formation.robots)}
            assert ev.summary["recording"]["mapping"] == mapping, fmt
            assert ev.summary["recording"]["variant"] == variant, fmt
            want = run.summary["variants"][variant]
            got = ev.summary["variants"]["recording"]
            assert ev.summary["ticks"] == run.summary["ticks"]
            for m in METRICS:
                if m.key.startswith(UNKNOWABLE):
                    assert got[m.key] is None, (fmt, variant, m.key)
                else:
                    assert want[m.key] is not None or m.key == "settle_time_s", m.key
                    assert _close(got[m.key], want[m.key]), (fmt, variant, m.key, got[m.key],
                                                             want[m.key])  # fmt: skip
            for key in ("steady_ticks", "formation_pass", "path_pass", "pass"):
                assert got[key] == want[key], (fmt, variant, key)


def _protobuf_mcap(path: Path, schema: bytes, message: bytes) -> Path:
    """An MCAP file of one foxglove.PoseInFrame protobuf channel: the given descriptor set and
    one message."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.PoseInFrame", "protobuf", schema)
        cid = w.register_channel("/robot0/pose", "protobuf", sid)
        w.add_message(cid, log_time=0, data=message, publish_time=0)
        w.finish()
    return path


def test_a_foreign_protobuf_mcap_is_one_line(tmp_path):
    """A protobuf schema that is no descriptor set, or a message that is not of its schema, is
    refused with the file and topic named (InputError, exit 2), not a traceback."""
    from foxglove import messages as fm

    from formctl.errors import InputError
    from formctl.experiments.recording import read_recording

    pose = fm.PoseInFrame(frame_id="world", pose=fm.Pose(position=fm.Vector3(x=1, y=2, z=0)))
    schema = fm.PoseInFrame.get_schema().data
    good = _protobuf_mcap(tmp_path / "good.mcap", schema, pose.encode())
    tracks = read_recording(good, {"/robot0/pose": 0}, 1).tracks
    assert float(tracks[0][1][0]) == 1.0 and float(tracks[0][2][0]) == 2.0
    for name, bad_schema, bad_message in (
        ("schema", b"\x0a\xff\xff\xff\xff\x0f", pose.encode()),
        ("message", schema, b"\x0a\xff\xff\xff\xff\x0f"),
    ):
        path = _protobuf_mcap(tmp_path / f"bad-{name}.mcap", bad_schema, bad_message)
        with pytest.raises(InputError, match=r"bad-.*\.mcap: /robot0/pose: "):
            read_recording(path, {"/robot0/pose": 0}, 1)
