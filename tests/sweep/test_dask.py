"""Dask for real: the ``dask scheduler`` and ``dask worker`` command-line programs on loopback,
a worker killed mid-sweep (its batches re-run elsewhere, the results unchanged), a scheduler
that goes away (the sweep ends interrupted, exit 3, and resumes)."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

#: the dask extra; looked up, not imported, so collecting the suite does not load it
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None, reason="the dask extra is not installed"
)

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
PRELOAD = Path(__file__).with_name("dask_slow_preload.py")
GRID = ["mu=logspace(-3.5,-1,12)", "scale=0.5,1", "--batch-size", "2", "--no-plots"]
SHORT = ["--set", "time.duration=6", "--set", "time.settle=3"]
WAIT = 60  # a safety net for a wedged process [s], not a measurement


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    e["DASK_DISTRIBUTED__WORKER__DAEMON"] = "False"
    return e


def start(*args: str, log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as out:
        return subprocess.Popen(
            [str(BIN / "dask"), *args], env=env(), stdout=out, stderr=subprocess.STDOUT
        )


def wait_for(what: str, ok, procs=()) -> None:
    deadline = time.monotonic() + WAIT
    while not ok():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        for p in procs:
            if p.poll() is not None:
                pytest.fail(f"{what}: a process ended early ({p.args})")
        time.sleep(0.05)


class Cluster:
    def __init__(self, tmp: Path, workers: int):
        self.file = tmp / "scheduler.json"
        self.scheduler = start(
            "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
            "--scheduler-file", str(self.file), log=tmp / "scheduler.log",
        )  # fmt: skip
        wait_for("the scheduler", self.file.exists, [self.scheduler])
        self.address = json.loads(self.file.read_text())["address"]
        self.workers = [
            start(
                "worker",
                "--scheduler-file",
                str(self.file),
                "--host",
                "127.0.0.1",
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--preload",
                str(PRELOAD),
                log=tmp / f"worker{i}.log",
            )  # fmt: skip
            for i in range(workers)
        ]
        wait_for("the workers", lambda: self._count() >= workers, [self.scheduler])

    def _count(self) -> int:
        from distributed import Client

        with Client(self.address, timeout="5s") as c:
            return len(c.scheduler_info()["workers"])

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.kill()
            p.wait(10)


@pytest.fixture
def cluster(tmp_path, request) -> Iterator[Cluster]:
    c = Cluster(tmp_path, request.param)
    try:
        yield c
    finally:
        c.close()


def run_sweep(out: Path, *extra: str) -> subprocess.Popen[str]:
    args = ["sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out), *extra]
    return subprocess.Popen(
        [str(BIN / "formctl"), *args], env=env(), text=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip


def ledger_lines(out: Path) -> int:
    found = list(out.glob("sweeps/*/*/ledger.jsonl"))
    return found[0].read_text().count("\n") if found else 0


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    """points.csv of the same sweep in this process (no cluster)."""
    out = tmp_path_factory.mktemp("inproc")
    proc = run_sweep(out)
    _, stderr = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, stderr
    (folder,) = out.glob("sweeps/*/*")
    return (folder / "points.csv").read_bytes()


@pytest.mark.parametrize("cluster", [2], indirect=True)
def test_a_worker_killed_mid_sweep_changes_nothing(cluster, tmp_path, reference):
    out = tmp_path / "results"
    proc = run_sweep(out, "--scheduler", cluster.address)
    wait_for("two finished batches", lambda: ledger_lines(out) >= 2, [proc])
    cluster.workers[0].send_signal(signal.SIGKILL)  # its running batch is lost, re-run
    _, stderr = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, stderr
    (folder,) = out.glob("sweeps/*/*")
    assert (folder / "points.csv").read_bytes() == reference
    # 24 units: 24 adaptive runs + one baseline per scale = 26 runs in batches of 2
    assert cluster.workers[0].wait(10) == -signal.SIGKILL and ledger_lines(out) == 13


@pytest.mark.parametrize("cluster", [1], indirect=True)
def test_a_scheduler_that_goes_away_interrupts_and_resumes(cluster, tmp_path, reference):
    out = tmp_path / "results"
    proc = run_sweep(out, "--scheduler", cluster.address)
    wait_for("two finished batches", lambda: ledger_lines(out) >= 2, [proc])
    cluster.scheduler.send_signal(signal.SIGKILL)
    _, stderr = proc.communicate(timeout=WAIT)
    assert proc.returncode == 3, stderr
    assert stderr.splitlines()[-1].endswith(
        "was cancelled: the Dask scheduler went away (or cancelled it)"
    )
    assert "Traceback" not in stderr
    (folder,) = out.glob("sweeps/*/*")
    assert f"finish with: formctl sweep --resume {folder}" in stderr
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["status"] == "interrupted" and (folder / "INCOMPLETE").exists()
    resumed = subprocess.run(
        [str(BIN / "formctl"), "sweep", "--resume", str(folder), "--no-plots"],
        env=env(), capture_output=True, text=True, timeout=WAIT,
    )  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert (folder / "points.csv").read_bytes() == reference


class SilentScheduler:
    """A loopback TCP port that accepts every connection and never sends a byte: a wrong port,
    a wedged scheduler, a proxy with nothing behind it."""

    def __init__(self) -> None:
        import socket
        import threading

        self.sock = socket.create_server(("127.0.0.1", 0))
        self.address = f"tcp://127.0.0.1:{self.sock.getsockname()[1]}"
        self.accepted: list[socket.socket] = []
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:  # closed
                return
            self.accepted.append(conn)

    def close(self) -> None:
        self.sock.close()
        for c in self.accepted:
            c.close()


@pytest.fixture
def silent() -> Iterator[SilentScheduler]:
    s = SilentScheduler()
    try:
        yield s
    finally:
        s.close()


def test_a_scheduler_that_never_answers_gives_up_after_the_timeout(silent, tmp_path):
    """Dask's handshake has no bound of its own: without ``--scheduler-timeout`` taking effect
    this sweep would wait forever, and the safety net below would fail the test."""
    out = tmp_path / "results"
    proc = run_sweep(out, "--scheduler", silent.address, "--scheduler-timeout", "1.5")
    _, stderr = proc.communicate(timeout=WAIT)
    assert proc.returncode == 3, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == (
        f"error: --scheduler {silent.address}: no answer from a Dask scheduler within 1.5 s "
        "(raise --scheduler-timeout if it is only slow)"
    )  # the line before, on a first run only: the kernels being compiled
    assert silent.accepted, "the client never reached the port"
    assert not out.exists()  # connecting comes before anything is written


@pytest.mark.parametrize("given", ["0", "-1", "nan", "inf"])
def test_scheduler_timeout_must_be_a_positive_number_of_seconds(given, tmp_path):
    """Bad input, refused before any connection: the command in this process (CliRunner)."""
    from typer.testing import CliRunner

    from formctl.cli import app

    out = tmp_path / "r"
    args = ["sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out)]
    args += ["--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", given]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --scheduler-timeout {given}"), lines
    assert not out.exists()
