"""The docs stay true to the code and to themselves.

* The reference pages (docs/reference/scenario.md, metrics.md, commands.md) are exactly what
  ``tools/reference.py`` writes from the scenario model, `METRICS` and the CLI: a field, metric
  or option changed without ``make docs`` fails here.
* Every relative link of README.md and docs/**/*.md reaches a file, and its ``#anchor`` a
  heading (GitHub's slug) or an ``id`` in that file.
* Every ``formctl`` command the README and the docs show names a command and options the CLI has.
* No line of the README or the docs narrates development (issue numbers, sessions, "previously").
"""

from __future__ import annotations

import importlib.util
import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"!?\[(?:[^\]]|\][^(])*?\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
_SES, _ISS = "ses" + "sion", "iss" + "ue"  # spelt apart so that this file passes the check
HISTORY = re.compile(
    rf"\b({_ISS} #?\d+|previously|formerly|(this|the|previous|next|last) {_SES}"
    rf"|{_SES}s? before|no longer|before this|used to be)\b|(?<![\w&/=])#\d{{2,}}\b",
    re.IGNORECASE,
)


def _reference_module():
    path = ROOT / "tools" / "reference.py"
    spec = importlib.util.spec_from_file_location("formctl_docs_reference", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _prose(text: str) -> str:
    """``text`` with fenced code blocks and inline code blanked (lines kept, for line numbers)."""
    out = []
    fenced = False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
            out.append("")
            continue
        out.append("" if fenced else re.sub(r"`[^`]*`", "``", line))
    return "\n".join(out)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = path.read_text(encoding="utf-8")
    found: set[str] = set(re.findall(r"""\bid=["']([^"']+)["']""", text))
    seen: dict[str, int] = {}
    fenced = False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m and not fenced:
            slug = _slug(m.group(1))
            n = seen.get(slug, 0)
            found.add(slug if n == 0 else f"{slug}-{n}")
            seen[slug] = n + 1
    return found


@pytest.mark.parametrize("page", ["scenario.md", "metrics.md", "commands.md"])
def test_the_reference_is_what_the_code_gives(page):
    reference = _reference_module()
    text = reference.PAGES[page]()
    checked_in = (ROOT / "docs" / "reference" / page).read_text(encoding="utf-8")
    assert checked_in == text, f"docs/reference/{page} differs from the code: run `make docs`"


def test_the_reference_does_not_depend_on_the_terminal(monkeypatch):
    """A narrow terminal wraps click's usage lines; the page is the same at any width."""
    reference = _reference_module()
    wide = reference.commands_page()
    monkeypatch.setenv("COLUMNS", "40")
    assert reference.commands_page() == wide


def test_the_reference_names_every_field_metric_and_command():
    """The generator covers the code: each scenario section, metric key and command appears."""
    from formctl.cli import COMMANDS
    from formctl.results.schema import METRICS
    from formctl.scenario import Scenario

    reference = _reference_module()
    scenario, metrics, commands = (reference.PAGES[p]() for p in reference.PAGES)
    for field in Scenario.model_fields:
        assert f"| `{field}` |" in scenario, field
    assert "| `controller.mu` | number | `0.05` |" in scenario
    for m in METRICS:
        assert f"| `{m.key}` |" in metrics, m.key
    for name, _, _ in COMMANDS:
        assert f"## `formctl {name}`" in commands, name
    assert "`-s, --set FIELD=VALUE`" in commands


def test_the_link_check_finds_a_broken_link_and_anchor(tmp_path):
    (tmp_path / "a.md").write_text("# Top\n\n## A `code` heading, too\n\n[x](b.md) [y](#nope)\n")
    assert _anchors(tmp_path / "a.md") == {"top", "a-code-heading-too"}
    assert [m.group(1) for m in LINK.finditer("see [x](b.md#c) and ![i](img/p.png)")] == [
        "b.md#c",
        "img/p.png",
    ]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(doc):
    broken = []
    for m in LINK.finditer(_prose(doc.read_text(encoding="utf-8"))):
        target = m.group(1)
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:, …
            continue
        file_part, _, anchor = target.partition("#")
        path = (doc.parent / file_part).resolve() if file_part else doc
        if not path.exists():
            broken.append(f"{target}: no such file")
        elif anchor and path.suffix == ".md" and anchor not in _anchors(path):
            broken.append(f"{target}: no heading or id #{anchor}")
    assert not broken, f"{doc.relative_to(ROOT)}: " + "; ".join(broken)


def test_the_history_check_catches_narration():
    for line in (f"Fixed in {_ISS} 23.", f"as this {_SES} measured", "see #26", "no longer reads"):
        assert HISTORY.search(line), line
    for line in ("colour #1f77b4", "the robots' positions", "[m](#metrics)", "used to judge"):
        assert not HISTORY.search(line), line


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_line_narrates_development(doc):
    found = [
        f"{doc.relative_to(ROOT)}:{i}: {line.strip()[:80]}"
        for i, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1)
        if HISTORY.search(line)
    ]
    assert not found, "\n".join(found)


