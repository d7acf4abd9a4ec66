"""formctl where POSIX is not: simulation, sweeps, reports, exports and evaluation run on a
Python without the terminal's signals (SIGHUP, SIGQUIT, SIGTSTP, SIGCONT) and without the
``resource``, ``pty``, ``fcntl`` and ``termios`` modules, as on Windows
(docs/reference/platforms.md); ``drive`` and ``emulate`` say in one line that they need a
POSIX system.

A child process removes all of these before it imports formctl, then runs the commands through
the CLI; the last one through `formctl.cli.main`, the console script's entry point.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

from formctl.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]

#: What the child takes away before formctl is imported.
WITHOUT_POSIX = """
import signal, sys
for name in ("SIGHUP", "SIGQUIT", "SIGTSTP", "SIGCONT"):
    if hasattr(signal, name):
        delattr(signal, name)
for name in ("resource", "pty", "fcntl", "termios"):
    sys.modules[name] = None  # import raises ImportError
"""

#: Runs the commands of argv[1] (JSON list of argument lists) in order: all but the last through
#: the typer app, then the last through `main`, whose exit code ends the process. ``{run_dir}``
#: in an argument is the run folder the commands before it made (results/column3/<stamp>); a
#: list ``["--import", module, …]`` is no command but the import of those modules, each named on
#: stdout once imported (exit code 0, or 1 and the traceback). After each command but the last,
#: a line `END` on stdout and on stderr closes what it printed; the exit codes of those commands
#: follow on stderr, on a line of their own after ``CODES``.
END = "--- end of the command ---"
CHILD = (
    WITHOUT_POSIX
    + f"""
import importlib, json, pathlib, traceback
import formctl.cli

def resolved(argv):
    if not any("{{run_dir}}" in a for a in argv):
        return argv
    (run_dir,) = pathlib.Path("results").glob("column3/*")
    return [a.replace("{{run_dir}}", str(run_dir)) for a in argv]

*first, last = json.loads(sys.argv[1])
codes = []
for argv in first:
    if argv[0] == "--import":
        try:
            for module in argv[1:]:
                importlib.import_module(module)
                print(module)
            codes.append(0)
        except Exception:
            traceback.print_exc()
            codes.append(1)
    else:
        try:
            formctl.cli.app(resolved(argv), prog_name="formctl")
        except SystemExit as done:
            codes.append(done.code)
    print({END!r}, flush=True)
    print({END!r}, file=sys.stderr, flush=True)
print("CODES " + json.dumps(codes), file=sys.stderr, flush=True)
sys.argv = ["formctl", *resolved(last)]
formctl.cli.main()
"""
)

#: column3 shortened (18 s of the 60 s path: the formation settles by 10 s, `time.settle`).
SHORT = ["--set", "time.duration=18", "--set", "time.settle=10"]


def _child(
    commands: list[list[str]], cwd: Path
) -> tuple[list[int], list[str], list[str], subprocess.CompletedProcess]:
    """The exit codes of all commands but the last, what each printed on stdout and on stderr,
    and the child process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(commands)],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    line = next((x for x in done.stderr.splitlines() if x.startswith("CODES ")), None)
    assert line is not None, done.stderr[-3000:]
    outs = done.stdout.split(END + "\n")
    errs = done.stderr.split(END + "\n")
    assert len(outs) == len(errs) == len(commands), done.stderr[-3000:]
    return json.loads(line.removeprefix("CODES ")), outs, errs, done


