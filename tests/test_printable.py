"""`formctl.printable.printable` and the CLI's consoles: what a terminal would obey comes out
as a visible escape, everything a person reads (accents, CJK, emoji, newlines) as it was."""

from __future__ import annotations

import io

from rich.table import Table

from formctl.cli.common import SafeConsole, one_line
from formctl.printable import printable


def test_controls_become_escapes_and_readable_text_stays():
    assert printable("a\x1b]52;c;aGk=\x07b") == "a\\x1b]52;c;aGk=\\x07b"
    assert printable("\x1b[2J\x9b\x7f\u202e\u2028\x00") == "\\x1b[2J\\x9b\\x7f\\u202e\\u2028\\x00"
    assert printable("x\ud800y") == "x\\ud800y"  # a lone surrogate: not even writable as UTF-8
    text = "Déjà vu, 日本, 🤖, a\\b, [bold]\n\tindented"
    assert printable(text) is text
    assert printable("a\nb\tc", lines=False) == one_line("a\nb\tc") == "a\\nb\\tc"


def test_the_consoles_escape_print_arguments_table_cells_and_titles():
    buf = io.StringIO()
    console = SafeConsole(file=buf, highlight=False, soft_wrap=True, width=200)
    console.print("run \x1b[2J", markup=False)
    t = Table(title="t\x1b]0;pwned\x07")
    t.add_column("name")
    t.add_row("clip\x1b]52;c;aGk=\x07")
    console.print(t)
    shown = buf.getvalue()
    assert "\x1b" not in shown and "\x07" not in shown
    assert "run \\x1b[2J" in shown and "clip\\x1b]52;c;aGk=\\x07" in shown
    assert "t\\x1b]0;pwned\\x07" in shown