def test_the_readme_fits_a_newcomer():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250
    text = "\n".join(lines)
    assert "make run" in text and "make test" in text


def _doc_commands(path: Path) -> list[tuple[int, list[str]]]:
    """(line, tokens) of each ``formctl …`` in the code blocks and inline code of ``path``: a
    block's lines joined at a trailing backslash, cut at ``#``, ``|``, ``&&``, ``;`` and ``&``."""
    found = []
    fenced = False
    lines = path.read_text(encoding="utf-8").replace("\\\n", " ").splitlines()
    for number, line in enumerate(lines, 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        pieces = [line] if fenced else re.findall(r"`([^`]+)`", line)
        for piece in pieces:
            for m in re.finditer(r"(?:^|[\s(;&|$])formctl ([^#|;&`)]*)", piece):
                try:
                    tokens = shlex.split(m.group(1))
                except ValueError:
                    continue
                if tokens:
                    found.append((number, tokens))
    return found


def _options_of() -> dict[tuple[str, ...], set[str] | None]:
    """Command path → its options (None: a group whose sub-commands are the next word)."""
    reference = _reference_module()
    group, ctx = reference._click_root()
    table: dict[tuple[str, ...], set[str] | None] = {}

    def walk(command, path, parent):
        sub = command.make_context(path[-1], [], parent=parent, resilient_parsing=True)
        opts = {o for p in command.params for o in (*p.opts, *p.secondary_opts)}
        table[tuple(path)] = opts | {"--help"}
        for name in getattr(command, "list_commands", lambda _: [])(sub):
            walk(command.get_command(sub, name), [*path, name], sub)

    from formctl.cli import COMMANDS

    for name, _, _ in COMMANDS:
        walk(group.get_command(ctx, name), [name], ctx)
    table[()] = {o for p in group.params for o in (*p.opts, *p.secondary_opts)} | {"--help"}
    return table


def test_every_documented_command_and_option_exists():
    """Each ``formctl`` command the README and the docs show names a command and options the CLI
    has (the generated commands page is the CLI itself)."""
    table = _options_of()
    wrong = []
    checked = 0
    for doc in DOCS:
        if doc.name == "commands.md":
            continue
        for number, tokens in _doc_commands(doc):
            path: tuple[str, ...] = ()
            for t in tokens:
                if (*path, t) in table:
                    path = (*path, t)
                elif not t.startswith("-"):
                    break
            if not re.fullmatch(r"-.*|[a-z][a-z-]*", tokens[0]):  # `formctl …`, a placeholder
                continue
            if not path and not tokens[0].startswith("-"):
                wrong.append(
                    f"{doc.relative_to(ROOT)}:{number}: formctl {tokens[0]}: no such command"
                )
                continue
            named = {t.split("=")[0] for t in tokens if re.match(r"--?[A-Za-z]", t)}
            missing = sorted(named - (table[path] or set()))
            if missing:
                wrong.append(
                    f"{doc.relative_to(ROOT)}:{number}: formctl {' '.join(path)}: {missing}"
                )
            checked += 1
    assert checked > 100
    assert not wrong, "\n".join(wrong)


def test_the_command_check_reads_blocks_and_inline_code(tmp_path):
    doc = tmp_path / "a.md"
    doc.write_text(
        "Run `formctl run column3 --nope`.\n\n"
        "```sh\nformctl sweep mu \\\n  --workers 2  # two\n```\n"
    )
    assert _doc_commands(doc) == [
        (1, ["run", "column3", "--nope"]),
        (4, ["sweep", "mu", "--workers", "2"]),
    ]
    table = _options_of()
    assert "--nope" not in table[("run",)] and "--workers" in table[("sweep",)]
