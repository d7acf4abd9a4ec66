"""Input to run/validate: bounded YAML, physical ranges, strict types, one line, exit 2.

Each test names the case of the issue's "Why" it reproduces. The alias bomb and the huge files
run in a subprocess under RLIMIT_AS (1.5 GiB) and a timeout.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app
from formctl.errors import FormctlError, ScenarioError
from formctl.loop import budget
from formctl.scenario import load_scenario
from formctl.scenario.reader import MAX_DEPTH, MAX_NODES, load_bounded

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
runner = CliRunner()
LIMIT = int(1.5 * 2**30)  # address space of the hostile-input subprocesses [bytes]

#: "billion laughs": 9 levels of 9 aliases expand to 9^9 ≈ 3.9e8 strings (24 GB in the issue).
BOMB = "\n".join(
    [
        'a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]',
        *(
            f"{c}: &{c} [{','.join([f'*{p}'] * 9)}]"
            for p, c in zip("abcdefgh", "bcdefghi", strict=True)
        ),
    ]
)


def one_error(res, *fragments):
    """Exit 2, exactly one stderr line, holding every fragment; no traceback."""
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: ")
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


def limited(code: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    """Run ``code`` in a fresh interpreter under RLIMIT_AS = `LIMIT`."""

    def cap() -> None:  # pragma: no cover - runs in the child
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=cap,
        cwd=ROOT,
    )


# ---------------------------------------------------------------------------------------------
# Why 2: the alias bomb


def test_alias_bomb_is_refused_before_any_walk_under_a_memory_limit(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB + "\nunknown_key: *i\n")
    assert len(BOMB) < 600
    code = f"""
import resource, sys
from typer.testing import CliRunner
from formctl.cli import app
for cmd in ("validate", "run"):
    res = CliRunner().invoke(app, [cmd, {str(path)!r}, "--out", {str(tmp_path / "r")!r}]
                             if cmd == "run" else [cmd, {str(path)!r}])
    print(res.exit_code, res.stderr.strip().replace(chr(10), " | "))
