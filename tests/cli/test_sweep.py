"""`formctl sweep` as a user runs it: output, files, bad input, kills and resumes."""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from formctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["--set", "time.duration=6", "--set", "time.settle=3"]

runner = CliRunner()


def sweep(out: Path, *args: str):
    return runner.invoke(
        app, ["sweep", *args, "--scenario", str(COLUMN3), *SHORT, "--out", str(out)]
    )


def only_folder(out: Path) -> Path:
    (folder,) = [p for p in (out / "sweeps").glob("*/*") if p.is_dir()]
    return folder


def test_mu_sweep_prints_interval_bound_and_best(tmp_path):
    r = sweep(tmp_path, "mu", "--values", "0.0003,0.01,0.05,1")
    assert r.exit_code == 0, r.output
    text = r.stdout
    for phrase in (
        "stable (no divergence, no cycle)",
        "predicted bound",
        "criteria met",
        "best",
        "diverged",
        "1 of 4 points",
        "results:",
    ):
        assert phrase in text
    assert "0.01 ≤ controller.mu ≤ 1" in text
    folder = only_folder(tmp_path)
    assert folder.parent.name == "column3-mu"
    assert (folder / "sweep.png").stat().st_size > 0
    assert not (folder / "INCOMPLETE").exists()


def test_json_summary_has_the_issue_keys(tmp_path):
    r = sweep(tmp_path, "mu=0.0003,0.01,0.05,1", "--json", "--no-plots")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["sweep_dir"] == str(only_folder(tmp_path))
    assert s["points"] == 4 and s["diverged"] == 1 and s["params"] == ["controller.mu"]
    assert set(s["stable_interval"]) == {"low", "high"}
    assert {"controller.mu", "path_deviation_max_m", "formation_error_max_pct"} <= set(s["best"])
    assert s["plots"] == []
    assert s == json.loads((only_folder(tmp_path) / "summary.json").read_text())


