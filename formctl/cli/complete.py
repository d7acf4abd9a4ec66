"""Shell completion of option values (``formctl --install-completion`` installs the script):
scenario names and files, ``--set`` field paths from the scenario model, and the fixed
choices of options that take a word (``--format``, ``--backend``, ``--figures``, …).

Each function here is a typer ``autocompletion`` callback: it takes the text typed so far and
returns the candidates that start with it, as (value, help) pairs. Options typed as an Enum
(``report --format``) are completed by typer itself.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

#: `formctl export --format` (`formctl.results.export.write.FORMATS`).
EXPORT_FORMATS = ("mcap", "rosbag2", "parquet", "csv-wide")
#: `--backend` (`formctl.experiments.run.BACKENDS`).
BACKENDS = ("sim", "physics")
#: `--figures`, comma-separated (`formctl.results.store.FIGURE_FORMATS`).
FIGURE_FORMATS = ("png", "pdf", "svg")
#: `run --laws`, comma-separated (`formctl.controller.LAWS`).
LAWS = ("adaptive", "integral", "none")
#: `drive --model`.
MODELS = ("epuck2", "epuck1")

Candidates = list[tuple[str, str]]


def scenarios(incomplete: str) -> Candidates:
    """The built-in scenario names, then the ``*.yaml`` files here and in ``scenarios/``."""
    from formctl import builtin

    found = [(n, "built-in scenario") for n in builtin.names()]
    for folder in (Path("."), Path("scenarios")):
        try:
            files = sorted(folder.glob("*.yaml")) + sorted(folder.glob("*.yml"))
        except OSError:
            continue
        found += [(str(f), "scenario file") for f in files if f.is_file()]
    return [(v, h) for v, h in dict(found).items() if v.startswith(incomplete)]


def field_paths(model: Any, prefix: str = "") -> Iterator[tuple[str, str]]:
    """(dotted path, description) of every field of a pydantic ``model``, leaves and
    sections alike; a field whose type is a model (or a union holding models) is descended
    into, a list of models is not (``--set robots=[…]`` sets it whole)."""
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        yield path, (info.description or "").split("\n")[0]
        for sub in _models(info.annotation):
            yield from field_paths(sub, f"{path}.")


def _models(annotation: Any) -> list[Any]:
    from typing import get_args, get_origin

    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    if get_origin(annotation) in (list, tuple, dict, set, frozenset):
        return []
    return [m for a in get_args(annotation) for m in _models(a)]


def set_keys(incomplete: str) -> Candidates:
    """``FIELD=`` for every scenario field path that starts with what was typed (before a
    ``=``; after it, a value is the user's)."""
    if "=" in incomplete:
        return []
    from formctl.scenario import Scenario

    seen: dict[str, str] = {}
    for path, doc in field_paths(Scenario):
        seen.setdefault(path, doc)
    return [(f"{p}=", doc) for p, doc in seen.items() if p.startswith(incomplete)]


def choices(values: Sequence[str], helps: Sequence[str] = ()) -> Callable[[str], Candidates]:
    """A callback completing one of ``values``."""
    pairs = list(zip(values, [*helps, *[""] * len(values)], strict=False))

    def complete(incomplete: str) -> Candidates:
        return [(v, h) for v, h in pairs if v.startswith(incomplete)]

    return complete


def comma_list(values: Iterable[str]) -> Callable[[str], Candidates]:
    """A callback completing the last item of a comma-separated list of ``values`` (each once)."""
    words = list(values)

    def complete(incomplete: str) -> Candidates:
        head, _, last = incomplete.rpartition(",")
        given = set(head.split(",")) if head else set()
        lead = f"{head}," if head else ""
        return [(lead + w, "") for w in words if w.startswith(last) and w not in given]

    return complete


def metrics(incomplete: str) -> Candidates:
    """The metrics a sweep can judge points by (lower is better)."""
    from formctl.results.schema import METRICS

    return [
        (m.key, m.label) for m in METRICS if m.better == "lower" and m.key.startswith(incomplete)
    ]