print("rss", open("/proc/self/status").read().split("VmHWM:")[1].split()[0])
"""
    proc = limited(code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout.splitlines()
    for line in out[:2]:
        assert line.startswith("2 error: ") and " | " not in line, line
        assert f"aliases expand to more than {MAX_NODES:,} YAML nodes" in line
        assert "bomb.yaml:" in line
    rss_kb = int(out[2].split()[1])
    assert rss_kb < 600_000, rss_kb  # the CLI's own imports are ~300 MB; no expansion
    assert not (tmp_path / "r").exists()


def test_small_aliases_still_work_and_recursive_ones_are_refused():
    text = "d: &h {amplitude: 0.01, frequency: 0.1}\n"
    data, _, _ = load_bounded(text + "e: [*h, *h]\n", "x.yaml")
    assert data["e"][1] == {"amplitude": 0.01, "frequency": 0.1}
    with pytest.raises(ScenarioError, match=r"x.yaml:1: an alias refers to its own anchor"):
        load_bounded("a: &a [1, *a]\n", "x.yaml")
    chain = "a0: &a0 [1]\n" + "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 60))
    with pytest.raises(ScenarioError, match=f"aliases nest deeper than {MAX_DEPTH} levels"):
        load_bounded(chain, "x.yaml")


# ---------------------------------------------------------------------------------------------
# Why 3 and 4: sizes without bound, NaN, infinity, denormals


@pytest.mark.parametrize(
    "assignment,fragment",
    [
        ("robots.999999999.initial=[0,0,0]", "index 999999999 is beyond the last allowed"),
        ("time.duration=1e9", "time.duration: Input should be less than or equal to 21600"),
        ("time.dt=1e-9", "time.dt: Input should be greater than or equal to 0.00001"),
        ("trajectory.length=1e9", "trajectory.length: Input should be less than or equal to 200"),
        ("formation.spacing=1e6", "formation.spacing: Input should be less than or equal to 10"),
        (
            "formation.robots=1000",
            "column3.yaml:25: formation.spacing: the formation reaches 199.8 m",
        ),
        ("trajectory.amplitude=.nan", "trajectory.amplitude: Input should be a finite number"),
        ("trajectory.amplitude=.inf", "trajectory.amplitude: Input should be a finite number"),
        ("time.duration=.nan", "time.duration: Input should be a finite number"),
        ("formation.spacing=.inf", "formation.spacing: Input should be a finite number"),
        ("time.dt=1e-320", "time.dt: Input should be greater than or equal to 0.00001"),
        ("trajectory.length=1e-320", "trajectory.length: Input should be greater than or equal"),
        ("sensing.rate=1e-320", "sensing.rate: Input should be greater than or equal to 0.001"),
        ("trajectory.wavelength=1e-320", "trajectory.wavelength: Input should be greater"),
        ("controller.mu=1e-320", "controller.mu: 9.99989e-321 s is below the smallest allowed"),
        (
            "controller.differentiator.tau=1e-320",
            "controller.differentiator.tau: Input should be greater",
        ),
        (
            "trajectory.amplitude=100",
            "column3.yaml:19: trajectory.length: the path is up to 1885 m",
        ),
    ],
)
def test_sizes_and_non_finite_values_are_refused(tmp_path, assignment, fragment):
    out = tmp_path / "r"
    res = runner.invoke(app, ["run", str(COLUMN3), "--set", assignment, "--out", str(out)])
    where = "" if "column3.yaml:" in fragment else f"--set {assignment}: "  # cross-field rules
    one_error(res, where + fragment)
    assert not out.exists()


@pytest.mark.parametrize(
    "text,field",
    [
        (
            "formation: {kind: custom, robots: 2, offsets: [[.nan, 0]]}\n",
            "formation.offsets.0.0",
        ),
        (
            "trajectory: {kind: polyline, points: [[0, 0], [.inf, 1]]}\n",
            "trajectory.points.1.0",
        ),
        (
            "trajectory: {kind: spline, points: [[0, 0], [1, .nan], [2, 0]]}\n",
            "trajectory.points.1.1",
        ),
    ],
)
def test_non_finite_points_and_offsets_name_the_item(tmp_path, text, field):
    path = tmp_path / "x.yaml"
    path.write_text("name: x\n" + text)
    one_error(runner.invoke(app, ["validate", str(path)]), "x.yaml:2:", field, "finite number")


def test_run_memory_estimate_needs_yes(tmp_path, monkeypatch):
    """ticks × robots × variants: 6 h at 10 ms × 3 robots × 2 variants × 600 B ≈ 7.8 GB needs
    --yes; at 0.1 ms (778 GB) it is refused even with --yes on a 16 GB machine."""
    monkeypatch.setattr(budget, "ceiling", lambda: 16_000_000_000)
    args = ["run", str(COLUMN3), "--out", str(tmp_path / "r"), "--set", "time.duration=21600"]
    line = one_error(runner.invoke(app, args), "2,160,000 ticks × 3 robots × 2 variants")
    assert "needs about 7.78 GB of memory, over the 2 GB limit" in line and "--yes" in line
    res = runner.invoke(app, [*args, "--set", "time.dt=1e-4", "--yes"])
    one_error(res, "needs about 778 GB of memory; this machine has 16 GB")
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------------------------------
# Why 5: unreadable scenario files


def test_unreadable_files_are_one_line(tmp_path):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: x\ndescription: caf\xe9\n")
    one_error(runner.invoke(app, ["validate", str(bad)]), "latin1.yaml:2: not UTF-8 text")
    deep = tmp_path / "deep.yaml"
    deep.write_text("a: " + "[" * 5000 + "]" * 5000 + "\n")
    one_error(runner.invoke(app, ["validate", str(deep)]), "deep.yaml:1: nested deeper than 20")
    deep.write_text("".join("  " * i + f"k{i}:\n" for i in range(300)) + "  " * 300 + "v: 1\n")
    one_error(runner.invoke(app, ["validate", str(deep)]), "nested deeper than 20 levels")
    folder = tmp_path / "dir.yaml"
    folder.mkdir()
    one_error(runner.invoke(app, ["validate", str(folder)]), "is a folder")
    locked = tmp_path / "locked.yaml"
    locked.write_text("name: x\n")
    locked.chmod(0)
    try:
        if not locked.open("rb").readable():  # pragma: no cover - root reads anything
            pass
    except PermissionError:
        one_error(runner.invoke(app, ["validate", str(locked)]), "cannot read it")
    finally:
        locked.chmod(0o644)
    nul = tmp_path / "nul.yaml"
    nul.write_text("name: x\nseed: 1\x00\n")
    one_error(runner.invoke(app, ["validate", str(nul)]), "nul.yaml:2: malformed YAML")


def test_dev_zero_and_a_huge_file_are_refused_under_a_memory_limit(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("a: [" + "1," * 600_000 + "1]\n")
    code = f"""
from typer.testing import CliRunner
from formctl.cli import app
for f in ("/dev/zero", {str(big)!r}):
    res = CliRunner().invoke(app, ["validate", f])
    print(res.exit_code, res.stderr.strip())
