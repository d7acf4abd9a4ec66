"""Every command of the README and the tutorial runs as written.

The ```` ```sh ```` blocks of README.md (and of docs/tutorial.md) that hold a ``formctl`` command
are run, in the document's order, as one bash script (``set -euo pipefail``: a ``cd`` or a
background job carries over to the next block, as in the reader's shell) in an empty temporary
folder, with ``formctl``
on ``PATH`` a two-line script that execs this checkout (``python -m formctl``, this interpreter,
the checkout first on ``PYTHONPATH``), so shell syntax (``dir=$(…)``, ``&&``, ``&``) works as in
the reader's shell. A command that fails fails the test with the script's output.

What is run for real: every line, except

* a line marked ``# [hardware]`` (a robot's serial port, a camera): its command and every option it
  names are checked against ``formctl <command> --help`` (the typer app's, in this process)
  instead, so a renamed option fails here;
* blocks of ``make`` or ``pip`` lines (setting up; ``make test`` and the wheel test run those).

The emulator's fixed ports (7777, 7778, …) are moved to free consecutive ones, in every line of
the block, so the suite can run beside other emulators; a background job (``… &``) is stopped when
its block ends.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from tests.ports import free_tcp_ports

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TUTORIAL = ROOT / "docs" / "tutorial.md"
#: What each document's commands leave in its folder: the report over the runs before it, and
#: the project that ``formctl init`` made with a run in it.
LEAVES = {
    README: ["results/report/index.html", "my-lab/results/column3"],
    TUTORIAL: ["my-lab/results/report/index.html", "my-lab/results/sweeps/column3-mu"],
}
HARDWARE = "# [hardware]"
#: a formctl command at the start of a line or after ``$(``, ``&&``, ``;``, ``|``
COMMAND = re.compile(r"(?:^|[;&|(]\s*)formctl\s")
#: the emulator's ports as the README writes them
EMULATOR_PORT = re.compile(r"127\.0\.0\.1:(77\d\d)\b")


def _blocks(doc: Path = README) -> list[str]:
    """The ``sh`` blocks of ``doc`` that hold a formctl command and no set-up line."""
    text = doc.read_text(encoding="utf-8")
    blocks = re.findall(r"^```sh\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)
    keep = []
    for block in blocks:
        lines = [line.split(" #")[0].strip() for line in block.splitlines()]
        if any(re.match(r"(make|pip|python3?|/\S+/pip)\s", line) for line in lines):
            continue
        if any(COMMAND.search(line) for line in lines):
            keep.append(block)
    return keep


def _options(help_text: str) -> set[str]:
    return set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", help_text))


def _check_hardware_line(line: str) -> None:
    """The command of ``line`` exists and has every option the line names."""
    tokens = shlex.split(line.split(HARDWARE)[0])
    assert tokens[0] == "formctl", line
    words = [t for t in tokens[1:3] if not t.startswith("-")][:1]
    if words and words[0] == "track" and len(tokens) > 2 and not tokens[2].startswith("-"):
        words = tokens[1:3] if tokens[2] in ("markers", "board", "calibrate", "check") else words
    shown = CliRunner().invoke(app, [*words, "--help"], env={"COLUMNS": "200"})
    assert shown.exit_code == 0, shown.output
    named = {t.split("=")[0] for t in tokens if t.startswith("-")}
    missing = named - _options(shown.stdout)
    assert not missing, f"{line}: formctl {' '.join(words)} has no {sorted(missing)}"


def _script(block: str, base: int) -> str:
    lines = []
    for line in block.splitlines():
        line = EMULATOR_PORT.sub(lambda m: f"127.0.0.1:{base + int(m[1]) - 7777}", line)
        if HARDWARE in line:
            _check_hardware_line(line)
            continue
        lines.append(line)
    return "\n".join(lines)


def test_the_readme_holds_runnable_and_hardware_commands():
    blocks = _blocks()
    text = "\n".join(blocks)
    assert len(blocks) >= 5
    for command in ("run", "sweep", "report", "emulate", "drive", "export", "init"):
        assert re.search(rf"formctl {command}\b", text), command
    assert HARDWARE in text


def test_a_hardware_line_with_an_unknown_option_fails_its_check():
    _check_hardware_line("formctl drive epuck3 -p /dev/ttyACM0 --dry-run  # [hardware]")
    with pytest.raises(AssertionError, match="--no-such-option"):
        _check_hardware_line("formctl drive -p /dev/ttyACM0 --no-such-option  # [hardware]")
    with pytest.raises(AssertionError):
        _check_hardware_line("formctl drivee -p /dev/ttyACM0  # [hardware]")


@pytest.mark.long
@pytest.mark.realtime  # the emulated drive answers each request within the link's 0.1 s
@pytest.mark.parametrize("doc", list(LEAVES), ids=lambda p: p.name)
def test_the_commands_run_as_written_in_order(doc, tmp_path):
    bin_dir, work = tmp_path / "bin", tmp_path / "work"
    bin_dir.mkdir()
    work.mkdir()
    launcher = bin_dir / "formctl"
    launcher.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m formctl "$@"\n')
    launcher.chmod(0o755)
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env = {
        **os.environ,
        "PATH": os.pathsep.join([str(bin_dir), os.environ.get("PATH", "")]),
        "PYTHONPATH": path,
        "MPLBACKEND": "Agg",
    }
    base = free_tcp_ports(8)
    body = "\n".join(_script(block, base) for block in _blocks(doc))
    script = f"set -euo pipefail\ntrap 'kill $(jobs -p) 2>/dev/null || true' EXIT\n{body}\n"
    done = subprocess.run(
        ["bash", "-c", script], capture_output=True, text=True, env=env, cwd=work, timeout=600
    )
    assert done.returncode == 0, (
        f"{body}\n--- exit {done.returncode}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    )
    for left in LEAVES[doc]:
        assert (work / left).exists(), left
