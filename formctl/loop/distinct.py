"""Per-scenario rows of a batch computed once per distinct section: a sweep's points share
every section no swept field changes (`formctl.scenario.overrides`), so a batch of a μ sweep
holds one plant, one formation and one fleet of robots, however many points."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")
S = TypeVar("S")


def per_distinct(
    items: Sequence[S], key: Callable[[S], Hashable], row: Callable[[S], T]
) -> list[T]:
    """``[row(x) for x in items]``, ``row`` called once per distinct ``key(x)``: the items of
    one key share the first one's row (the very object). ``key`` names what ``row`` reads,
    e.g. the identities of the sections (valid while ``items`` holds them)."""
    memo: dict[Hashable, T] = {}
    out = []
    for x in items:
        k = key(x)
        if k in memo:
            out.append(memo[k])
        else:
            out.append(memo.setdefault(k, row(x)))
    return out


def fleets(scenarios: Sequence[Any], robots: int) -> list[list[Any]]:
    """Each scenario's robots 0 … ``robots`` − 1 (`Scenario.robot`), made once per distinct
    ``robots`` section (the list is shared by the scenarios of one)."""
    return per_distinct(
        scenarios, lambda s: id(s.robots), lambda s: [s.robot(i) for i in range(robots)]
    )


def robot_rows(fleet: Sequence[list[Any]], attr: str) -> list[list[Any]]:
    """(B, N) values of the robots' ``attr`` in each of the B `fleets` (each distinct fleet
    read once)."""
    return per_distinct(fleet, id, lambda f: [getattr(r, attr) for r in f])
