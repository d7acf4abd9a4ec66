"""Shell completion of option values: scenario names and files, ``--set`` field paths of the
scenario model, and the words of ``--format``, ``--backend``, ``--figures``, ``--laws``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from formctl import builtin
from formctl.cli import app, complete
from formctl.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]


def values(pairs) -> list[str]:
    return [v for v, _ in pairs]


def test_scenarios_are_the_built_in_names_then_the_files_here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "lab.yaml").write_text("name: lab\n")
    (tmp_path / "col-mine.yaml").write_text("name: mine\n")
    (tmp_path / "notes.txt").write_text("")
    assert values(complete.scenarios("")) == [
        *builtin.names(),
        "col-mine.yaml",
        str(Path("scenarios", "lab.yaml")),
    ]
    assert values(complete.scenarios("co")) == ["column3", "col-mine.yaml"]
    assert values(complete.scenarios("scenarios/")) == [str(Path("scenarios", "lab.yaml"))]


def test_set_keys_are_the_scenario_fields_each_a_valid_override():
    keys = values(complete.set_keys("controller."))
    assert "controller.mu=" in keys and "controller.differentiator.tau=" in keys
    assert all(k.startswith("controller.") and k.endswith("=") for k in keys)
    every = values(complete.set_keys(""))
    top = {k.split(".")[0].rstrip("=") for k in every}
    assert top == set(Scenario.model_fields)
    assert "robots=" in every and not any(k.startswith("robots.") for k in every)
    assert complete.set_keys("controller.mu=0") == []  # the value is the user's
    # a leaf completed is a field `--set` accepts: set it to its own default
    base = load_scenario(builtin.builtin("column3"), [])
    for key in ("controller.mu=", "time.dt=", "physics.enabled=", "sensing.noise_xy="):
        section, field = key[:-1].split(".")
        value = getattr(getattr(base, section), field)
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        again = load_scenario(builtin.builtin("column3"), [f"{key}{text}"])
        assert getattr(getattr(again, section), field) == value


def test_fixed_words_match_what_the_commands_accept():
    from formctl.controller import LAWS
    from formctl.experiments.run import BACKENDS
    from formctl.results.export.write import FORMATS
    from formctl.results.store import FIGURE_FORMATS

    assert set(complete.EXPORT_FORMATS) == set(FORMATS)
    assert set(complete.BACKENDS) == set(BACKENDS)
    assert set(complete.FIGURE_FORMATS) == set(FIGURE_FORMATS)
    assert set(complete.LAWS) == set(LAWS)
    assert values(complete.choices(complete.EXPORT_FORMATS)("r")) == ["rosbag2"]
    figures = complete.comma_list(complete.FIGURE_FORMATS)
    assert values(figures("")) == ["png", "pdf", "svg"]
    assert values(figures("png,")) == ["png,pdf", "png,svg"]  # each format once
    assert values(figures("png,s")) == ["png,svg"]
    assert values(complete.metrics("path_deviation_m")) == ["path_deviation_max_m"]


def _request(words: str) -> dict[str, str]:
    """The environment of bash's completion request for the command line ``words``."""
    cword = str(len(words.split(" ")) - 1)
    return {"_FORMCTL_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": cword}


def test_the_shell_gets_them_through_the_commands_options(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    def ask(words: str) -> list[str]:
        done = CliRunner().invoke(app, [], env=_request(words), prog_name="formctl")
        assert done.exit_code == 0, done.output
        return done.stdout.split()

    assert ask("formctl run --set controller.m") == ["controller.mu="]
    assert ask("formctl export RUN --format p") == ["parquet"]
    assert ask("formctl sweep --scenario poly") == ["polyline3"]
    assert ask("formctl report --format ") == ["html", "md", "both"]  # an Enum: typer's own


def test_the_console_script_answers_the_shells_request_for_an_options_values(tmp_path):
    """A fresh `formctl` process loads the command's module to complete its option."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), **_request("formctl export RUN --format p")}
    formctl = str(Path(sys.executable).parent / "formctl")
    done = subprocess.run([formctl], env=env, cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["parquet"]
