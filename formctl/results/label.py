"""What a user calls a run: ``--name``, ``--tag`` (repeatable) and ``--note``.

They go into ``summary.json`` (``name``, ``tags``, ``note``), the name also into the folder's
name, slugged (`formctl.results.store.slug`: ``results/<scenario>/<stamp>-<name>/``), and the
report shows them beside the run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from formctl.errors import InputError

#: Longest name, tag and note [characters]: a name is read in a folder listing, a note is a line.
MAX_NAME = 120
MAX_NOTE = 2000


@dataclass(frozen=True)
class RunLabel:
    name: str | None = None
    tags: tuple[str, ...] = field(default_factory=tuple)
    note: str | None = None

    @classmethod
    def of(cls, name: str | None, tags: Sequence[str] | None, note: str | None) -> RunLabel | None:
        """The label of the options given (None when none is), each checked: an InputError
        naming the option for an empty or over-long text or one with control characters."""
        _check("--name", name, MAX_NAME)
        for tag in tags or ():
            _check("--tag", tag, MAX_NAME)
        _check("--note", note, MAX_NOTE)
        if name is None and not tags and note is None:
            return None
        return cls(name, tuple(dict.fromkeys(tags or ())), note)

    def fields(self) -> dict[str, Any]:
        """The ``summary.json`` fields of the label: those given."""
        out: dict[str, Any] = {}
        if self.name is not None:
            out["name"] = self.name
        if self.tags:
            out["tags"] = list(self.tags)
        if self.note is not None:
            out["note"] = self.note
        return out


def _check(option: str, text: str | None, longest: int) -> None:
    if text is None:
        return
    if not text.strip():
        raise InputError(f"{option}: empty")
    if len(text) > longest:
        raise InputError(f"{option}: {len(text)} characters, at most {longest}")
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise InputError(f"{option} {text!r}: control characters are not allowed")
