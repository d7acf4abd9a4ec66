"""First contact: the command table, start-up imports, help, --version, python -m, completion,
built-in scenarios by name, `formctl init`, `validate` of many files, the compile notice."""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

import formctl
from formctl import builtin
from formctl.cli import COMMANDS, app
from formctl.cli.common import app as typer_app
from formctl.cli.examples import EXAMPLES

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()
HEAVY = ("numpy", "pandas", "numba", "matplotlib", "serial", "scipy")
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def cli(*args: object, **kw):
    return runner.invoke(app, [str(a) for a in args], **kw)


@pytest.fixture(scope="module")
def help_of():
    """``help_of("track markers")``: that command's ``--help`` output (exit code 0), rendered
    once for the tests that read it."""
    texts: dict[str, str] = {}

    def text(name: str) -> str:
        if name not in texts:
            res = cli(*name.split(), "--help")
            assert res.exit_code == 0, res.output
            texts[name] = res.stdout
        return texts[name]

    return text


def test_every_command_in_the_table_is_registered_by_its_module_and_no_other(help_of):
    for _, module, _ in COMMANDS:
        importlib.import_module(module)
    registered = {
        (c.name or c.callback.__name__).replace("_", "-")
        for c in typer_app.registered_commands
        if c.callback is not None
    } | {g.name for g in typer_app.registered_groups}
    assert registered == {name for name, _, _ in COMMANDS}
    for name, _, _ in COMMANDS:  # and each one answers its --help
        assert f"formctl {name}" in help_of(name)


@pytest.mark.parametrize("name", [n for n, _, _ in COMMANDS])
def test_every_command_has_two_or_three_examples_whose_options_exist(name, help_of):
    rows = EXAMPLES[name]
    assert 2 <= len(rows) <= 3
    help_text = help_of(name)
    assert "Examples:" in help_text
    for line, _ in rows:
        words = line.split()
        at = words.index("formctl")
        assert words[at + 1] == name, line
        for w in words[at + 2 :]:
            if w.startswith("-") and w not in ("-", "--"):
                assert w.split("=")[0] in help_text, f"{line}: {w} is no option of {name}"
        assert line in help_text


@pytest.mark.parametrize(
    "name",
    ["run", "validate", "sweep", "report", "drive", "track", "track markers", "track board",
     "track calibrate", "track check"],
)  # fmt: skip
def test_placeholders_are_words_not_python_types(name, help_of):
    text = help_of(name)
    assert not re.search(r"<(list\[|int>|float>|str>|path>|bool>)", text), f"{name}: {text}"
    assert re.search(r" (PATH|N|NUMBER|TEXT|FILE|SCENARIO)\b", text), f"{name}: {text}"


def test_placeholders_name_the_fields(help_of):
    assert "FIELD=VALUE" in help_of("run")
    assert "SCENARIO" in help_of("validate")


def _modules_after(*argv: str) -> tuple[int, list[str]]:
    """Run ``formctl argv`` in a fresh interpreter; exit code and the heavy modules loaded
    (listed by an exit handler: `main` ends the process itself)."""
    code = (
        "import atexit, sys\nfrom formctl.cli import main\n"
        "def heavy():\n"
        f"    found = sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))\n"
        "    print('HEAVY', ','.join(found), file=sys.stderr)\n"
        "atexit.register(heavy)\nsys.argv = ['formctl', *sys.argv[1:]]\nmain()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, *argv], capture_output=True, text=True, env=ENV, cwd=ROOT
    )
    line = next(x for x in done.stderr.splitlines() if x.startswith("HEAVY"))
    return done.returncode, [m for m in line[6:].split(",") if m]


@pytest.mark.parametrize(
    "argv",
    [("--help",), ("validate", "column3"), ("schema",), ("--version",)],
)
def test_help_validate_and_schema_load_no_numerics(argv):
    code, heavy = _modules_after(*argv)
    assert code == 0 and heavy == []


def test_version_and_python_m():
    assert cli("--version").stdout.strip() == f"formctl {formctl.__version__}"
    done = subprocess.run(
        [sys.executable, "-m", "formctl", "--version"], capture_output=True, text=True, env=ENV
    )
    assert done.returncode == 0 and done.stdout.strip() == f"formctl {formctl.__version__}"