"""
    proc = limited(code)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines == [
        "2 error: /dev/zero: larger than 1 MiB; not a scenario file",
        f"2 error: {big}: larger than 1 MiB; not a scenario file",
    ]
    with pytest.raises(ScenarioError, match=f"more than {MAX_NODES:,} YAML nodes"):
        load_bounded("[" + "1," * MAX_NODES + "1]", "x.yaml")


# ---------------------------------------------------------------------------------------------
# Why 8: silent acceptance


@pytest.mark.parametrize(
    "text,what",
    [
        ("", "is empty"),
        ("\n\n   \n", "is empty"),
        ("# just a comment\n\n# another\n", "holds only comments"),
        ("---\n...\n", "holds no sections"),
        ("~\n", "holds no sections"),
    ],
)
def test_empty_documents_are_errors_naming_the_file(tmp_path, text, what):
    path = tmp_path / "e.yaml"
    path.write_text(text)
    out = tmp_path / "r"
    res = runner.invoke(app, ["run", str(path), "--out", str(out)])
    one_error(res, f"{path}:1: the file {what}")
    assert not out.exists()
    res = runner.invoke(app, ["run", "/dev/null", "--out", str(out)])
    one_error(res, "/dev/null:1: the file is empty")
    assert not out.exists()


def test_duplicate_keys_name_both_lines(tmp_path):
    text = COLUMN3.read_text()
    lines = text.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("  mu: "))
    lines.insert(at + 1, "  mu: 0.2")
    path = tmp_path / "dup.yaml"
    path.write_text("\n".join(lines) + "\n")
    one_error(
        runner.invoke(app, ["validate", str(path)]),
        f"dup.yaml:{at + 2}: controller.mu: duplicate key (first at line {at + 1})",
    )
    path.write_text("name: a\nseed: 1\nname: b\n")
    one_error(runner.invoke(app, ["validate", str(path)]), "dup.yaml:3: name: duplicate key")
    path.write_text("name: a\n? [1, 2]\n: x\n")
    one_error(runner.invoke(app, ["validate", str(path)]), "a key must be a plain name")


@pytest.mark.parametrize(
    "assignment,fragment",
    [
        ("controller.mu=true", "controller.mu: Input should be a valid number"),
        ("time.dt=yes", "time.dt: Input should be a valid number"),
        ("time.duration='60'", "time.duration: Input should be a valid number"),
        ("formation.robots=3.5", "formation.robots: Input should be a valid integer"),
        ("formation.robots=false", "formation.robots: Input should be a valid integer"),
        ("controller.adaptive=1", "controller.adaptive: Input should be a valid boolean"),
    ],
)
def test_types_are_strict(assignment, fragment):
    res = runner.invoke(app, ["validate", str(COLUMN3), "--set", assignment])
    one_error(res, f"--set {assignment}: {fragment}")


def test_json_output_is_standard_json(tmp_path):
    res = runner.invoke(
        app,
        ["run", str(COLUMN3), "--set", "time.duration=4", "--set", "time.settle=2"]
        + ["--set", "controller.mu=0.001", "--no-plots", "--json", "--out", str(tmp_path)],
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout, parse_constant=lambda c: pytest.fail(f"non-standard {c}"))
    assert doc["variants"]["adaptive"]["diverged"] is True  # mu too small: metrics are null
    res = runner.invoke(app, ["schema"])
    json.loads(res.stdout, parse_constant=lambda c: pytest.fail(f"non-standard {c}"))


# ---------------------------------------------------------------------------------------------
# Why 9: the example of docs/reference/files.md, odd field names, where a malformed file went wrong


def test_readme_example_creates_the_robots_list(tmp_path):
    s = load_scenario(COLUMN3, ["robots.0.initial=[0,0.05,0]"])
    assert s.robots[0].initial == (0.0, 0.05, 0.0) and len(s.robots) == 1
    s = load_scenario(COLUMN3, ["robots.2.axle=0.06"])
    assert [r.axle for r in s.robots] == [0.053, 0.053, 0.06]
    one_error(
        runner.invoke(app, ["validate", str(COLUMN3), "--set", "robots.3.axle=0.06"]),
        "robots: 4 entries for 3 robots",
    )


def test_non_ascii_digits_are_field_names_not_indices():
    res = runner.invoke(app, ["validate", str(COLUMN3), "--set", "robots.²=1"])
    one_error(res, "--set robots.²=1: robots: Input should be a valid array")
    res = runner.invoke(app, ["validate", str(COLUMN3), "--set", "controller.²=1"])
    one_error(res, "--set controller.²=1: controller.²: unknown field")


def test_malformed_yaml_names_where_the_bracket_opened(tmp_path):
    text = COLUMN3.read_text().replace("  mu: 0.05 ", "  mu: [0.05 ", 1)
    opened = text[: text.index("  mu: [0.05")].count("\n") + 1
    path = tmp_path / "x.yaml"
    path.write_text(text)
    line = one_error(runner.invoke(app, ["validate", str(path)]), "malformed YAML")
    assert f"started at line {opened})" in line
    gave_up = int(line.split("x.yaml:")[1].split(":")[0])
    assert gave_up > opened


def test_library_raises_only_formctl_errors(tmp_path):
    path = tmp_path / "x.yaml"
    for text in ("a: !!python/object:os.system ls\n", "a: !!binary AAAA\nb: 2001-12-14\n"):
        path.write_text(text)
        with pytest.raises(FormctlError):
            load_scenario(path)