def test_the_child_really_lacks_the_posix_parts(tmp_path):
    probe = WITHOUT_POSIX + (
        "import importlib\n"
        "gone = []\n"
        "for m in ('resource', 'pty', 'fcntl', 'termios'):\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except ImportError:\n"
        "        gone.append(m)\n"
        "print(gone, [hasattr(signal, n) for n in ('SIGHUP', 'SIGQUIT', 'SIGTSTP', 'SIGCONT')])\n"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert (
        done.stdout.strip()
        == "['resource', 'pty', 'fcntl', 'termios'] [False, False, False, False]"
    )


#: The commands that need a POSIX system, and say so.
NEED_POSIX = ["drive", "emulate"]
#: The modules of formctl's commands (`formctl.cli.COMMANDS`).
COMMAND_MODULES = sorted({m for _, m, _ in COMMANDS})
#: What `without_posix` runs: index of each step in its commands.
DRIVE, EMULATE, RUN, REPORT, SWEEP, EXPORT, IMPORTS, EVALUATE = range(8)


class WithoutPosix(NamedTuple):
    codes: list[int]
    outs: list[str]
    errs: list[str]
    done: subprocess.CompletedProcess
    folder: Path
    export: Path


@pytest.fixture(scope="session")
def without_posix(tmp_path_factory) -> WithoutPosix:
    """One child without the POSIX parts runs, in its folder: the commands that need POSIX, a
    run of column3, its report, a sweep, an export of the run, the import of every command
    module, and last (through `formctl.cli.main`) the evaluation of the export. Kept for the
    session: the test marked long runs before all others, this module's other tests in their
    turn."""
    folder = tmp_path_factory.mktemp("without-posix")
    mcap = importlib.util.find_spec("mcap") is not None
    fmt = "mcap" if mcap else "csv-wide"
    export = folder / f"rec.{fmt}"
    evaluate = ["evaluate", str(export), "--scenario", "{run_dir}/scenario.yaml",
                "--out", "judged", "--no-plots", "--json"]  # fmt: skip
    if mcap:
        evaluate[4:4] = [f"--map=/adaptive/robot{i}/pose={i}" for i in range(3)]
    commands = [
        *([command, "epuck3"] for command in NEED_POSIX),
        ["run", "column3", "--out", "results", *SHORT, "--json"],
        ["report", "--format", "md"],
        ["sweep", "mu=0.01,0.05", "--scenario", "column3", "--out", "results", *SHORT],
        ["export", "{run_dir}", "--format", fmt, "--out", str(export)],
        ["--import", *COMMAND_MODULES],
        evaluate,
    ]
    assert [c[0] for c in commands] == [
        "drive", "emulate", "run", "report", "sweep", "export", "--import", "evaluate"
    ]  # fmt: skip
    return WithoutPosix(*_child(commands, folder), folder, export)


@pytest.mark.long
def test_run_sweep_report_export_and_evaluate_run_without_posix(without_posix):
    codes, outs, _, done, folder, export = without_posix
    assert codes[RUN:IMPORTS] == [0, 0, 0, 0] and done.returncode == 0, done.stderr[-3000:]
    brief, _ = json.JSONDecoder().raw_decode(outs[RUN])
    run_dir = folder / brief["run_dir"]
    summary = json.loads((run_dir / "summary.json").read_text())
    # the paper's result on column3: the adaptive contour meets the criteria, the baseline not
    assert summary["variants"]["adaptive"]["pass"] and not summary["variants"]["baseline"]["pass"]
    report = (folder / "results" / "report" / "report.md").read_text()
    assert run_dir.name in report

    (sweep,) = (folder / "results").glob("sweeps/*/*/summary.json")
    swept = json.loads(sweep.read_text())
    assert swept["status"] == "complete" and swept["runs_done"] == 2
    # both μ meet the criteria on column3 (the paper's stable interval holds 0.01 … 0.05)
    assert swept["stable_interval"] == {"low": 0.01, "high": 0.05}
    assert export.is_file()
    judged = json.loads(outs[EVALUATE][outs[EVALUATE].index("{") :])
    recording = json.loads((folder / judged["run_dir"] / "summary.json").read_text())
    assert recording["variants"]["recording"]["pass"] == summary["variants"]["adaptive"]["pass"]


@pytest.mark.parametrize("command", NEED_POSIX)
def test_drive_and_emulate_say_in_one_line_that_they_need_posix(without_posix, command):
    codes, _, errs, done, _, _ = without_posix
    k = NEED_POSIX.index(command)
    assert codes[k] == 2, done.stderr[-3000:]
    (line,) = errs[k].splitlines()
    assert line.startswith(f"error: formctl {command} needs a POSIX system (Linux or macOS)")
    assert "termios" in line and "fcntl" in line


def test_the_built_in_scenarios_are_files_of_the_package_not_a_link():
    """A Windows checkout turns a symbolic link into a text file: the package data must be the
    files themselves."""
    from formctl import builtin

    folder = Path(builtin.__file__).parent / "scenarios"
    assert not folder.is_symlink() and folder.is_dir()
    files = sorted(folder.glob("*.yaml"))
    assert {"column3", "polyline3", "epuck3"} <= {f.stem for f in files}
    assert not any(f.is_symlink() for f in files)


# --------------------------------------------------------------------------------------------
# scenario files written on Windows

EPUCK3 = ROOT / "formctl" / "scenarios" / "epuck3.yaml"


def _windows_copy(path: Path, text: str, bom: bool = False) -> Path:
    """``text`` saved as a Windows editor saves it: CR LF line ends (and a UTF-8 BOM)."""
    data = text.replace("\n", "\r\n").encode()
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + data)
    return path


