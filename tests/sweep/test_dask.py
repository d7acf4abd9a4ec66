"""Dask for real: the ``dask scheduler`` and ``dask worker`` command-line programs on loopback,
a worker killed mid-sweep (its batches re-run elsewhere, the results unchanged), a scheduler
that goes away (the sweep ends interrupted, exit 3, and resumes)."""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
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


#: The processes of these tests come from one launcher: a process that loads formctl's CLI, its
#: sweep command, the simulation kernels and Dask's ``dask scheduler`` and ``dask worker``
#: programs once (one BLAS thread, as `formctl.cli.main` sets it, for all its children), then
#: forks a child for each request on stdin (JSON: the program, ``dask`` or ``formctl``, the files
#: for the child's stdout and stderr, the program's arguments). A child runs the program as its
#: console script does (``sys.exit(main())``). The launcher answers ``started PID`` at once and
#: ``ended PID CODE`` (negative: the signal that ended it) when a child ends.
LAUNCHER = """
import json, os, select, sys
if "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # as formctl.cli.main sets it, before numpy
import dask.__main__, distributed, distributed.cli.dask_scheduler, distributed.cli.dask_worker
import formctl.cli, formctl.cli.sweep, formctl.sweep.exec
from formctl.loop.runner import warm_up
warm_up()
MAINS = {"dask": dask.__main__.main, "formctl": formctl.cli.main}
running, pending, open_ = set(), b"", True
while open_ or running:
    if open_ and select.select([0], [], [], 0.02)[0]:
        chunk = os.read(0, 4096)
        open_ = bool(chunk)
        pending += chunk
    while b"\\n" in pending:
        line, pending = pending.split(b"\\n", 1)
        program, out, err, *args = json.loads(line)
        pid = os.fork()
        if pid == 0:
            os.dup2(os.open(os.devnull, os.O_RDONLY), 0)
            os.dup2(os.open(out, os.O_WRONLY | os.O_CREAT | os.O_APPEND), 1)
            os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_APPEND), 2)
            sys.argv = [os.path.join(os.path.dirname(sys.executable), program), *args]
            sys.exit(MAINS[program]())
        running.add(pid)
        print("started", pid, flush=True)
    while running:
        pid, status = os.waitpid(-1, os.WNOHANG)
        if not pid:
            break
        running.discard(pid)
        print("ended", pid, os.waitstatus_to_exitcode(status), flush=True)
    if not open_ and running:
        select.select([], [], [], 0.02)
"""


class Launcher:
    """`LAUNCHER` in a process of its own."""

    def __init__(self, tmp: Path):
        self.tmp, self.made, self.buffer = tmp, 0, b""
        self.ended: dict[int, int] = {}
        self.children: list[Child] = []
        self.proc = subprocess.Popen(
            [sys.executable, "-c", LAUNCHER], env=env(), cwd=ROOT,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0,
        )  # fmt: skip

    def _line(self, timeout: float) -> str | None:
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout
        while b"\n" not in self.buffer:
            left = max(deadline - time.monotonic(), 0)
            if not select.select([self.proc.stdout], [], [], left)[0]:
                return None
            chunk = os.read(self.proc.stdout.fileno(), 4096)
            assert chunk, "the launcher ended"
            self.buffer += chunk
        line, self.buffer = self.buffer.split(b"\n", 1)
        return line.decode()

    def _line_ready(self) -> bool:
        assert self.proc.stdout is not None
        return b"\n" in self.buffer or bool(select.select([self.proc.stdout], [], [], 0)[0])

    def read(self, timeout: float) -> int | None:
        """One line of the launcher (waiting up to ``timeout`` [s]): the PID of the child it
        started, or None (an end, noted, or no line)."""
        line = self._line(timeout)
        if line is None:
            return None
        kind, pid, *code = line.split()
        if kind == "ended":
            self.ended[int(pid)] = int(code[0])
            return None
        return int(pid)

    def start(self, program: str, *args: str, log: Path | None = None) -> Child:
        """``program *args`` in a child: stdout and stderr to ``log``, or to files of its own."""
        assert self.proc.stdin is not None
        self.made += 1
        out = log or self.tmp / f"child{self.made}.stdout"
        err = log or self.tmp / f"child{self.made}.stderr"
        request = json.dumps([program, str(out), str(err), *args]) + "\n"
        self.proc.stdin.write(request.encode())
        self.proc.stdin.flush()
        deadline = time.monotonic() + WAIT
        while (pid := self.read(max(deadline - time.monotonic(), 0))) is None:
            assert time.monotonic() < deadline, "the launcher started no child"
        self.children.append(Child(self, pid, [program, *args], out, err))
        return self.children[-1]

    def close(self) -> None:
        """End the launcher, killing first the children still running (a test that failed)."""
        assert self.proc.stdin is not None
        for child in self.children:
            child.kill()
        for child in self.children:
            child.wait()
        self.proc.stdin.close()
        self.proc.wait(WAIT)


