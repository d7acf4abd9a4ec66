"""`formctl evaluate` on recordings that miss poses: a robot occluded through the whole steady
regime and a 2 s gap give UNVERIFIED with the reason, never PASS; long gaps stay NaN and out of
the metrics; short gaps are bridged; bad times, ids and options are one line, exit 2.

One noise-free sim run (10 s at dt = 10 ms, settle 4 s: 600 steady ticks) is the recording: its
true poses written as JSON lines, as a motion-capture export writes them, with NaN where a marker
is occluded.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.report.read.runs import read_run

DT, SETTLE, DURATION = 0.01, 4.0, 10.0
STEADY = round((DURATION - SETTLE) / DT)  # 600 ticks
SETS = [
    "--set", f"time.duration={DURATION:g}", "--set", f"time.settle={SETTLE:g}",
    "--set", f"time.dt={DT:g}", "--set", "sensing.noise_xy=0", "--set", "sensing.noise_psi=0",
]  # fmt: skip


def cli(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("results")
    code, stdout, stderr = cli(
        "run", "--out", str(root), *SETS, "--no-baseline", "--no-plots", "--json"
    )
    assert code == 0, stderr
    return Path(json.loads(stdout)["run_dir"])


@pytest.fixture(scope="module")
def poses(run_dir: Path) -> pd.DataFrame:
    ts = pd.read_csv(run_dir / "timeseries.csv")
    return ts[ts["variant"] == "adaptive"][["t", "robot", "x", "y", "psi"]].reset_index(drop=True)


def jsonl(path: Path, df: pd.DataFrame) -> Path:
    """df as JSON lines; NaN written as JSON null (an occluded marker)."""
    rows = df.astype(object).where(df.notna(), None).to_dict("records")
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def evaluate(rec: Path, run_dir: Path, out: Path, *extra: str) -> tuple[int, dict, str, str]:
    code, stdout, stderr = cli(
        "evaluate", str(rec), "--scenario", str(run_dir / "scenario.yaml"), "--out", str(out),
        "--no-plots", *extra,
    )  # fmt: skip
    folders = sorted(out.glob("*/*/summary.json"))
    summary = json.loads(folders[-1].read_text()) if code in (0, 1) and folders else {}
    return code, summary, stdout, stderr


def occlude(df: pd.DataFrame, robot: int, t0: float, t1: float) -> pd.DataFrame:
    out = df.copy()
    hide = (out["robot"] == robot) & (out["t"] >= t0 - 1e-9) & (out["t"] < t1 - 1e-9)
    out.loc[hide, ["x", "y", "psi"]] = np.nan
    return out


def test_complete_recording_passes_with_full_coverage_and_says_where_it_came_from(
    run_dir, poses, tmp_path
):
    rec = jsonl(tmp_path / "full.jsonl", poses)
    code, s, stdout, _ = evaluate(rec, run_dir, tmp_path / "out", "--check")
    run = json.loads((run_dir / "summary.json").read_text())["variants"]["adaptive"]
    assert run["pass"] is True  # the noise-free sim run meets the paper's criteria
    assert code == 0 and "PASS" in stdout and "UNVERIFIED" not in stdout
    assert "judged: the recording's robots 0, 1, 2\n" in stdout
    assert s["poses"] == "recording" and "unverified" not in s
    assert s["recording"] == {
        "file": str(rec),
        "format": "jsonl",
        "mapping": {"0": 0, "1": 1, "2": 2},
        "t0": 0.0,
    }
    assert s["coverage"]["steady_ticks"] == STEADY
    assert all(
        r["coverage"] == 1.0 and r["long_gaps"] == 0 for r in s["coverage"]["robots"].values()
    )
    assert s["variants"]["recording"]["steady_ticks"] == STEADY


def test_a_robot_occluded_through_the_steady_regime_is_unverified_not_pass(
    run_dir, poses, tmp_path
):
    rec = jsonl(tmp_path / "blind.jsonl", occlude(poses, 2, SETTLE, DURATION))
    code, s, stdout, stderr = evaluate(rec, run_dir, tmp_path / "out")
    v = s["variants"]["recording"]
    assert code == 0 and v["pass"] is None
    assert "robot 2 has a pose on 0.0 % of the steady ticks" in s["unverified"]
    assert "longest gap 6.00 s from 4.00 s" in s["unverified"]
    cover = s["coverage"]["robots"]
    assert [cover[i]["coverage"] for i in "012"] == [1.0, 1.0, 0.0]
    # no tick has all three robots: nothing to measure a formation on, nothing invented
    assert v["steady_ticks"] == 0 and v["formation_error_max_pct"] is None
    verdict_row = [line for line in stdout.splitlines() if "verdict" in line]
    assert "UNVERIFIED" in verdict_row[0] and "PASS" not in stdout
    assert "UNVERIFIED: robot 2" in stdout and "robot 2: 1 gap(s)" in stderr
    assert evaluate(rec, run_dir, tmp_path / "out", "--check")[0] == 1
    entry = read_run(Path(s["run_dir"]))  # the report's badge
    assert entry.overall == "UNVERIFIED" and "robot 2" in (entry.unverified or "")


def test_a_two_second_gap_stays_missing_and_is_unverified(run_dir, poses, tmp_path):
    rec = jsonl(tmp_path / "gap.jsonl", occlude(poses, 1, 5.0, 7.0))
    code, s, _, _ = evaluate(rec, run_dir, tmp_path / "out")
    gap_ticks = round(2.0 / DT)
    r1 = s["coverage"]["robots"]["1"]
    assert r1["coverage"] == pytest.approx((STEADY - gap_ticks) / STEADY)  # 2/3 < 0.95
    assert r1["gaps_s"] == [[pytest.approx(5.0), pytest.approx(7.0)]]
    assert s["variants"]["recording"]["pass"] is None and "robot 1" in s["unverified"]
    assert s["variants"]["recording"]["steady_ticks"] == STEADY - gap_ticks
    ts = pd.read_csv(Path(s["run_dir"]) / "timeseries.csv")
    inside = ts[(ts["robot"] == 1) & (ts["t"] >= 5.0 - 1e-9) & (ts["t"] < 7.0 - 1e-9)]
    assert len(inside) == gap_ticks and inside[["x", "y", "formation_error"]].isna().all().all()
    # the threshold is the scenario's: at 60 % the same recording is judged
    code, s2, _, _ = evaluate(rec, run_dir, tmp_path / "out2", "--set", "evaluate.coverage=0.6")
    assert code == 0 and "unverified" not in s2 and s2["variants"]["recording"]["pass"] is True


def test_a_gap_of_a_few_ticks_is_bridged_and_counted(run_dir, poses, tmp_path):
    rec = jsonl(tmp_path / "blink.jsonl", occlude(poses, 1, 6.0, 6.0 + 3 * DT))  # 3 ticks
    _, s, _, _ = evaluate(rec, run_dir, tmp_path / "out")
    assert s["coverage"]["robots"]["1"] == {
        **s["coverage"]["robots"]["1"],
        "coverage": 1.0,
        "long_gaps": 0,
    }
    full = json.loads((run_dir / "summary.json").read_text())["variants"]["adaptive"]
    got = s["variants"]["recording"]
    assert got["steady_ticks"] == STEADY and got["pass"] is True
    # 30 ms of straight-line interpolation at ≤ 0.1 m/s moves the error by far less than 1 %
    assert got["formation_error_max_pct"] == pytest.approx(
        full["formation_error_max_pct"], rel=0.01
    )


@pytest.mark.parametrize(
    "case",
    ["nan time", "inf time", "null robot", "missing robot", "string x", "--t0 nan", "--t0 inf",
     "--map 0=²", "csv nan time", "csv blank robot", "csv extra field", "csv extra first field",
     "--t0 -1e6 --set time.dt=1e-5 --set time.duration=21600"],
)  # fmt: skip
def test_broken_times_ids_and_options_are_one_line(run_dir, poses, tmp_path, case):
    df = poses.copy()
    extra: list[str] = []
    rec = tmp_path / "rec.jsonl"
    text = None
    if case in ("nan time", "inf time"):
        df.loc[5, "t"] = np.nan if case == "nan time" else np.inf
        text = "".join(json.dumps(r) + "\n" for r in df.to_dict("records"))  # NaN, Infinity
    elif case in ("null robot", "missing robot", "string x"):
        rows = df.to_dict("records")
        if case == "null robot":
            rows[7]["robot"] = None
        elif case == "missing robot":
            del rows[7]["robot"]
        else:
            rows[7]["x"] = "occluded"
        text = "".join(json.dumps(r) + "\n" for r in rows)
    elif case.startswith("csv extra"):
        rec = tmp_path / "rec.csv"
        lines = df.to_csv(index=False).splitlines(keepends=True)
        k = 1 if case == "csv extra first field" else 10  # a field the header does not name
        lines[k] = lines[k].rstrip("\n") + ",99\n"
        rec.write_text("".join(lines))
    elif case.startswith("csv"):
        rec = tmp_path / "rec.csv"
        df = df.astype(object)
        df.loc[9, "t" if case == "csv nan time" else "robot"] = (
            "nan" if case == "csv nan time" else ""
        )
        df.to_csv(rec, index=False)
    else:
        extra = case.split(" ")
    if text is not None:
        rec.write_text(text)
    elif not rec.exists():
        jsonl(rec, df)
    code, _, stdout, stderr = evaluate(rec, run_dir, tmp_path / "out", *extra)
    assert code == 2 and len(stderr.strip().splitlines()) == 1, (stdout, stderr)
    assert "Traceback" not in stderr and not list((tmp_path / "out").glob("*/*"))


@pytest.mark.parametrize(
    "hz, max_gap, covered",
    [(100, 3, 1.0), (25, 3, 1.0), (10, 3, 0.1), (10, 9, 1.0)],
)
def test_a_slower_recording_is_bridged_up_to_max_gap_ticks(hz, max_gap, covered):
    # poses 1/hz apart leave about 100/hz - 1 ticks of 10 ms with no pose within 5 ms: bridged
    # while that is at most max_gap, else all but the ticks at a pose are missing
    from formctl.experiments.evaluate import on_clock

    t = np.arange(0, 10, 1 / hz)
    x = 0.1 * t  # 0.1 m/s: linear interpolation is exact
    clock = on_clock({0: (t, x, 0 * t, 0 * t)}, DT, 1000, max_gap)
    known = clock.known[:, 0]
    assert known.mean() == pytest.approx(covered, abs=0.01)
    k = np.flatnonzero(known)
    assert clock.poses[k, 0, 0] == pytest.approx(0.1 * DT * k, abs=1e-12)
    assert np.isnan(clock.poses[~known, 0, 0]).all()


def test_a_table_of_variants_is_judged_on_the_one_named_and_says_which(run_dir, poses, tmp_path):
    both = pd.concat([poses.assign(variant="adaptive"), poses.assign(variant="slow")])
    both.loc[both["variant"] == "slow", "x"] += 0.5  # half a metre off the path
    rec = tmp_path / "two.csv"
    both.to_csv(rec, index=False)
    code, first, stdout, _ = evaluate(rec, run_dir, tmp_path / "a", "--check")
    assert code == 0 and first["recording"]["variant"] == "adaptive"
    assert "judged: the recording's robots 0, 1, 2 (variant adaptive)" in stdout
    code, slow, _, _ = evaluate(rec, run_dir, tmp_path / "b", "--variant", "slow")
    assert code == 0 and slow["recording"]["variant"] == "slow"
    assert slow["variants"]["recording"]["path_deviation_max_m"] > 10 * 0.01  # the criterion
    code, _, _, stderr = evaluate(rec, run_dir, tmp_path / "c", "--variant", "fast")
    assert code == 2 and stderr.strip().endswith("no variant 'fast' (has adaptive, slow)")


def test_source_names_that_do_not_print_are_named_quoted_on_one_line(poses, tmp_path):
    from formctl.errors import InputError
    from formctl.experiments.recording import read_recording

    names = "epuck" + poses["robot"].astype(str) + "\n"
    rec = jsonl(tmp_path / "broken.jsonl", poses.assign(robot=names))
    with pytest.raises(InputError) as raised:
        read_recording(rec, None, 3)
    assert "\n" not in str(raised.value) and "'epuck0\\n', 'epuck1\\n'" in str(raised.value)


def test_sources_no_name_maps_are_asked_for_in_one_line(run_dir, poses, tmp_path):
    rec = jsonl(tmp_path / "named.jsonl", poses.assign(robot="epuck" + poses["robot"].astype(str)))
    code, _, _, stderr = evaluate(rec, run_dir, tmp_path / "out")
    assert code == 2 and len(stderr.strip().splitlines()) == 1
    assert "no source named for each of robots 0…2" in stderr and "--map SOURCE=INDEX" in stderr
    assert "epuck0, epuck1, epuck2" in stderr
    maps = [a for i in range(3) for a in ("--map", f"epuck{i}={i}")]
    code, s, stdout, _ = evaluate(rec, run_dir, tmp_path / "out", *maps)
    assert code == 0 and s["recording"]["mapping"] == {f"epuck{i}": i for i in range(3)}
    assert "judged: robot 0 from epuck0, robot 1 from epuck1, robot 2 from epuck2" in stdout