@pytest.mark.parametrize("bom", [False, True], ids=["crlf", "crlf+bom"])
def test_a_scenario_with_windows_line_ends_reads_as_the_same_scenario(tmp_path, bom):
    from formctl.scenario import load_scenario

    text = EPUCK3.read_text(encoding="utf-8")
    copy = _windows_copy(tmp_path / "epuck3.yaml", text, bom)
    assert b"\r\n" in copy.read_bytes()
    assert load_scenario(copy).model_dump() == load_scenario(EPUCK3).model_dump()


def test_a_windows_file_names_the_right_line_of_a_bad_field(tmp_path):
    from formctl.errors import InputError
    from formctl.scenario import load_scenario

    text = EPUCK3.read_text(encoding="utf-8")
    lines = text.splitlines()
    (n,) = [i for i, x in enumerate(lines, 1) if x.lstrip().startswith("stale_after:")]
    bad = _windows_copy(tmp_path / "bad.yaml", text.replace("stale_after: 0.3", "stale_after: -1"))
    with pytest.raises(InputError) as err:
        load_scenario(bad)
    (line,) = err.value.problems
    assert line.startswith(f"{bad}:{n}: drive.stale_after: ")


def test_relative_windows_paths_in_path_fields_name_the_same_files(tmp_path, monkeypatch):
    from formctl.scenario import load_scenario

    text = (
        EPUCK3.read_text(encoding="utf-8")
        .replace("poses: odom ", "poses: file:logs\\poses.jsonl ")
        .replace("calibration: calibration.json", "calibration: calib\\camera.json")
    )
    s = load_scenario(_windows_copy(tmp_path / "epuck3.yaml", text))
    assert s.drive.poses == "file:logs/poses.jsonl"
    assert s.tracking.calibration == "calib/camera.json"
    (tmp_path / "calib").mkdir()
    (tmp_path / "calib" / "camera.json").write_text("{}")
    monkeypatch.chdir(tmp_path)
    assert Path(s.tracking.calibration).is_file()  # the file the Windows user meant
    absolute = load_scenario(None, ["tracking.calibration=C:\\lab\\camera.json"])
    assert absolute.tracking.calibration == "C:\\lab\\camera.json"  # not a path here: as written


def test_every_command_module_imports_without_posix(without_posix):
    codes, outs, errs, _, _, _ = without_posix
    assert codes[IMPORTS] == 0, errs[IMPORTS][-3000:]
    assert outs[IMPORTS].split() == sorted({m for _, m, _ in COMMANDS})


def test_the_memory_ceiling_is_the_ram_where_there_is_no_rlimit(monkeypatch):
    import resource

    from formctl.loop import budget

    ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    assert budget.ceiling() == (ram if soft == resource.RLIM_INFINITY else min(ram, soft))
    monkeypatch.setitem(sys.modules, "resource", None)  # as on Windows
    assert budget.ceiling() == ram
    monkeypatch.delattr(os, "sysconf")  # and no sysconf either: only formctl's own limits
    assert budget.ceiling() == budget.UNKNOWN_CEILING
