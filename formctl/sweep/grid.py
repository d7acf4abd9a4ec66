"""Sweep grids from the command line: field names, shorthands and value lists.

    mu                           shorthand with its default values (`DEFAULT_VALUES`)
    mu=0.01,0.05,0.1             comma list (each item read as YAML; brackets keep their commas)
    controller.mu=logspace(-4,0,41)   41 values 10^-4 … 10^0, log-spaced (numpy's convention)
    disturbance.scale=0:4:41     41 values 0 … 4, evenly spaced (ints when start/stop/step are)

Shorthands (`SHORTHANDS`): mu, dt, spacing, speed, noise (position noise std) and scale. Any
other dotted field of the scenario can be swept (``controller.differentiator.tau``,
``robots.0.axle``); an unknown name gets a "did you mean", a section is refused. Sizes are
counted before any value is made (`value_count`), so a typo of 10^9 values allocates nothing.
Generated values are rounded to 12 significant digits (10^-2 is 0.01).
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Sequence
from typing import Any, get_args, get_origin

import numpy as np
from pydantic import BaseModel

from formctl.errors import InputError, ScenarioError
from formctl.scenario import Scenario
from formctl.scenario.reader import parse_yaml_value, shown

#: Short names of the fields swept most often.
SHORTHANDS: dict[str, str] = {
    "mu": "controller.mu",
    "dt": "time.dt",
    "spacing": "formation.spacing",
    "speed": "trajectory.speed",
    "noise": "sensing.noise_xy",
    "scale": "disturbance.scale",
}

#: Values used when a shorthand is given without any (``formctl sweep mu``).
DEFAULT_VALUES: dict[str, str] = {
    "controller.mu": "logspace(-4,0,41)",
    "time.dt": "0.005,0.01,0.02,0.04",
    "formation.spacing": "0.1:0.5:9",
    "trajectory.speed": "0.02:0.2:10",
    "sensing.noise_xy": "0,0.0005,0.001,0.002,0.005,0.01",
    "disturbance.scale": "0:4:41",
}


# --------------------------------------------------------------------------------------------
# Field names


def _close(word: str, choices: Sequence[str]) -> str | None:
    match = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return match[0] if match else None


def _model_in(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside ``Foo``, ``Foo | None`` or ``list[Foo]`` (None for values)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation):
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def _is_sequence(annotation: Any) -> bool:
    if get_origin(annotation) in (list, tuple):
        return True
    return any(_is_sequence(a) for a in get_args(annotation))


def resolve_param(name: str) -> str:
    """The dotted scenario field meant by ``name`` (a shorthand or a dotted path).

    Raises `InputError` for an unknown field (with a "did you mean") or for a section.
    """
    name = shown(name.strip())  # on one line in every message
    if name in SHORTHANDS:
        return SHORTHANDS[name]
    parts = name.split(".")
    if not name or any(p == "" for p in parts):
        raise InputError(f"sweep {name!r}: empty field name")
    model: type[BaseModel] | None = Scenario
    annotation: Any = None
    state = "model"  # model | models (list of sections) | value
    for i, part in enumerate(parts):
        done = ".".join(parts[:i])
        if part.isdigit():
            if annotation is None or not _is_sequence(annotation):
                raise InputError(f"sweep {name}: {done} is not a list, it has no item {part}")
            state = "model" if state == "models" else "value"
            continue
        if state == "models":
            raise InputError(f"sweep {name}: {done} is a list; give an index, e.g. {done}.0.{part}")
        if state == "value" or model is None:
            raise InputError(f"sweep {name}: {done} is a value, not a section")
        fields = model.model_fields
        if part not in fields:
            choices = list(fields) + (list(SHORTHANDS) if i == 0 else [])
            hint = _close(part, choices)
            suggestion: str | None
            if hint in SHORTHANDS and i == 0:
                suggestion = hint
            else:
                suggestion = ".".join([*parts[:i], hint, *parts[i + 1 :]]) if hint else None
            msg = f"sweep {name}: unknown field"
            raise InputError(msg + (f" (did you mean '{suggestion}'?)" if suggestion else ""))
        annotation = fields[part].annotation
        inner = _model_in(annotation)
        if inner is None:
            state, model = "value", None
        elif _is_sequence(annotation):
            state, model = "models", inner
        else:
            state, model = "model", inner
    if state == "model" and model is not None:
        some = ", ".join(list(model.model_fields)[:4])
        raise InputError(f"sweep {name}: is a section; sweep one of its fields ({some}, …)")
    if state == "models":
        raise InputError(f"sweep {name}: is a list of sections; give an index and a field")
    return name


def short_name(param: str) -> str:
    """The shorthand of a dotted field where there is one (folder names, plot labels)."""
    for short, dotted in SHORTHANDS.items():
        if dotted == param:
            return short
    return param


# --------------------------------------------------------------------------------------------
# Values


def _split_top(text: str) -> list[str]:
    """Split at commas outside brackets and quotes: ``[1,2],[3,4]`` → ``['[1,2]', '[3,4]']``."""
    items: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    items.append("".join(cur))
    return [i.strip() for i in items]


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{what}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{what}: {text.strip()!r} is not a finite number")
    return value


def _count(text: str, what: str) -> int:
    value = _number(text, what)
    if value != int(value) or value < 1:
        raise InputError(f"{what}: the count {text.strip()!r} must be a whole number ≥ 1")
    return int(value)


def _tidy(x: float) -> float:
    """Round to 12 significant digits (10**-2 is 0.01, not 0.010000000000000002)."""
    return float(f"{x:.12g}")


#: Decimal numbers whose YAML reading is Python's ``int``/``float`` of the text (no leading
#: zeros, which YAML 1.1 reads as octal; no ``_``, ``:``, ``.inf``, no sign before a bare
#: ``.5``): read without a YAML parse (tests/sweep/test_grid.py holds them equal to
#: `parse_yaml_value`).
_PLAIN_INT = re.compile(r"[-+]?(?:0|[1-9][0-9]*)")
_PLAIN_FLOAT = re.compile(
    r"[-+]?(?:0|[1-9][0-9]*)(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?|\.[0-9]+(?:[eE][-+]?[0-9]+)?"
)

_LOGSPACE = re.compile(r"^logspace\((.*)\)$")


def value_count(text: str, what: str) -> int:
    """How many values ``text`` denotes, without making them (grid-size checks come first)."""
    text = text.strip()
    if not text:
        raise InputError(f"{what}: no values given")
    m = _LOGSPACE.match(text)
    if m:
        args = [a.strip() for a in m.group(1).split(",")]
        if len(args) != 3:
            raise InputError(f"{what}: logspace needs (a, b, count), got {text!r}")
        return _count(args[2], what)
    if re.fullmatch(r"[^,\[\]{}]*:[^,\[\]{}]*:[^,\[\]{}]*", text) and "'" not in text:
        return _count(text.split(":")[2], what)
    return len(_split_top(text))


def parse_values(text: str, what: str = "values") -> list[Any]:
    """The values of one axis: a comma list, ``start:stop:count`` or ``logspace(a, b, count)``.

    Items of a comma list are read as YAML (numbers, booleans, strings, ``[0.5, 0.5, 1.5]``).
    Generated values are rounded to 12 significant digits. Raises `InputError`.
    """
    text = text.strip()
    n = value_count(text, what)
    m = _LOGSPACE.match(text)
    if m:
        a, b, _ = (s.strip() for s in m.group(1).split(","))
        lo, hi = _number(a, what), _number(b, what)
        with np.errstate(over="ignore"):
            out = np.logspace(lo, hi, n)
        if not np.isfinite(out).all():
            raise InputError(f"{what}: {text!r} reaches beyond the largest float")
        return [_tidy(v) for v in out]
    if re.fullmatch(r"[^,\[\]{}]*:[^,\[\]{}]*:[^,\[\]{}]*", text) and "'" not in text:
        a, b, _ = text.split(":")
        lo, hi = _number(a, what), _number(b, what)
        step = (hi - lo) / (n - 1) if n > 1 else 0.0
        if not math.isfinite(step):
            raise InputError(f"{what}: {text!r} spans beyond the largest float")
        ints = all(re.fullmatch(r"\s*[-+]?\d+\s*", s) for s in (a, b)) and step == int(step)
        if ints:
            return [int(lo) + int(step) * i for i in range(n)]
        return [_tidy(v) for v in np.linspace(lo, hi, n)]
    values: list[Any] = []
    for item in _split_top(text):
        if not item:
            raise InputError(f"{what}: empty item in {text!r}")
        if _PLAIN_INT.fullmatch(item):  # a long --values list: no YAML parse per number
            values.append(int(item))
            continue
        if _PLAIN_FLOAT.fullmatch(item):
            values.append(float(item))
            continue
        try:
            values.append(parse_yaml_value(item))
        except ScenarioError as exc:
            why = exc.problems[0].removeprefix("value:").lstrip("0123456789: ")
            raise InputError(f"{what}: cannot read {item!r}: {why}") from None
    return values


def parse_grid(
    tokens: Sequence[str], values: str | None = None, stored: dict[str, list[Any]] | None = None
) -> list[tuple[str, list[Any]]]:
    """``['mu', 'time.dt=0.01,0.02']`` → [(dotted field, values), …] (validated by `build_spec`).

    ``values`` gives the values of a single parameter named without any (``--values``);
    ``stored`` (a resumed folder's grid) supplies the values of parameters named without any.
    """
    if not tokens:
        raise InputError("sweep: no parameter to sweep (e.g. 'mu' or 'controller.mu=0.01,0.05')")
    bare = [t for t in tokens if "=" not in t]
    if values is not None and (len(tokens) != 1 or not bare):
        raise InputError(
            "--values: give exactly one parameter, without '=', e.g. 'mu --values 0.01,0.1'"
        )
    axes: list[tuple[str, str | list[Any]]] = []
    for token in tokens:
        name, eq, text = token.partition("=")
        param = resolve_param(name)
        if any(param == p for p, _ in axes):
            raise InputError(f"sweep {name.strip()}: {param} is swept twice")
        if eq:
            axes.append((param, text))
        elif values is not None:
            axes.append((param, values))
        elif stored is not None and param in stored:
            axes.append((param, list(stored[param])))
        elif param in DEFAULT_VALUES:
            axes.append((param, DEFAULT_VALUES[param]))
        else:
            raise InputError(f"sweep {param}: no values given (e.g. '{param}=0.1,0.2' or --values)")
    # Size first, values after: a 10**9-point typo must not allocate anything.
    for param, spec in axes:
        if isinstance(spec, str):
            value_count(spec, f"sweep {param}")
    out = []
    for param, spec in axes:
        vals = parse_values(spec, f"sweep {param}") if isinstance(spec, str) else spec
        out.append((param, vals))
    return out


def grid_size(tokens: Sequence[str], values: str | None) -> int:
    total = 1
    for token in tokens:
        name, eq, text = token.partition("=")
        param = resolve_param(name)
        spec = text if eq else values if values is not None else DEFAULT_VALUES.get(param, "x")
        total *= value_count(spec, f"sweep {param}")
    return total