class Child:
    """A child of the `Launcher`, used as a `subprocess.Popen`."""

    def __init__(self, launcher: Launcher, pid: int, args: list[str], out: Path, err: Path):
        self.launcher, self.pid, self.args, self.out, self.err = launcher, pid, args, out, err

    @property
    def returncode(self) -> int | None:
        return self.launcher.ended.get(self.pid)

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:
            with contextlib.suppress(ProcessLookupError):  # ended, its end not yet read
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def poll(self) -> int | None:
        while self.returncode is None and self.launcher._line_ready():
            self.launcher.read(0)
        return self.returncode

    def wait(self, timeout: float = WAIT) -> int:
        deadline = time.monotonic() + timeout
        while self.returncode is None and time.monotonic() < deadline:
            self.launcher.read(max(deadline - time.monotonic(), 0))
        assert self.returncode is not None, f"{self.args} did not end within {timeout} s"
        return self.returncode

    def communicate(self, timeout: float = WAIT) -> tuple[str, str]:
        self.wait(timeout)
        return self.out.read_text(), self.err.read_text()


@pytest.fixture(scope="module")
def launcher(tmp_path_factory) -> Iterator[Launcher]:
    started = Launcher(tmp_path_factory.mktemp("launcher"))
    try:
        yield started
    finally:
        started.close()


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
    def __init__(self, launcher: Launcher, tmp: Path, workers: int):
        self.file = tmp / "scheduler.json"
        self.scheduler = launcher.start(
            "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
            "--scheduler-file", str(self.file), log=tmp / "scheduler.log",
        )  # fmt: skip
        wait_for("the scheduler", self.file.exists, [self.scheduler])
        self.address = json.loads(self.file.read_text())["address"]
        self.workers = [
            launcher.start(
                "dask",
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

    def live_workers(self) -> list[Child]:
        return [p for p in self.workers if p.poll() is None]

    def serves(self, workers: int) -> bool:
        """Whether its scheduler runs with exactly ``workers`` workers."""
        return self.scheduler.poll() is None and len(self.live_workers()) == workers

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p.poll() is None:
                p.kill()
            p.wait(10)


@pytest.fixture(scope="module")
def clusters(launcher, tmp_path_factory) -> Iterator[Callable[[int], Cluster]]:
    """``clusters(n)``: a cluster whose scheduler runs with n workers: the last one started if it
    still does (the worker-kill test leaves one worker beside its scheduler; the scheduler test
    takes that cluster and kills its scheduler), else a new one."""
    started: list[Cluster] = []

    def cluster(workers: int) -> Cluster:
        if not (started and started[-1].serves(workers)):
            started.append(Cluster(launcher, tmp_path_factory.mktemp("cluster"), workers))
        return started[-1]

    try:
        yield cluster
    finally:
        for c in started:
            c.close()


def run_sweep(launcher: Launcher, out: Path, *extra: str) -> Child:
    args = ["sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out), *extra]
    return launcher.start("formctl", *args)


def ledger_lines(out: Path) -> int:
    found = list(out.glob("sweeps/*/*/ledger.jsonl"))
    return found[0].read_text().count("\n") if found else 0


def cli(*args: str):
    """The command in this process (CliRunner)."""
    from typer.testing import CliRunner

    from formctl.cli import app

    return CliRunner().invoke(app, list(args))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> bytes:
    """points.csv of the same sweep in this process (no cluster)."""
    out = tmp_path_factory.mktemp("inproc")
    r = cli("sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out))
    assert r.exit_code == 0, r.output
    (folder,) = out.glob("sweeps/*/*")
    return (folder / "points.csv").read_bytes()


def test_a_worker_killed_mid_sweep_changes_nothing(launcher, clusters, tmp_path, reference):
    cluster = clusters(2)
    out = tmp_path / "results"
    proc = run_sweep(launcher, out, "--scheduler", cluster.address)
    wait_for("two finished batches", lambda: ledger_lines(out) >= 2, [proc])
    victim = cluster.live_workers()[0]
    victim.send_signal(signal.SIGKILL)  # its running batch is lost, re-run
    _, stderr = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, stderr
    (folder,) = out.glob("sweeps/*/*")
    assert (folder / "points.csv").read_bytes() == reference
    # 24 units: 24 adaptive runs + one baseline per scale = 26 runs in batches of 2
    assert victim.wait(10) == -signal.SIGKILL and ledger_lines(out) == 13


def test_a_scheduler_that_goes_away_interrupts_and_resumes(launcher, clusters, tmp_path, reference):
    cluster = clusters(1)
    out = tmp_path / "results"
    proc = run_sweep(launcher, out, "--scheduler", cluster.address)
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
    resumed = cli("sweep", "--resume", str(folder), "--no-plots")
    assert resumed.exit_code == 0, resumed.output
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


def test_a_scheduler_that_never_answers_gives_up_after_the_timeout(launcher, silent, tmp_path):
    """Dask's handshake has no bound of its own: without ``--scheduler-timeout`` taking effect
    this sweep would wait forever, and the safety net below would fail the test."""
    out = tmp_path / "results"
    proc = run_sweep(launcher, out, "--scheduler", silent.address, "--scheduler-timeout", "1.5")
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
    out = tmp_path / "r"
    args = ["sweep", *GRID, "--scenario", str(COLUMN3), *SHORT, "--out", str(out)]
    args += ["--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", given]
    r = cli(*args)
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --scheduler-timeout {given}"), lines
    assert not out.exists()
