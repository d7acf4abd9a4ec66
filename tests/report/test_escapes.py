"""Text formctl did not write reaches no terminal and no report raw: a results folder named with
an OSC 52 clipboard write or a screen clear, a scenario description with an ESC colour sequence
and a right-to-left override. `formctl report` prints them as visible escapes (``\\x1b[2J``),
and report.md and index.html hold them escaped, not as control characters."""

from __future__ import annotations

import json
import re
import shutil

import yaml

from .folders import fresh_run
from .test_hostile import _report

#: Every character a terminal or a viewer may act on: C0 controls but newline, DEL, C1
#: controls, the bidirectional overrides and isolates.
RAW = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2066-\u2069]")
CLIP = "clip\x1b]52;c;aGVsbG8=\x07"
WIPE = "wipe\x1b[2J\x1b[H"
DESCRIPTION = "bell\x07 \x1b[31mred\x1b[0m \u202eevil"


def test_hostile_names_and_descriptions_are_escaped_on_screen_and_in_reports(tmp_path):
    root = tmp_path / "results"
    root.mkdir()
    run = fresh_run(root, "--no-plots")
    hostile = root / CLIP / WIPE
    shutil.copytree(run, hostile)
    for name in ("scenario.yaml", "summary.json"):
        path = hostile / name
        data = (
            yaml.safe_load(path.read_text())
            if name.endswith("yaml")
            else json.loads(path.read_text())
        )
        data["description"] = DESCRIPTION
        path.write_text(yaml.safe_dump(data) if name.endswith("yaml") else json.dumps(data))
    out = tmp_path / "report"
    res = _report(str(root), "--out", str(out), "--no-regenerate")
    assert res.returncode == 0, res.stderr
    assert not RAW.search(res.stdout + res.stderr), repr(res.stdout + res.stderr)
    assert "clip\\x1b]52" in "".join(res.stdout.split())  # shown, escaped (the table may wrap)
    md = (out / "report.md").read_text(encoding="utf-8")
    page = (out / "index.html").read_text(encoding="utf-8")
    for text in (md, page):
        assert not RAW.search(text), RAW.findall(text)[:5]
        assert "bell\\x07 \\x1b" in text and "\\u202eevil" in text  # Markdown adds \\ before [
        assert "clip\\x1b" in text and "wipe\\x1b" in text
