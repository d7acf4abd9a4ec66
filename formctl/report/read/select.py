"""Which folders a report shows: ``--since``, ``--last N``, ``--scenario NAME``, ``--tag TAG``.

`select` keeps the entries (newest first, as `formctl.report.read.scan.scan` gives them) that
match every filter given: created at or after ``since``, of one of ``scenarios`` (the name in
summary.json or scenario.yaml, else the folder's parent name), labelled with every one of
``tags`` (``--tag`` of run, sweep, drive or evaluate, read from summary.json: a folder without a
readable summary has none), and then the newest ``last`` of those. Entries without a known time
are kept by ``--since`` only when none is given.
`parse_since` reads ``2026-12-01``, ``2026-12-01T14:30``, or an age: ``90m``, ``36h``, ``7d``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from datetime import datetime, timedelta

from formctl.errors import InputError
from formctl.report.read.entries import Entry

_AGE = re.compile(r"^(\d+(?:\.\d+)?)([mhd])$")
_UNIT = {"m": "minutes", "h": "hours", "d": "days"}


def parse_since(text: str, now: datetime | None = None) -> datetime:
    """``--since`` as a local time (naive, like the entries' times); InputError if neither a
    date, a date and time, nor an age."""
    age = _AGE.match(text.strip())
    if age:
        delta = timedelta(**{_UNIT[age.group(2)]: float(age.group(1))})
        return (now or datetime.now()) - delta
    try:
        return datetime.fromisoformat(text.strip()).replace(tzinfo=None)
    except ValueError:
        raise InputError(
            f"--since {text}: expected a date (2026-12-01), a date and time "
            "(2026-12-01T14:30) or an age (90m, 36h, 7d)"
        ) from None


def select(
    entries: Sequence[Entry],
    since: datetime | None = None,
    last: int | None = None,
    scenarios: Sequence[str] = (),
    tags: Sequence[str] = (),
) -> list[Entry]:
    """The entries that pass every filter given (module docstring), in their order."""
    kept = list(entries)
    if tags:
        kept = [e for e in kept if set(tags) <= set(tags_of(e))]
    if since is not None:
        kept = [e for e in kept if e.created is not None and e.created >= since]
    if scenarios:
        wanted = set(scenarios)
        kept = [e for e in kept if (e.scenario or e.path.parent.name) in wanted]
    if last is not None:
        kept = kept[:last]
    return kept


def tags_of(entry: Entry) -> list[str]:
    """The tags a run or sweep folder's summary.json gives it ([] for any other folder)."""
    summary = getattr(entry, "summary", None)
    return list(getattr(summary, "tags", None) or [])


def describe(
    since: datetime | None, last: int | None, scenarios: Sequence[str], tags: Sequence[str] = ()
) -> str:
    """The filters in words, for the page ("" when none)."""
    parts = []
    if scenarios:
        parts.append("scenario " + " or ".join(scenarios))
    if tags:
        parts.append("tagged " + " and ".join(tags))
    if since is not None:
        parts.append(f"created since {since:%Y-%m-%d %H:%M}")
    if last is not None:
        parts.append(f"the newest {last}")
    return ", ".join(parts)
