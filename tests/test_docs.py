"""The docs stay true to the code and to themselves.

* The reference pages (docs/reference/scenario.md, metrics.md, commands.md) are exactly what
  ``tools/reference.py`` writes from the scenario model, `METRICS` and the CLI: a field, metric
  or option changed without ``make docs`` fails here.
* Every relative link of README.md and docs/**/*.md reaches a file, and its ``#anchor`` a
  heading (GitHub's slug) or an ``id`` in that file.
* No line of the README or the docs narrates development (issue numbers, sessions, "previously").
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"!?\[(?:[^\]]|\][^(])*?\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HISTORY = re.compile(
    r"\b(issue #?\d+|previously|formerly|this session|(the|previous|next|last) session"
    r"|sessions? before|no longer|before this|used to be)\b|(?<![\w&/=])#\d{2,}\b",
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
    for line in ("Fixed in issue 23.", "as this session measured", "see #26", "no longer reads"):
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
