"""Scenario text: YAML read with the line of every key, ``--set`` overrides, and validation
errors as one ``file:line: dotted.field: message`` line per problem.

`ScenarioSource` holds the raw data of a scenario file (or of a built-in default, or of a
scenario dumped back to data for a sweep point), the 1-based line of every key and item, and
the ``--set`` assignments applied to it; `ScenarioSource.validate` runs a pydantic model over it
and turns pydantic's errors into lines that name where the problem is: the file's line, or the
``--set`` that introduced it. Unknown keys get a "did you mean" from the model's field names,
unknown literal values one from the allowed choices. The models themselves are in
`formctl.scenario`; this module knows none of them.

YAML is read by `formctl.scenario.reader.load_bounded` (size, depth, alias expansion, duplicate
keys checked before anything is walked). Validation is strict (`ScenarioSource.validate`): no
bool or string where a number is expected, no NaN or infinity.
"""

from __future__ import annotations

import difflib
import json
import re
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from formctl.errors import InputError, ScenarioError
from formctl.scenario.reader import MAX_BYTES, MAX_DEPTH, load_bounded, shown
from formctl.scenario.reader import parse_yaml_value as parse_yaml_value  # re-exported

M = TypeVar("M", bound=BaseModel)

#: Highest list index a ``--set`` may name (``robots.999``): formation.robots is at most 1000.
MAX_INDEX = 999