def test_two_parameters_give_a_heat_map(tmp_path):
    r = sweep(tmp_path, "controller.mu=logspace(-3,0,4)", "time.dt=0.01,0.02", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    folder = only_folder(tmp_path)
    assert folder.parent.name == "column3-mu-dt"
    assert s["plots"] == ["sweep.png"] and (folder / "sweep.png").exists()
    assert s["stable_interval"] is None and s["points"] == 8
    df = pd.read_csv(folder / "points.csv")
    assert list(df.columns[:5]) == ["point", "seed", "variant", "controller.mu", "time.dt"]


def test_seeds_give_a_band_and_one_row_per_seed(tmp_path):
    r = sweep(tmp_path, "scale=0.5,1", "--seeds", "3", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    folder = only_folder(tmp_path)
    assert s["seeds"] == 3 and "seeds.png" in s["plots"] and (folder / "seeds.png").exists()
    df = pd.read_csv(folder / "points.csv")
    assert len(df) == 2 * 3 * 2
    assert sorted(set(df["seed"])) == [1, 2, 3]  # column3's seed 1, then 2, 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["controller.mux=0.1"], "did you mean 'controller.mu'?"),
        (["mue"], "did you mean 'mu'?"),
        (["mu=abc"], "valid number"),
        (["mu=0.1,"], "empty item"),
        (["mu=0:1:0"], "whole number"),
        (["mu=logspace(-3,0)"], "logspace needs"),
        ([], "no parameter to sweep"),
        (["mu=logspace(-3,0,2000000)"], "pass --yes"),
        (["mu", "--metric", "path_dev"], "unknown metric"),
        (["mu", "--seeds", "0"], "at least one seed"),
        (["mu", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "exclude each other"),
        (["mu", "--resume", "nowhere"], "no such folder"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, args, message):
    out = tmp_path / "results"
    r = sweep(out, *args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], lines
    assert not out.exists()


def test_scheduler_without_dask_is_a_clear_message(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    r = sweep(tmp_path / "results", "mu=0.05", "--scheduler", "tcp://127.0.0.1:9")
    assert r.exit_code == 2
    assert "pip install 'formctl[dask]'" in r.stderr
    assert not (tmp_path / "results").exists()


def test_scheduler_path_through_the_cli(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        r = sweep(
            tmp_path,
            "mu=0.0005,0.05",
            "--no-plots",
            "--batch-size",
            "2",
            "--scheduler",
            cluster.scheduler_address,
            "--json",
        )
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["status"] == "complete"


# Run the real CLI in child processes, each batch held back a little so that a signal can land
# mid-sweep: the test patches nothing in formctl itself, only slows the children's batches. The
# children come from one launcher, a process that loads formctl's CLI, its sweep command and the
# simulation kernels once, then forks a child for each request on stdin (JSON: the seconds each
# batch is held back, the files for the child's stdout and stderr, formctl's arguments); the
# child runs `formctl.cli.main` as the console script does. The launcher answers with the
# child's PID at once and with its exit code (negative: the signal that ended it) when it ends.
LAUNCHER = """
import json, os, sys, time
if "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # as formctl.cli.main sets it, before numpy
import formctl.sweep.exec as sweep_exec
_run = sweep_exec.run_task
hold = 0.0
def slow(task, progress=None):
    rows = _run(task, progress)
    time.sleep(hold)
    return rows
sweep_exec.run_task = slow
import formctl.cli, formctl.cli.sweep
from formctl.loop.runner import warm_up
warm_up()
for line in sys.stdin:
    hold, out, err, *args = json.loads(line)
    pid = os.fork()
    if pid == 0:
        os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
        os.dup2(os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 1)
        os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 2)
        sys.argv = ["formctl", *args]
        formctl.cli.main()
        sys.exit(0)
    print(pid, flush=True)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""
GRID = ["mu=0.0005,0.002,0.005,0.01,0.02,0.05", "scale=0.5,1", "--batch-size", "2", "--no-plots"]
#: 12 units, 14 runs (12 adaptive + one baseline per scale, shared across μ): 7 batches of 2 runs
BATCHES = 7


class Child:
    """A formctl child of the `Launcher`, used as a `subprocess.Popen`."""

    def __init__(self, launcher: Launcher, pid: int, out: Path, err: Path):
        self.launcher, self.pid, self.out, self.err = launcher, pid, out, err
        self.returncode: int | None = None

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            with contextlib.suppress(ProcessLookupError):  # ended, its end not yet read
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def poll(self) -> int | None:
        if self.returncode is None:
            line = self.launcher.line(timeout=0)
            self.returncode = None if line is None else int(line)
        return self.returncode

    def communicate(self, timeout: float = 120) -> tuple[str, str]:
        """Its stdout and stderr once it has ended; one still running after ``timeout`` [s] is
        killed, and that is a failure."""
        if self.returncode is None:
            line = self.launcher.line(timeout)
            if line is None:
                self.kill()
                self.communicate()
                pytest.fail(f"the child {self.pid} did not end within {timeout} s")
            self.returncode = int(line)
        return self.out.read_text(), self.err.read_text()


class Launcher:
    """`LAUNCHER` in a process of its own; one child at a time."""

    def __init__(self, tmp: Path):
        self.tmp, self.made = tmp, 0
        self.child: Child | None = None
        self.proc = subprocess.Popen(
            [sys.executable, "-c", LAUNCHER],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            bufsize=0,
        )
        self.buffer = b""

    def line(self, timeout: float) -> str | None:
        """The launcher's next line, or None if none comes within ``timeout`` [s]."""
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buffer:
            left = deadline - time.monotonic()
            if not select.select([self.proc.stdout], [], [], max(left, 0))[0]:
                return None
            chunk = os.read(self.proc.stdout.fileno(), 4096)
            assert chunk, "the launcher ended"
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def start(self, *args: str, hold: float = 0.25) -> Child:
        """``formctl *args`` in a child, each of its batches held back ``hold`` [s]."""
        assert self.proc.stdin is not None
        self.made += 1
        out, err = (self.tmp / f"child{self.made}.{name}" for name in ("stdout", "stderr"))
        self.proc.stdin.write((json.dumps([hold, str(out), str(err), *args]) + "\n").encode())
        self.proc.stdin.flush()
        pid = self.line(timeout=60)
        assert pid is not None, "the launcher did not start a child"
        self.child = Child(self, int(pid), out, err)
        return self.child

    def close(self) -> None:
        """End the launcher, killing first a child still running (a test that failed)."""
        assert self.proc.stdin is not None
        if self.child is not None and self.child.poll() is None:
            self.child.kill()
            self.child.communicate()
        self.proc.stdin.close()
        self.proc.wait(60)


@pytest.fixture(scope="module")
def launcher(tmp_path_factory) -> Iterator[Launcher]:
    started = Launcher(tmp_path_factory.mktemp("launcher"))
    try:
        yield started
    finally:
        started.close()


def _start_and_signal(launcher: Launcher, out: Path, sig: int, *extra: str) -> tuple[Child, Path]:
    args = ["sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out), *extra]
    proc = launcher.start(*args)
    deadline = time.monotonic() + 120  # a safety net for a wedged child, not a measurement
    while time.monotonic() < deadline:
        ledgers = list((out / "sweeps").glob("*/*/ledger.jsonl"))
        if ledgers and ledgers[0].read_text().count("\n") >= 2:  # two whole lines
            proc.send_signal(sig)
            return proc, ledgers[0].parent
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before the signal: {proc.communicate()}")
        time.sleep(0.02)
    proc.kill()
    proc.communicate()
    pytest.fail("the sweep never finished two batches")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    """points.csv of the same sweep, uninterrupted."""
    out = tmp_path_factory.mktemp("reference")
    r = sweep(out, *GRID)
    assert r.exit_code == 0, r.output
    return (only_folder(out) / "points.csv").read_bytes()


@pytest.fixture(scope="module")
def killed(tmp_path_factory, launcher) -> tuple[Path, int]:
    """A sweep folder as a SIGKILL mid-sweep left it, and the PID of the sweep killed: each test
    resumes a copy of its own (`copy_of`)."""
    out = tmp_path_factory.mktemp("killed")
    proc, folder = _start_and_signal(launcher, out, signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    return folder, proc.pid


def copy_of(killed: tuple[Path, int], where: Path) -> Path:
    folder, _ = killed
    return Path(shutil.copytree(folder, where / folder.name))


def test_sigkill_then_resume_gives_identical_results(tmp_path, reference, killed):
    folder = copy_of(killed, tmp_path)
    assert (folder / "INCOMPLETE").exists() and not (folder / "summary.json").exists()
    kept = len((folder / "ledger.jsonl").read_text().splitlines())
    assert 2 <= kept < BATCHES
    r = runner.invoke(app, ["sweep", "--resume", str(folder), "--json", "--no-plots"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["status"] == "complete"
    assert not (folder / "INCOMPLETE").exists()
    assert (folder / "points.csv").read_bytes() == reference
    assert len((folder / "ledger.jsonl").read_text().splitlines()) == BATCHES


@pytest.mark.parametrize(
    ("sig", "extra"),
    [(signal.SIGINT, []), (signal.SIGTERM, []), (signal.SIGTERM, ["--workers", "2"])],
    ids=["SIGINT", "SIGTERM", "SIGTERM-threads"],
)
def test_interrupt_keeps_finished_batches_and_resumes(tmp_path, reference, launcher, sig, extra):
    """With --workers the threads stop after their current block; the batches they were
    running are lost and re-run on resume, like an in-process interrupt's."""
    proc, folder = _start_and_signal(launcher, tmp_path, sig, *extra)
    _, stderr = proc.communicate()
    assert proc.returncode == 130, stderr
    assert f"formctl sweep --resume {folder}" in stderr
    s = json.loads((folder / "summary.json").read_text())
    assert s["status"] == "interrupted" and 2 <= s["runs_done"] < 12
    assert (folder / "INCOMPLETE").exists()
    assert len(pd.read_csv(folder / "points.csv")) == 2 * s["runs_done"]
    assert not (folder / ".lock").exists()  # let go on the interrupt

    changed = runner.invoke(app, ["sweep", "mu=0.01,0.05", "--resume", str(folder)])
    assert changed.exit_code == 2 and "differs" in changed.stderr
    r = runner.invoke(
        app, ["sweep", "mu", "scale", "--resume", str(folder), "--json", "--no-plots"]
    )
    assert r.exit_code == 0, r.output
    assert (folder / "points.csv").read_bytes() == reference
    again = runner.invoke(app, ["sweep", "--resume", str(folder)])
    assert again.exit_code == 0 and "already complete" in again.stderr


def test_a_second_resume_of_a_running_sweep_refuses_naming_the_first(
    tmp_path, reference, killed, launcher
):
    """Two resumes of one folder: the second is refused at once (exit 3, one line naming the
    first one's PID) and the first finishes the sweep alone, each batch once in the ledger. The
    lock a SIGKILLed sweep left behind holds nobody back."""
    folder = copy_of(killed, tmp_path)
    lock = folder / ".lock"
    assert lock.read_text().strip() == str(killed[1])
    resume = ["sweep", "--resume", str(folder), "--json", "--no-plots"]
    first = launcher.start(*resume, hold=1.0)  # ≥ 5 batches left: ≥ 5 s
    deadline = time.monotonic() + 120  # a safety net for a wedged child, not a measurement
    while not (lock.exists() and lock.read_text().strip() == str(first.pid)):
        if first.poll() is not None or time.monotonic() > deadline:
            first.kill()
            pytest.fail(f"the first resume never took the lock: {first.communicate()}")
        time.sleep(0.02)
    second = runner.invoke(app, ["sweep", "--resume", str(folder)])
    still_running = first.poll() is None
    stdout, stderr = first.communicate(timeout=120)
    assert still_running
    assert second.exit_code == 3, second.output
    (line,) = second.stderr.strip().splitlines()
    assert line == (
        f"error: {folder}: in use by another formctl (PID {first.pid}); "
        "wait for it to end or stop it"
    )
    assert first.returncode == 0, stderr
    assert json.loads(stdout)["status"] == "complete"
    assert (folder / "points.csv").read_bytes() == reference
    assert len((folder / "ledger.jsonl").read_text().splitlines()) == BATCHES
    assert not lock.exists()


def test_edge_through_the_cli(tmp_path):
    r = sweep(tmp_path, "mu", "--edge", "pass", "--json")
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["edge"]["criterion"] == "pass" and s["edge"]["rtol"] == 0.01
    (point,) = s["edges"]
    assert [e["meets_above"] for e in point["edges"]] == [True, False]
    assert all({"low", "high"} == set(e["bracket"]) for e in point["edges"])
    assert s["plots"] == ["edge.png"] and s["runs_done"] == point["runs"] < 41
    assert s["provenance"]["formctl"] == s["formctl"]  # an edge sweep records what made it too
    text = sweep(tmp_path, "mu=edge", "scale=0.5,1", "--no-plots").stdout
    assert "edge of controller.mu (stable, rtol 0.01) × disturbance.scale" in text
    # the noise edge depends on the peak |m|: half the disturbance leaves |Θ| more room
    bounds = [float(b) for b in re.findall(r"predicted bound ([0-9.e-]+)", text)]
    assert len(bounds) == 2 and 0.0008257 < bounds[0] < bounds[1]
    bad = sweep(tmp_path / "bad", "mu", "--edge", "--rtol", "0")
    assert bad.exit_code == 2 and "--rtol 0.0" in bad.stderr
    assert not (tmp_path / "bad").exists()


def test_an_edge_curve_of_many_points_prints_its_ends_and_keeps_every_edge(tmp_path):
    """Fifty edges: the first and last ten lines, one line saying where the other thirty are;
    summary.json holds all fifty, each with its runs (points.csv's rows of that point)."""
    r = sweep(tmp_path, "mu=edge", "scale=0.5:1.5:50", "--no-plots")
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    edge_lines = [line for line in lines if line.startswith("  scale = ")]
    assert len(edge_lines) == 20 and "  … 30 more points: summary.json (edges)" in lines
    assert edge_lines[0].startswith("  scale = 0.5:") and edge_lines[-1].startswith(
        "  scale = 1.5:"
    )
    folder = only_folder(tmp_path)
    s = json.loads((folder / "summary.json").read_text())
    runs = pd.read_csv(folder / "points.csv")["point"].value_counts()
    assert [e["point"] for e in s["edges"]] == list(range(50))
    assert [e["runs"] for e in s["edges"]] == [int(runs[i]) for i in range(50)]
    assert sum(e["runs"] for e in s["edges"]) == s["runs_done"]


def test_a_disturbance_beyond_the_theta_limit_has_no_predicted_bound(tmp_path):
    """scale 20: peak |m_v| = 0.7 m/s > theta_limit 0.5 m/s, so no μ keeps |Θ| inside it."""
    r = sweep(tmp_path, "mu", "--values", "0.01,0.1", "--set", "disturbance.scale=20", "--no-plots")
    assert r.exit_code == 0, r.output
    assert "predicted bound" in r.stdout and "none: the disturbance's peak |m|" in r.stdout
    s = json.loads((only_folder(tmp_path) / "summary.json").read_text())
    assert s["predicted_bound"] == {"controller.mu": None} and s["diverged"] == 2


def test_local_workers_get_smaller_batches_and_the_same_points(tmp_path):
    """With --workers and no --batch-size a small grid is cut into about ten batches a worker
    (`default_batch`), so the last heavy batches do not leave a core idle; points.csv is the
    in-process sweep's byte for byte, and sweep.yaml records the plan's batch size."""
    import numpy as np
    import yaml

    from formctl.sweep.spec import DEFAULT_BATCH, MIN_BATCH, default_batch

    assert default_batch(1000, None) == default_batch(1000, 1) == DEFAULT_BATCH
    assert default_batch(1000, 2) == 50 and default_batch(10**5, 2) == DEFAULT_BATCH
    assert default_batch(40, 2) == MIN_BATCH
    values = ",".join(repr(v) for v in np.logspace(-3.5, 0, 40).tolist())
    folders = []
    for extra in ([], ["--workers", "2"]):
        out = tmp_path / str(len(folders))
        r = sweep(out, "mu", "--values", values, "--no-baseline", "--no-plots", *extra)
        assert r.exit_code == 0, r.output
        folders.append(only_folder(out))
    plans = [yaml.safe_load((f / "sweep.yaml").read_text())["batch_size"] for f in folders]
    assert plans == [DEFAULT_BATCH, MIN_BATCH]
    assert (folders[0] / "points.csv").read_bytes() == (folders[1] / "points.csv").read_bytes()
