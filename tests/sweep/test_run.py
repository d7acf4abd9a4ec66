"""formctl.sweep.run: running, the folder contract, interrupts and resume, executors, ledger."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from formctl.errors import InputError
from formctl.results.store import INCOMPLETE, ResultFolder
from formctl.sweep.exec import WorkerThreads, open_executor
from formctl.sweep.resume import resume_spec
from formctl.sweep.run import LEDGER, read_ledger, run_sweep
from formctl.sweep.spec import plan

# ---------------------------------------------------------------------------------- running


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


def test_mu_sweep_records_divergence_and_writes_the_contract(base, tmp_path, spec_of):
    spec = spec_of(base, "mu=0.0003,0.02,0.05,1.0")
    outcome = run_sweep(spec, tmp_path, plots=False)
    folder = outcome.folder
    assert outcome.status == "complete"
    assert folder.parent == tmp_path / "sweeps" / "column3-mu"
    assert {"sweep.yaml", "points.csv", "ledger.jsonl", "summary.json"} <= _files(folder)
    assert INCOMPLETE not in _files(folder)

    doc = yaml.safe_load((folder / "sweep.yaml").read_text())
    assert {"base", "grid", "seeds", "baseline", "fingerprint"} <= set(doc)
    assert doc["grid"] == {"controller.mu": [0.0003, 0.02, 0.05, 1.0]}
    assert doc["base"]["time"]["duration"] == 6.0 and doc["fingerprint"] == spec.fingerprint

    df = pd.read_csv(folder / "points.csv")
    assert list(df.columns[:4]) == ["point", "seed", "variant", "controller.mu"]
    for col in (
        "path_deviation_max_m",
        "formation_error_max_pct",
        "pass",
        "diverged",
        "diverged_at_s",
        "settle_time_s",
    ):
        assert col in df.columns
    assert len(df) == 4 * 2
    assert list(df["variant"][:2]) == ["adaptive", "baseline"]
    ad = {r["controller.mu"]: r for r in df[df["variant"] == "adaptive"].to_dict("records")}
    # μ far below dt's bound diverges: recorded, with its time, metrics left empty, no crash.
    assert ad[0.0003]["diverged"] and ad[0.0003]["diverged_at_s"] > 0
    assert np.isnan(ad[0.0003]["path_deviation_max_m"])
    assert not ad[0.0003]["pass"]
    # The paper's μ is stable and better than a sluggish contour.
    assert not any(ad[mu]["diverged"] for mu in (0.02, 0.05, 1.0))
    assert ad[0.05]["path_deviation_max_m"] < ad[1.0]["path_deviation_max_m"]
    base_rows = df[df["variant"] == "baseline"]
    assert (base_rows["path_deviation_max_m"] > ad[0.05]["path_deviation_max_m"]).all()

    s = json.loads((folder / "summary.json").read_text())
    for key in (
        "formctl",
        "sweep_dir",
        "scenario",
        "created",
        "status",
        "params",
        "grid",
        "points",
        "seeds",
        "diverged",
        "metric",
        "stable_interval",
        "predicted_bound",
        "best",
        "plots",
    ):
        assert key in s
    assert s["status"] == "complete" and s["points"] == 4 and s["seeds"] == 1
    assert s["diverged"] == 1
    assert s["stable_interval"] == {"low": 0.02, "high": 1.0}
    assert 0.0003 < s["predicted_bound"]["controller.mu"] < 0.02
    assert s["best"]["controller.mu"] in (0.02, 0.05)
    assert s["best"]["path_deviation_max_m"] == pytest.approx(
        ad[s["best"]["controller.mu"]]["path_deviation_max_m"], rel=1e-6
    )

    ledger = [json.loads(line) for line in (folder / LEDGER).read_text().splitlines()]
    # The baseline ignores μ: simulated once (4 adaptive + 1 baseline runs), shared by all 4.
    assert sum(len(e["rows"]) for e in ledger) == 5 and len(df) == 8
    assert all({"batch", "points", "seeds", "units", "rows"} <= set(e) for e in ledger)


class _StopAfter:
    """A progress callback that interrupts the sweep once ``n`` units have finished."""

    def __init__(self, n: int):
        self.n = n

    def __call__(self, done: float, total: int) -> None:
        if done >= self.n and done == int(done) and done < total:
            raise KeyboardInterrupt


def test_interrupted_sweep_resumes_to_identical_results(base, tmp_path, spec_of):
    tokens = ["mu=0.005,0.01,0.05,0.2", "scale=0.5,1"]
    spec = spec_of(base, *tokens, batch_size=4)
    reference = run_sweep(spec, tmp_path / "ref", plots=False)

    cut = run_sweep(
        spec_of(base, *tokens, batch_size=4), tmp_path / "cut", plots=False, progress=_StopAfter(2)
    )
    assert cut.status == "interrupted"
    assert INCOMPLETE in _files(cut.folder)
    partial = json.loads((cut.folder / "summary.json").read_text())
    assert partial["status"] == "interrupted" and partial["runs_done"] == 2
    assert len(pd.read_csv(cut.folder / "points.csv")) == 4  # the finished batch, kept

    # A kill while appending leaves a torn line: it is cut, not mistaken for a batch.
    with open(cut.folder / LEDGER, "a") as f:
        f.write('{"batch": 3, "rows": [{"po')
    spec2, folder, doc = resume_spec(cut.folder)
    assert spec2.fingerprint == spec.fingerprint and spec2.batch_size == 4
    assert set(read_ledger(folder)) == {0}
    done = run_sweep(spec2, resume=(folder, doc), plots=False)
    assert done.status == "complete" and INCOMPLETE not in _files(done.folder)
    assert (done.folder / "points.csv").read_bytes() == (
        reference.folder / "points.csv"
    ).read_bytes()
    assert len((done.folder / LEDGER).read_text().splitlines()) == len(plan(spec))


class _FlagAfter:
    """A stop flag (as the CLI's held stop signals give it) set once ``n`` units are done."""

    def __init__(self, n: int):
        self.n = n
        self.asked = False

    def progress(self, done: float, total: int) -> None:
        self.asked = self.asked or done >= self.n

    def __call__(self) -> bool:
        return self.asked


@pytest.mark.parametrize("workers", [None, 2], ids=["in-process", "threads"])
def test_a_stop_flag_ends_the_sweep_as_interrupted_and_it_resumes(base, tmp_path, spec_of, workers):
    """The engine reads the flag between blocks of ticks and between batches and ends there:
    interrupted, the finished batches kept, and a resume gives the uninterrupted bytes."""
    tokens = ["mu=0.005,0.01,0.05,0.2", "scale=0.5,1"]
    reference = run_sweep(spec_of(base, *tokens, batch_size=2), tmp_path / "ref", plots=False)
    flag = _FlagAfter(2)
    with open_executor(workers=workers) as pool:
        spec = spec_of(base, *tokens, batch_size=2)
        cut = run_sweep(spec, tmp_path / "cut", pool, flag.progress, plots=False, stop=flag)
    assert cut.status == "interrupted" and INCOMPLETE in _files(cut.folder)
    s = json.loads((cut.folder / "summary.json").read_text())
    assert s["status"] == "interrupted" and 2 <= s["runs_done"] < 8
    spec2, folder, doc = resume_spec(cut.folder)
    done = run_sweep(spec2, resume=(folder, doc), plots=False)
    assert done.status == "complete"
    assert (done.folder / "points.csv").read_bytes() == (
        reference.folder / "points.csv"
    ).read_bytes()


def test_a_resumed_sweep_keeps_its_name_tags_and_note(base, tmp_path, spec_of):
    spec = spec_of(base, "mu=0.005,0.01,0.05,0.2", batch_size=2)
    spec.named = {"name": "μ scan", "tags": ["paper"], "note": "four points"}
    flag = _FlagAfter(2)
    cut = run_sweep(spec, tmp_path, None, flag.progress, plots=False, stop=flag)
    assert cut.status == "interrupted" and cut.folder.name.endswith("-scan")
    spec2, folder, doc = resume_spec(cut.folder)
    done = run_sweep(spec2, resume=(folder, doc), plots=False)
    summary = json.loads((done.folder / "summary.json").read_text())
    assert done.status == "complete" and done.folder == cut.folder
    assert {k: summary[k] for k in ("name", "tags", "note")} == spec.named


def test_resume_refuses_a_changed_grid_or_scenario(base, tmp_path, spec_of, source):
    column3, short = source
    cut = run_sweep(
        spec_of(base, "mu=0.01,0.05", batch_size=2), tmp_path, plots=False, progress=_StopAfter(1)
    )
    assert cut.status == "interrupted"
    with pytest.raises(InputError, match="differs"):
        resume_spec(cut.folder, tokens=["mu=0.01,0.1"])
    with pytest.raises(InputError, match="differs"):
        resume_spec(cut.folder, scenario=column3, sets=[*short, "controller.A=[1,1,2]"])
    with pytest.raises(InputError, match="differs"):
        resume_spec(cut.folder, seeds=2)
    spec, _, _ = resume_spec(cut.folder, tokens=["mu"])  # bare name: the folder's values
    assert spec.grid == {"controller.mu": [0.01, 0.05]}
    with pytest.raises(InputError, match="not a sweep folder"):
        resume_spec(tmp_path)


@pytest.mark.parametrize("processes", [False, True], ids=["threads", "processes"])
def test_worker_pools_give_the_same_points(base, tmp_path, spec_of, processes):
    tokens = ["mu=0.0005,0.01,0.05", "dt=0.01,0.02"]
    local = run_sweep(spec_of(base, *tokens, batch_size=4), tmp_path / "a", plots=False)
    with open_executor(workers=2, processes=processes) as pool:
        assert isinstance(pool, WorkerThreads) != processes
        pooled = run_sweep(spec_of(base, *tokens, batch_size=4), tmp_path / "b", pool, plots=False)
    assert pooled.status == "complete"
    assert (local.folder / "points.csv").read_bytes() == (pooled.folder / "points.csv").read_bytes()


def test_dask_local_cluster_gives_the_same_points(base, tmp_path, spec_of):
    distributed = pytest.importorskip("distributed")
    tokens = ["mu=0.0005,0.01,0.05"]
    local = run_sweep(spec_of(base, *tokens, batch_size=2), tmp_path / "a", plots=False)
    with (
        distributed.LocalCluster(
            processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None
        ) as cluster,
        open_executor(scheduler=cluster.scheduler_address) as executor,
    ):
        remote = run_sweep(
            spec_of(base, *tokens, batch_size=2), tmp_path / "b", executor, plots=False
        )
    assert remote.status == "complete"
    assert (local.folder / "points.csv").read_bytes() == (remote.folder / "points.csv").read_bytes()


def test_executor_options_are_checked(monkeypatch):
    with pytest.raises(InputError, match="exclude each other"), open_executor(2, "tcp://x:1"):
        pass
    with pytest.raises(InputError, match="at least one worker"), open_executor(0):
        pass
    monkeypatch.setitem(__import__("sys").modules, "distributed", None)
    with pytest.raises(InputError, match=r"formctl\[dask\]"), open_executor(None, "tcp://x:1"):
        pass


def test_read_lines_cuts_only_a_torn_tail(tmp_path):
    folder = ResultFolder(tmp_path)
    folder.append_line("l.jsonl", {"a": 1})
    folder.append_line("l.jsonl", {"a": 2})
    with open(tmp_path / "l.jsonl", "a") as f:
        f.write('{"a": 3')
    assert folder.read_lines("l.jsonl") == [{"a": 1}, {"a": 2}]
    folder.append_line("l.jsonl", {"a": 4})
    assert folder.read_lines("l.jsonl") == [{"a": 1}, {"a": 2}, {"a": 4}]
    assert folder.read_lines("missing.jsonl") == []