def test_shell_completion_is_on_and_completes_command_names():
    assert "--install-completion" in cli("--help").stdout
    env = {
        **ENV,
        "_FORMCTL_COMPLETE": "complete_bash",
        "COMP_WORDS": "formctl va",
        "COMP_CWORD": "1",
    }
    done = subprocess.run(
        [sys.executable, "-m", "formctl"], capture_output=True, text=True, env=env, cwd=ROOT
    )
    assert "validate" in done.stdout.split()


def test_a_mistyped_command_gets_a_did_you_mean():
    res = cli("valdate", "x.yaml")
    assert res.exit_code == 2 and "Did you mean 'validate'" in res.output
    # the suggestion is drawn from every command, not only from those this process ran before
    assert cli("evaluate", "--help").exit_code == 0
    res = cli("valdate", "x.yaml")
    assert res.exit_code == 2 and "Did you mean 'validate'" in res.output, res.output
    res = cli("zzzzzz")
    assert res.exit_code == 2 and "No such command 'zzzzzz'." in res.output
    assert "Did you mean" not in res.output


# --------------------------------------------------------------------------------------------
# built-in scenarios


def test_builtin_names_resolve_and_a_path_wins(tmp_path, monkeypatch):
    assert {"column3", "polyline3", "epuck3", "wedge5-spline"} <= set(builtin.names())
    assert builtin.resolve("column3") == builtin.BUILTIN_DIR / "column3.yaml"
    assert builtin.resolve("column3.yaml") == builtin.BUILTIN_DIR / "column3.yaml"
    monkeypatch.chdir(tmp_path)
    assert builtin.resolve(None) == builtin.BUILTIN_DIR / "column3.yaml"
    (tmp_path / "column3").write_text("name: mine\n")  # a file of that name wins
    assert builtin.resolve("column3") == Path("column3")
    res = cli("validate", "nosuch")
    assert res.exit_code == 2
    expected = "nosuch: no such file or built-in scenario (built-in scenarios: cargo3, column3"
    assert expected in res.stderr


def test_init_copies_the_builtins_with_comments_and_never_overwrites(tmp_path):
    res = cli("init", tmp_path / "lab")
    assert res.exit_code == 0, res.output
    for f in builtin.files():
        assert (tmp_path / "lab" / "scenarios" / f.name).read_bytes() == f.read_bytes()
    assert (tmp_path / "lab" / "results").is_dir()
    assert b"#" in (tmp_path / "lab" / "scenarios" / "column3.yaml").read_bytes()
    (tmp_path / "lab" / "scenarios" / "column3.yaml").write_text("edited")
    again = cli("init", tmp_path / "lab")
    assert again.exit_code == 2 and "column3.yaml" in again.stderr and "--force" in again.stderr
    assert (tmp_path / "lab" / "scenarios" / "column3.yaml").read_text() == "edited"
    assert cli("init", tmp_path / "lab", "--force").exit_code == 0
    assert (tmp_path / "lab" / "scenarios" / "column3.yaml").read_bytes() == (
        builtin.BUILTIN_DIR / "column3.yaml"
    ).read_bytes()


def test_the_project_copy_is_the_default_inside_a_project(tmp_path, monkeypatch):
    cli("init", tmp_path)
    monkeypatch.chdir(tmp_path)
    assert builtin.resolve(None) == Path("scenarios/column3.yaml")


# --------------------------------------------------------------------------------------------
# validate


