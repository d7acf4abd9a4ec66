"""The scenario of each grid point of a sweep.

`point_scenario` is the reference: `scenario_with` on the base, an invalid combination an
`InputError` naming the point. `PointScenarios` gives the same scenarios faster on a grid: each
section a point changes is validated from the base section's JSON text with the swept values
written in (the text and the strict validation `scenario_with` uses), and a section that some
axis leaves alone is validated once per distinct text (at most `_SECTIONS_KEPT` kept), so an
n × m grid over two sections validates n + m sections, not n·m. Anything it does not cover
(top-level fields, list paths, a failed validation or cross-section check) it declines with
None, and the caller falls back to `point_scenario`, whose errors name the value
(tests/sweep/test_plan_points.py holds the two equal).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel

from formctl.errors import InputError, ScenarioError
from formctl.scenario import Scenario, scenario_with
from formctl.scenario.overrides import cross_section_checks


def point_scenario(
    base: Scenario, index: int, point: dict[str, Any], as_value: bool = False
) -> Scenario:
    """The scenario of one grid point; an invalid combination is an `InputError` naming it
    (``as_value``: a 1-D sweep's point, named as its value: ``sweep controller.mu: value -1:``)."""
    try:
        return scenario_with(base, point)
    except ScenarioError as exc:
        problem = exc.problems[0]
        for key, value in point.items():
            problem = problem.removeprefix(f"--set {key}={json.dumps(value)}: ")
        problem = re.sub(r"^<[^>]*>:\d+: ", "", problem)
        if as_value:
            ((key, value),) = point.items()
            raise InputError(f"sweep {key}: value {value!r}: {problem}") from None
        what = ", ".join(f"{k}={v!r}" for k, v in point.items())
        raise InputError(f"sweep point {index} ({what}): {problem}") from None


#: Validated sections `PointScenarios` keeps at most: a grid's faster axes' values, each once.
_SECTIONS_KEPT = 4096
#: What stands for a swept value in a section's JSON template (`PointScenarios`).
_SLOT = "\x00formctl-sweep-value\x00"


class PointScenarios:
    """Grid points' scenarios as `scenario_with` makes them, each touched section validated once
    per distinct content: a point's scenario is the base with the sections its assignments name
    validated on their own (`formctl.scenario.overrides`), from the JSON text a
    `ScenarioSource` holding the base's section with the values set gives pydantic. That text is
    assembled from the section's text around the swept leaves (the base's section dumped once
    per set of swept fields), and a section that some swept field leaves alone is kept by its
    text once validated, so a 2-D grid of n × m points over two sections (m ≤ `_SECTIONS_KEPT`)
    validates n + m sections, not n·m, and a 1-D grid one section a value without
    re-dumping the base's. Sections are never changed in place, so the points share them.

    ``__call__`` gives None wherever `scenario_with` would take another road (a top-level field,
    a path through a list or missing from the base's data, a failed validation or check): the
    caller then asks `scenario_with` itself, which also words the error."""

    def __init__(self, base: Scenario, params: Sequence[str] = ()):
        self._base = base
        # the sections some swept field leaves alone, whose texts come back (only those kept)
        tops = [p.partition(".")[0] for p in params]
        self._kept = {t for t in tops if len(params) > 1 and tops.count(t) < len(params)}
        self._checks = cross_section_checks()
        # (section, leaf paths) -> the section's JSON text split at the leaves, or None
        self._templates: dict[tuple[str, tuple[str, ...]], list[str] | None] = {}
        # swept field -> (section, dotted path in it), or None: not a field of a section
        self._roads: dict[str, tuple[str, str] | None] = {}
        # (section, JSON text) -> the section validated from it
        self._sections: dict[tuple[str, str], BaseModel] = {}

    def __call__(self, point: dict[str, Any]) -> Scenario | None:
        if self._checks is None:
            return None
        edits: dict[str, list[tuple[str, Any]]] = {}
        for key, value in point.items():
            if key not in self._roads:
                self._roads[key] = section_leaf(key)
            road = self._roads[key]
            if road is None:
                return None
            top, rest = road
            edits.setdefault(top, []).append((rest, value))
        updates: dict[str, BaseModel] = {}
        for top, pairs in edits.items():
            section = self._section(top, pairs)
            if section is None:
                return None
            updates[top] = section
        s = self._base.model_copy(update=updates)
        try:
            for name in self._checks:
                getattr(s, name)()
        except Exception:  # scenario_with's whole validation reports it
            return None
        return s

    def _section(self, top: str, pairs: list[tuple[str, Any]]) -> BaseModel | None:
        paths = tuple(rest for rest, _ in pairs)
        if len(set(paths)) < len(paths):
            return None
        if (top, paths) not in self._templates:
            self._templates[(top, paths)] = _template(getattr(self._base, top), paths)
        template = self._templates[(top, paths)]
        if template is None:
            return None
        pieces = [template[0]]
        for (_, value), after in zip(pairs, template[1:], strict=True):
            pieces += [_value_json(value), after]
        text = "".join(pieces)
        cached = self._sections.get((top, text))
        if cached is not None:
            return cached
        model = type(getattr(self._base, top))
        try:
            section = model.model_validate_json(text, strict=True)
        except ValueError:
            return None
        if top in self._kept:
            if len(self._sections) >= _SECTIONS_KEPT:
                self._sections.clear()
            self._sections[(top, text)] = section
        return section


def section_leaf(key: str) -> tuple[str, str] | None:
    """``controller.mu`` → (``controller``, ``mu``): a field within a section `scenario_with`
    validates on its own (a section without limits of its own on the scenario), else None."""
    top, _, rest = key.partition(".")
    field = Scenario.model_fields.get(top)
    if not rest or field is None or field.metadata:  # metadata: the section's own limits
        return None
    if not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)):
        return None
    return top, rest


def _value_json(value: Any) -> str:
    """``json.dumps(value, default=str, allow_nan=True)`` (`ScenarioSource`'s text), a float's
    or an int's written directly as ``json`` writes them (its repr; NaN, Infinity)."""
    kind = type(value)
    if kind is float:
        if math.isfinite(value):
            return float.__repr__(value)
        return "NaN" if value != value else ("Infinity" if value > 0 else "-Infinity")
    if kind is int:
        return int.__repr__(value)
    return json.dumps(value, default=str, allow_nan=True)


def _template(section: BaseModel, paths: Sequence[str]) -> list[str] | None:
    """The JSON text `ScenarioSource.validate` gives for ``section`` with the dotted ``paths``
    set, split where their values go (in the order of ``paths``); None when a path is not a
    leaf of dictionaries already in the section's data (`scenario_with` then assigns it)."""
    data = section.model_dump(mode="json")
    slots = []
    for k, path in enumerate(paths):
        node: Any = data
        *parents, last = parts = path.split(".")
        if not all(p.isidentifier() for p in parts):  # a list index: scenario_with's to place
            return None
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or last not in node:
            return None
        node[last] = f"{_SLOT}{k}"
        slots.append(json.dumps(f"{_SLOT}{k}"))
    text = json.dumps(data, default=str, allow_nan=True)
    out = []  # the slots in the order of ``paths``, else None
    for slot in slots:
        head, sep, text = text.partition(slot)
        if not sep or slot in text:
            return None
        out.append(head)
    out.append(text)
    return out
