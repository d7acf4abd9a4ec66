"""How a command's process ends (`formctl.cli._exit_now`): without tearing the interpreter
down, yet with every byte of output, the exit code, the exit handlers and live threads kept;
and how the garbage collector is held while a command loads (`formctl.cli.resume_collector`)."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.scenario import json_schema

ROOT = Path(__file__).resolve().parents[2]


def _formctl(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    tail = "from formctl.cli import main\nsys.argv = ['formctl', *sys.argv[1:]]\nmain()\n"
    child = f"import sys\n{code}\n{tail}"
    return subprocess.run(
        [sys.executable, "-c", child, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_output_to_a_pipe_is_complete_and_exit_codes_are_kept():
    done = _formctl("", "schema")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == json.loads(json.dumps(json_schema()))
    bad = _formctl("", "validate", "no-such-file.yaml")
    assert bad.returncode == 2 and "no-such-file.yaml" in bad.stderr


def test_exit_handlers_run_and_a_live_thread_is_joined(tmp_path):
    handler, thread = tmp_path / "handler", tmp_path / "thread"
    code = f"""
import atexit, threading, time
atexit.register(lambda: open({str(handler)!r}, "w").write("ran"))
def late():
    time.sleep(0.5)
    open({str(thread)!r}, "w").write("ran")
threading.Thread(target=late).start()
"""
    done = _formctl(code, "validate", "formctl/scenarios/column3.yaml")
    assert done.returncode == 0, done.stderr
    assert thread.read_text() == "ran"  # the usual exit waited for it
    assert handler.read_text() == "ran"
    handler.unlink()
    done = _formctl(code.replace("threading.Thread(target=late).start()", ""), "--help")
    assert done.returncode == 0 and "Usage" in done.stdout
    assert handler.read_text() == "ran"


def test_a_profiler_still_writes_its_results(tmp_path):
    """``python -m cProfile -m formctl …`` writes its statistics when `main` returns: with a
    profiler (or a tracer) attached the command takes Python's usual exit."""
    stats = tmp_path / "run.prof"
    done = subprocess.run(
        [sys.executable, "-m", "cProfile", "-o", str(stats), "-m", "formctl", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert stats.stat().st_size > 0


def test_the_collector_runs_during_a_command_and_skips_what_loading_it_made(tmp_path):
    seen = tmp_path / "seen"
    code = f"""
import atexit, gc, json
import formctl.cli.check as check
load = check.load_scenario
def spy(*a, **k):
    open({str(seen)!r}, "w").write(json.dumps([gc.isenabled(), gc.get_freeze_count()]))
    return load(*a, **k)
check.load_scenario = spy
"""
    done = _formctl(code, "validate", "column3")
    assert done.returncode == 0, done.stderr
    enabled, frozen = json.loads(seen.read_text())
    # On while the command works; typer, rich, pydantic and the scenario models (tens of
    # thousands of objects) were set aside when it started.
    assert enabled is True and frozen > 10_000


def test_a_command_in_this_process_leaves_the_collector_as_it_was():
    before = gc.get_freeze_count()
    assert gc.isenabled()
    result = CliRunner().invoke(app, ["validate", "column3"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    after = gc.get_freeze_count()
    # nothing frozen by the command and nothing given back (a frozen object whose last
    # reference goes is still freed, so the count may only drop, by what died)
    assert gc.isenabled() and after <= before and (after == 0) == (before == 0)


def test_compile_writes_bytecode_even_where_python_would_not(tmp_path, monkeypatch):
    """`formctl compile` leaves formctl's modules as bytecode (`write_bytecode`), also with
    ``PYTHONDONTWRITEBYTECODE`` (sys.dont_write_bytecode), and a folder it cannot write is no
    error."""
    import importlib.util

    from formctl.cli.run import write_bytecode

    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("X = 1\n")
    (package / "sub" / "mod.py").write_text("def f():\n    return 2\n")
    monkeypatch.setattr(sys, "dont_write_bytecode", True)
    assert write_bytecode(package)
    for source in (package / "__init__.py", package / "sub" / "mod.py"):
        assert Path(importlib.util.cache_from_source(str(source))).is_file(), source
    # A folder whose bytecode cannot be written (here its __pycache__ is a file: even root
    # cannot write into it): no error, and the answer says so.
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "m.py").write_text("Y = 3\n")
    (blocked / "__pycache__").write_text("not a folder")
    assert write_bytecode(blocked) is False


#: A child whose simulator signals its own process after its second block of ticks, as a
#: `kill` would land while a run or sweep simulates.
SIGNAL_SELF = """
import os, signal
from formctl.backends.sim import SimBackend
_advance = SimBackend.advance
calls = []
def advance(self, ticks):
    calls.append(ticks)
    if len(calls) == 2:
        os.kill(os.getpid(), signal.SIGTERM)
    return _advance(self, ticks)
SimBackend.advance = advance
"""


@pytest.mark.realtime
def test_a_stop_signal_ends_a_simulation_between_blocks_as_an_interrupt(tmp_path):
    """`formctl run` and `formctl sweep` hold the first stop signal and end at the next block's
    end: exit 130, one line saying so, no traceback, the folder written as interrupted — never
    exit 1, neither from an interrupt raised inside numpy by the signal handler nor from a sweep
    stopped before its first batch finished (its table empty)."""
    column3 = str(ROOT / "formctl" / "scenarios" / "column3.yaml")
    long = ["--set", "time.duration=20", "--set", "time.settle=10"]
    for command in (
        ["run", column3, "--no-plots", *long],
        ["sweep", "mu=0.01,0.02,0.05", "--scenario", column3, "--batch-size", "1", *long],
    ):
        out = tmp_path / command[0]
        done = _formctl(SIGNAL_SELF, *command, "--out", str(out))
        assert done.returncode == 130, done.stderr
        assert done.stderr.count("SIGTERM: stopping after the running block of ticks") == 1
        assert "Traceback" not in done.stderr and "interrupted" in done.stderr
        (summary,) = out.glob("**/summary.json")
        assert json.loads(summary.read_text())["status"] == "interrupted"
        assert (summary.parent / "INCOMPLETE").exists()
    # The sweep stopped in its first batch, with none finished: it resumes to the end.
    resumed = _formctl("", "sweep", "--resume", str(summary.parent), "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["status"] == "complete"