def test_validate_reports_every_file_and_exits_2_if_any_is_bad(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller:\n  mu: -1\n")
    res = cli("validate", "column3", bad, tmp_path / "missing.yaml", "polyline3")
    assert res.exit_code == 2
    err = res.stderr
    assert "column3: ok — column3: 3 robots" in err and "polyline3: ok" in err
    assert f"{bad}:2" in err and "missing.yaml: no such file" in err
    assert "2 of 4 files ok" in err


def test_validate_with_no_argument_checks_the_scenario_run_would_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no project here: the built-in column3
    res = cli("validate")
    assert res.exit_code == 0, res.output
    assert res.stderr == f"{builtin.resolve(None)}: ok — column3: 3 robots, column, sinusoid, " \
        "60 s at dt=0.01 s, mu=0.05; |m_v| ≤ 0.035 m/s, |m_ω| ≤ 0.45 rad/s\n"  # fmt: skip
    cli("init", tmp_path)  # inside a project: its scenarios/column3.yaml, as `formctl run`
    (tmp_path / "scenarios" / "column3.yaml").write_text("controller:\n  mu: -1\n")
    res = cli("validate")
    assert res.exit_code == 2 and res.stderr.startswith("error: scenarios/column3.yaml:2"), (
        res.stderr
    )


def test_validate_json_gives_one_object_per_file(tmp_path):
    res = cli("validate", "column3", tmp_path / "missing.yaml", "--json")
    assert res.exit_code == 2
    doc = json.loads(res.stdout)
    assert [d["ok"] for d in doc] == [True, False]
    # eq. (2) bounds of column3's disturbance (docs/explanation/method.md): |m_v| ≤ 0.035 m/s
    assert doc[0]["scenario"]["robots"] == 3 and doc[0]["scenario"]["m_v_max"] == pytest.approx(
        0.035
    )
    assert "no such file" in doc[1]["errors"][0]


# --------------------------------------------------------------------------------------------
# the first compilation


def _fresh_kernel():
    """A function numba has never compiled (a new closure each call: no cache, no overload)."""
    from numba import njit

    k = 1 + len(_FRESH)
    _FRESH.append(k)
    return njit(lambda x: x * k + 1)


_FRESH: list[int] = []


def test_the_notice_comes_once_when_numba_compiles_and_never_on_compiled_code(capsys):
    from formctl.cli.common import COMPILE_NOTICE, compile_notice

    f, g = _fresh_kernel(), _fresh_kernel()
    with compile_notice():
        assert f(2.0) == f.py_func(2.0) and g(3) == g.py_func(3)  # two compilations, one line
    assert capsys.readouterr().err.splitlines() == [COMPILE_NOTICE]
    with compile_notice():
        f(2.0), g(3)  # compiled in this process already: nothing to announce
    assert capsys.readouterr().err == ""
    with compile_notice(False):  # `formctl run -q`
        _fresh_kernel()(1.0)
    assert capsys.readouterr().err == ""
    _fresh_kernel()(1.0)  # after the block: no listener left behind
    assert capsys.readouterr().err == ""


def test_run_announces_a_compilation_exactly_when_numba_compiles(tmp_path):
    from numba.core import event

    from formctl.cli.common import COMPILE_NOTICE

    args = ("run", "column3", "--no-plots", "--out", tmp_path, "--set", "time.duration=0.5",
            "--set", "time.settle=0.2", "--json")  # fmt: skip
    for _ in range(2):  # the first may compile (a cold cache), the second finds them loaded
        with event.install_recorder("numba:compile") as compiled:
            res = cli(*args)
        assert res.exit_code == 0, res.output
        said = [x for x in res.stderr.splitlines() if "compiling" in x]
        assert said == ([COMPILE_NOTICE] if compiled.buffer else [])
    assert not compiled.buffer and said == []


def test_the_lazy_group_holds_the_app_and_imports_no_command_helper():
    """`formctl.cli.lazy` defines the app the commands register on; it imports nothing of
    `formctl.cli.common` (which imports the app from it), not even inside a function."""
    import ast

    from formctl.cli import common, lazy

    tree = ast.parse(Path(lazy.__file__).read_text(encoding="utf-8"))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
        a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
    }
    assert "formctl.cli.common" not in imported
    assert common.app is lazy.app is typer_app
    assert isinstance(lazy.app.info.cls, type) and issubclass(lazy.app.info.cls, lazy.LazyGroup)


def test_compile_says_how_many_functions_numba_compiled():
    from numba.core import event

    from formctl.cli.common import COMPILE_NOTICE

    with event.install_recorder("numba:compile") as compiled:
        res = cli("compile")
    assert res.exit_code == 0, res.output
    n = sum(1 for _, ev in compiled.buffer if ev.is_start)
    said = res.stderr.splitlines()
    assert said == ([COMPILE_NOTICE, f"done: {n} functions compiled"] if n else
                    ["done: every kernel was compiled already"])  # fmt: skip
    res = cli("compile")  # everything is loaded in this process now
    assert res.stderr.splitlines() == ["done: every kernel was compiled already"]
