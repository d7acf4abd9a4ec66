"""The README's commands and the project metadata say what is true: the README's emulate and
drive pair drives the emulated robots as written, every `formctl drive` example gives one
``--port`` per robot it drives, the suite collects without the optional extras (the README's
lower-bound command installs ``.[dev]`` only), and pyproject.toml names its authors, classifiers
and an ``all`` extra."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

from typer.testing import CliRunner

from formctl.cli import app
from tests.ports import free_tcp_ports

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, *sorted((ROOT / "docs").rglob("*.md"))]
#: The top-level modules of the extras (not dev's): what `pip install '.[dev]'` leaves out.
EXTRA_MODULES = [
    "cv2", "mujoco", "mcap", "mcap_protobuf", "foxglove", "rosbags", "pyarrow", "imageio_ffmpeg",
    "websockets",
]  # fmt: skip


def _commands(path: Path, command: str) -> list[list[str]]:
    """The ``formctl <command> …`` of the code blocks and inline code of ``path``, as tokens,
    ``# comments`` cut (a block's lines joined at a trailing backslash)."""
    pieces = path.read_text(encoding="utf-8").split("```")
    code = []
    for i, piece in enumerate(pieces):
        if i % 2:  # a fenced block: its lines
            code += piece.replace("\\\n", " ").splitlines()
        else:  # prose: its inline code, which may run over a line break
            code += re.findall(r"`([^`]+)`", piece)
    found = []
    for text in code:
        for m in re.finditer(rf"formctl {command}\b[^#]*", text):
            found.append([t for t in shlex.split(m.group(0)) if t != "&"])  # `… &`: a job
    return found


def test_the_readme_emulate_and_drive_pair_drives_the_three_robots(tmp_path):
    """As written, with the ports moved to free ones and 2 s instead of 20 s."""
    (emulate,) = [c for c in _commands(README, "emulate") if "--listen" in c]
    (drive,) = [c for c in _commands(README, "drive") if "--duration" in c]
    base = free_tcp_ports(3)

    def moved(tokens: list[str]) -> list[str]:
        return [re.sub(r":(777\d)$", lambda m: f":{base + int(m[1]) - 7777}", t) for t in tokens]

    emu = subprocess.Popen(
        [sys.executable, "-m", "formctl", *moved(emulate)[1:], "--duration", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
    )
    try:
        assert emu.stdout is not None
        for i in range(3):
            assert emu.stdout.readline().strip() == f"robot {i}: socket://127.0.0.1:{base + i}"
        args = moved(drive)[1:]
        args[args.index("--duration") + 1] = "2"
        result = CliRunner().invoke(app, [*args, "--out", str(tmp_path), "--no-plots"])
    finally:
        emu.kill()
        emu.communicate()
    assert result.exit_code == 0, result.output
    (folder,) = (tmp_path / "column3").iterdir()
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["robots"]["ticks"] == 40  # 2 s at drive's 20 Hz
    assert len(summary["robots"]["links"]) == 3


def test_every_drive_example_gives_one_port_per_robot():
    """Without a scenario, drive runs column3's 3 robots: 3 ports, or --robots N and N ports."""
    checked = 0
    for doc in DOCS:
        for tokens in _commands(doc, "drive"):
            ports = sum(t in ("-p", "--port") for t in tokens)
            positional = [t for i, t in enumerate(tokens[2:], 2) if not t.startswith("-")
                          and not tokens[i - 1].startswith("-")]  # fmt: skip
            if ports == 0 or positional:  # the scenario's ports, or a scenario of its own
                continue
            robots = 3
            for flag in ("-n", "--robots"):
                if flag in tokens:
                    robots = int(tokens[tokens.index(flag) + 1])
            assert ports == robots, f"{doc.name}: {shlex.join(tokens)}"
            checked += 1
    assert checked >= 4


def test_the_suite_collects_without_the_optional_extras():
    blocker = (
        "import sys, pytest\n"
        f"BLOCK = {set(EXTRA_MODULES)!r}\n"
        "class Blocker:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in BLOCK:\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, Blocker())\n"
        "sys.exit(pytest.main(['--collect-only', '-q', '-p', 'no:cacheprovider', 'tests']))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", blocker], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stdout[-3000:]
    assert "error" not in run.stdout.lower()


def test_pyproject_names_authors_classifiers_and_an_all_extra():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert project["authors"] and all(a.get("name") for a in project["authors"])
    lowest = re.fullmatch(r">=(3\.\d+)", project["requires-python"])
    assert lowest is not None
    assert f"Programming Language :: Python :: {lowest[1]}" in project["classifiers"]
    assert not any(c.startswith("License ::") for c in project["classifiers"])  # PEP 639
    extras = project["optional-dependencies"]
    (everything,) = extras["all"]
    named = re.fullmatch(r"formctl\[([a-z,]+)\]", everything)
    assert named is not None
    assert set(named[1].split(",")) == set(extras) - {"all", "dev"}
