"""A scenario with dotted fields replaced by Python values, as ``--set`` replaces them in a file:
how sweeps build each point's scenario, and the drive and robot commands their variants.

`scenario_with` validates only what the assignments touch. Each section they name
(``controller`` for ``controller.mu``, ``controller.differentiator.tau``) is validated by its own
model, in pydantic's strict JSON mode as a whole file is; then the scenario's own checks across
sections (its ``after`` validators) run on the result. The untouched sections are the base's,
already valid, and shared with it (scenarios are never changed in place).

A point of a sweep is so validated in about a fifth of the time of the whole scenario (29 µs
against 135 µs for a μ point of column3; planning a 20,000-point sweep took 1.43 s, not 4.13).

Whatever only a whole validation decides is validated whole (`revalidated`): a top-level field
(``seed``, ``robots``), a section replaced at once, and every assignment that fails. The failure
is reported by the whole validation, so a bad value is named exactly as a ``--set`` names it.
tests/scenario/test_overrides.py holds the two equal, value for value.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel

from formctl.errors import ScenarioError
from formctl.scenario.model import Scenario
from formctl.scenario.source import ScenarioSource


def _cross_section_checks() -> tuple[str, ...] | None:
    """The names of `Scenario`'s ``after`` validators, which `_by_sections` runs itself; None
    when it has validators of another kind (which only a whole validation would run)."""
    decorators = Scenario.__pydantic_decorators__
    modes = [d.info.mode for d in decorators.model_validators.values()]
    if decorators.field_validators or any(mode != "after" for mode in modes):
        return None
    return tuple(decorators.model_validators)


_CHECKS = _cross_section_checks()


def cross_section_checks() -> tuple[str, ...] | None:
    """The names of the scenario's checks across sections, which a scenario whose sections were
    validated on their own must still pass (None: only a whole validation will do)."""
    return _CHECKS


def scenario_with(base: Scenario, assignments: dict[str, Any]) -> Scenario:
    """A copy of ``base`` with dotted fields replaced by values (``{"controller.mu": 0.02}``),
    validated; raises `ScenarioError` naming the assignment (``--set controller.mu=-1: …``)."""
    s = _by_sections(base, assignments)
    return s if s is not None else revalidated(base, assignments)


def revalidated(base: Scenario, assignments: dict[str, Any]) -> Scenario:
    """`scenario_with` by validating the whole scenario: the base's data with the values set,
    through `ScenarioSource` (the errors of a ``--set``)."""
    src = ScenarioSource(base.model_dump(mode="json"), f"<{base.name}>", {})
    for key, value in assignments.items():
        src.assign(key, value, f"{key}={json.dumps(value)}")
    return src.validate(Scenario)


def _by_sections(base: Scenario, assignments: dict[str, Any]) -> Scenario | None:
    """`scenario_with` validating only the sections the assignments name, or None where the
    whole scenario must be validated (see the module's docstring)."""
    if _CHECKS is None:
        return None
    edits: dict[str, list[tuple[str, Any]]] = {}
    for key, value in assignments.items():
        top, _, rest = key.partition(".")
        field = Scenario.model_fields.get(top)
        if not rest or field is None or field.metadata:  # metadata: the section's own limits
            return None
        if not (isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)):
            return None
        edits.setdefault(top, []).append((rest, value))
    updates: dict[str, BaseModel] = {}
    for top, pairs in edits.items():
        section = getattr(base, top)
        src = ScenarioSource(section.model_dump(mode="json"), f"<{base.name}>", {})
        try:
            for rest, value in pairs:
                src.assign(rest, value, rest)
            updates[top] = src.validate(type(section))
        except ScenarioError:
            return None
    s = base.model_copy(update=updates)
    try:
        for name in _CHECKS:
            getattr(s, name)()
    except Exception:  # whatever it is, the whole validation reports it
        return None
    return s


#: Fields that a section's validator sets from one another (`ControllerConfig`'s law alias).
COUPLED = frozenset({"controller.adaptive", "controller.law"})


def scenario_with_checked(base: Scenario, assignments: dict[str, Any]) -> Scenario:
    """`scenario_with` for values already validated with ``base`` (a sweep's plan validates
    every point before a batch rebuilds it): a plain number, bool or string that replaces a
    leaf of the same type is set by copying the models along its dotted path, without another
    validation (a third of `scenario_with`'s cost); anything else (a list, a section, a value
    validation would convert, a path through a list) goes through `scenario_with`. The
    scenario's validators only check, never rewrite, so the copy equals what validation would
    give; the fields one validator rewrites from another (`COUPLED`: ``controller.adaptive``
    is the alias of ``controller.law: none``) are validated."""
    s = base
    for key, value in assignments.items():
        if key in COUPLED:
            return scenario_with(base, assignments)
        copied = _copied_leaf(s, key.split("."), value)
        if copied is None:
            return scenario_with(base, assignments)
        s = copied
    return s


def _copied_leaf(model: Any, parts: list[str], value: Any) -> Any:
    if not isinstance(model, BaseModel) or parts[0] not in type(model).model_fields:
        return None
    current = getattr(model, parts[0])
    if len(parts) == 1:
        if type(value) not in (int, float, bool, str) or type(current) is not type(value):
            return None
        return model.model_copy(update={parts[0]: value})
    child = _copied_leaf(current, parts[1:], value)
    return None if child is None else model.model_copy(update={parts[0]: child})