def _decode(data: bytes, origin: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(
            f"{origin}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); save it as UTF-8"
        ) from None


def read_text_bounded(
    path: str | Path, what: str = "scenario file", max_bytes: int = MAX_BYTES
) -> str:
    """A small UTF-8 text file (at most `MAX_BYTES`), or an `InputError` naming it: missing,
    a folder, unreadable, too large (``/dev/zero``), not UTF-8."""
    p = Path(path)
    try:
        if p.is_dir():
            raise InputError(f"{path}: is a folder, not a {what}")
        with open(p, "rb") as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise InputError(f"{path}: larger than {max_bytes >> 20} MiB; not a {what}")
    return _decode(data, str(path))


def _parts(names: list[str], assignment: str) -> list[Any]:
    """Dotted field names → keys and list indices (ASCII digits only: ``robots.²`` is a name)."""
    if len(names) > MAX_DEPTH:
        raise ScenarioError(f"--set {assignment}: more than {MAX_DEPTH} levels of fields")
    parts: list[Any] = [int(p) if p.isascii() and p.isdigit() else p for p in names]
    for p in parts:
        if isinstance(p, int) and p > MAX_INDEX:
            raise ScenarioError(
                f"--set {assignment}: index {p} is beyond the last allowed ({MAX_INDEX}: "
                "formation.robots is at most 1000)"
            )
    return parts


def _jsonish(value: Any) -> Any:
    """The data as JSON text for pydantic's strict JSON mode (YAML dates, sets, … as text)."""
    return json.dumps(value, default=str, allow_nan=True)


class ScenarioSource:
    """Raw scenario data with the line of every key, for error messages."""

    def __init__(self, data: dict[str, Any], origin: str, lines: dict[tuple[Any, ...], int]):
        self.data = data
        self.origin = origin
        self.lines = lines
        self.overridden: dict[tuple[Any, ...], str] = {}

    @classmethod
    def from_file(cls, path: str | Path) -> ScenarioSource:
        return cls.from_text(read_text_bounded(path), str(path))

    @classmethod
    def from_text(cls, text: str, origin: str) -> ScenarioSource:
        data, lines, _ = load_bounded(text, origin)
        if data is None:
            rest = [ln for ln in text.splitlines() if ln.strip()]
            if not rest:
                what = "is empty"
            elif all(ln.lstrip().startswith("#") for ln in rest):
                what = "holds only comments"
            else:
                what = "holds no sections"
            raise ScenarioError(
                f"{origin}:1: the file {what}; a scenario needs at least one section "
                "(`formctl schema` lists them)"
            )
        if not isinstance(data, dict):
            raise ScenarioError(f"{origin}:1: the scenario must be a mapping of sections")
        return cls(data, origin, lines)

    def override(self, assignment: str) -> None:
        """Apply ``dotted.key=value`` (value parsed as YAML); list items by index: robots.0.axle.

        A missing section is created, a missing list (``robots.0.initial`` on a file without
        ``robots:``) too, its new items empty (every field at its default)."""
        label = shown(assignment)  # a newline or a NUL: escaped, on one line
        if "=" not in assignment:
            raise ScenarioError(f"--set {label}: expected dotted.key=value")
        key, _, raw = assignment.partition("=")
        names = key.strip().split(".")
        if not key.strip() or any(p.strip() == "" for p in names):
            raise ScenarioError(f"--set {label}: empty field name")
        parts = _parts(names, label)
        try:
            value = parse_yaml_value(raw)
        except ScenarioError as exc:
            problem = exc.problems[0].removeprefix("value:").lstrip("0123456789: ")
            raise ScenarioError(f"--set {label}: value is not valid YAML: {problem}") from None
        self._assign(parts, value, label)

    def assign(self, key: str, value: Any, assignment: str) -> None:
        """Set the dotted field ``key`` to a Python value (a sweep point's), as a ``--set``
        would; errors name ``assignment``."""
        self._assign(_parts(key.split("."), assignment), value, assignment)

    def _assign(self, parts: list[Any], value: Any, assignment: str) -> None:
        node: Any = self.data
        for depth, part in enumerate(parts[:-1]):
            fresh: Any = [] if isinstance(parts[depth + 1], int) else {}
            if isinstance(node, dict):
                if node.get(part) is None:
                    node[part] = fresh
                node = node[part]
            elif isinstance(node, list) and isinstance(part, int):
                while len(node) <= part:
                    node.append({})
                if node[part] is None or (node[part] == {} and isinstance(fresh, list)):
                    node[part] = fresh
                node = node[part]
            else:
                where = ".".join(map(str, parts[: depth + 1]))
                raise ScenarioError(f"--set {assignment}: {where} is not a section")
        last = parts[-1]
        if isinstance(node, dict):
            node[last] = value
        elif isinstance(node, list) and isinstance(last, int):
            while len(node) <= last:
                node.append({})
            node[last] = value
        else:
            raise ScenarioError(f"--set {assignment}: {'.'.join(map(str, parts[:-1]))} is a value")
        self.overridden[tuple(parts)] = assignment

    def where(self, loc: tuple[Any, ...]) -> str:
        """``file:line`` (or ``--set a.b=c``) for an error location."""
        for n in range(len(loc), 0, -1):
            prefix = tuple(loc[:n])
            if prefix in self.overridden:
                return f"--set {self.overridden[prefix]}"
            if prefix in self.lines:
                return f"{self.origin}:{self.lines[prefix]}"
        for path, assignment in self.overridden.items():  # a --set made this section
            if path[: len(loc)] == tuple(loc):
                return f"--set {assignment}"
        return f"{self.origin}:1"

    def validate(self, model: type[M]) -> M:
        """The data validated by ``model``; every problem becomes one `ScenarioError` line
        ``where: dotted.field: message`` (sorted by line).

        Strict: pydantic's JSON mode, where a bool or a string is not a number and a float is
        not an int; NaN and infinity are refused by the models (``allow_inf_nan=False``)."""
        try:
            return model.model_validate_json(_jsonish(self.data), strict=True)
        except ValidationError as exc:
            raise ScenarioError(*self._describe(exc, model)) from None

    def _describe(self, exc: ValidationError, model: type[BaseModel]) -> list[str]:
        lines = []
        seen = set()
        for err in exc.errors(include_url=False):
            loc = _clean_loc(err["loc"])
            if err["type"] == "extra_forbidden" and err["loc"]:  # the key as written, kept
                loc = (*_clean_loc(err["loc"][:-1]), err["loc"][-1])
            msg = err["msg"].removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                hint = _did_you_mean(model, loc)
                msg = "unknown field" + (f" (did you mean '{hint}'?)" if hint else "")
            elif err["type"] == "literal_error":
                hint = _close(str(err.get("input")), _literal_choices(err))
                if hint:
                    msg += f" (did you mean '{hint}'?)"
            # A validator's message may itself name a sub-field ("points: ..."): locate it.
            sub = re.match(r"^([a-z_]+): ", msg)
            if sub and sub.group(1) in _fields_of(model, loc):
                loc = (*loc, sub.group(1))
                msg = msg[sub.end() :]
            field = shown(".".join(map(str, loc)) or "(top level)")
            line = f"{self.where(loc)}: {field}: {msg}"
            if line not in seen:
                seen.add(line)
                lines.append(line)
        return sorted(lines, key=_line_number)


def _line_number(problem: str) -> int:
    m = re.match(r"^[^:]*:(\d+):", problem)
    return int(m.group(1)) if m else 0


def _clean_loc(loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """Drop pydantic's union-member tags (``list[float]``, ``tuple[...]``) from a location."""
    return tuple(
        p for p in loc if not (isinstance(p, str) and ("[" in p or p.startswith("function")))
    )


def _literal_choices(err: Any) -> list[str]:
    expected = str(err.get("ctx", {}).get("expected", ""))
    return re.findall(r"'([^']+)'", expected)


def _close(word: str, choices: list[str]) -> str | None:
    match = difflib.get_close_matches(word, choices, n=1, cutoff=0.5)
    return match[0] if match else None


def _fields_of(root: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Field names of the model found at ``loc`` under ``root`` (empty when loc is not a
    section)."""
    model: Any = root
    for part in loc:
        if isinstance(part, int):
            continue
        field = model.model_fields.get(part) if hasattr(model, "model_fields") else None
        model = _model_of(field.annotation) if field is not None else None
        if model is None:
            return []
    return list(model.model_fields)


def _did_you_mean(root: type[BaseModel], loc: tuple[Any, ...]) -> str | None:
    """Closest field name of the model that holds ``loc[-1]``."""
    return _close(str(loc[-1]), _fields_of(root, loc[:-1]))


def _model_of(annotation: Any) -> Any:
    """The BaseModel inside an annotation such as ``Foo``, ``list[Foo]`` or ``Foo | None``."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _model_of(arg)
        if found is not None:
            return found
    return None
