"""Text from users and files made safe to show: control characters written out as escapes.

A folder name, a scenario description or a stream's label is text formctl did not write. Shown
raw, a terminal obeys the control sequences in it (``ESC]52;c;…BEL`` writes the clipboard,
``ESC[2J`` clears the screen, U+202E turns the rest of the line around) and a Markdown or HTML
report carries them on. `printable` is the one place that decides what is safe: every character
that `str.isprintable` accepts, the ASCII space, and (``lines=True``) newline and tab; everything
else — C0 and C1 controls, DEL, format, separator and unassigned characters, lone surrogates —
becomes its Python escape (``\\x1b``, ``\\u202e``), visible and harmless. Both consoles of the
CLI (`formctl.cli.common.SafeConsole`) and the report writers (`formctl.report.doc`) pass all
text through it.
"""

from __future__ import annotations

_KEPT_IN_LINES = frozenset("\n\t ")
_KEPT_IN_ONE_LINE = frozenset(" ")


def printable(text: str, lines: bool = True) -> str:
    """``text`` with every control, format or separator character replaced by its escape
    (``"\\x1b[2J"`` → ``"\\\\x1b[2J"``); ``lines``: newline and tab are kept, otherwise escaped
    too (one line). Text without such characters is returned as it is.

    Cost: one pass to collect the distinct characters, one `str.translate` when some must go
    (a 1 MB page: a few milliseconds)."""
    kept = _KEPT_IN_LINES if lines else _KEPT_IN_ONE_LINE
    bad = {c for c in set(text) if not (c.isprintable() or c in kept)}
    if not bad:
        return text
    return text.translate({ord(c): repr(c)[1:-1] for c in bad})
