"""Bounded YAML reading for scenario files, ``--set`` values and sweep grid items.

Every text formctl reads as YAML goes through `load_bounded`, which checks, in this order and
before anything is expanded or walked:

1. the size: at most `MAX_BYTES` (a scenario is a few kilobytes);
2. the event stream (PyYAML's parser keeps explicit stacks, it does not recurse): nesting depth
   at most `MAX_DEPTH`, at most `MAX_NODES` nodes, one document;
3. the composed node graph, where an alias is a second reference to its anchor's node, not a
   copy: the size and depth the aliases *expand* to are computed once per node (so a
   "billion laughs" costs its 500 bytes, not 24 GB), a recursive alias is refused;
4. the expanded tree (now known to be small): duplicate keys and keys that are not plain
   scalars are errors naming their lines; the 1-based line of every key and item is recorded.

Only then is the data constructed. Every problem is a `ScenarioError` of one line
``origin:line: message``. ``1e-3`` reads as a float (YAML 1.1 wants a dot and a signed
exponent, so it would be a string).
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from formctl.errors import ScenarioError
from formctl.printable import printable

#: Largest scenario text [bytes]: the shipped scenarios are 2-4 kB; 1 MiB is generous.
MAX_BYTES = 1 << 20
#: Deepest nesting of mappings and sequences (a scenario needs 6: disturbance.robots.0.v...).
MAX_DEPTH = 20
#: Most nodes (keys, values, items), aliases expanded.
MAX_NODES = 100_000

Lines = dict[tuple[Any, ...], int]


#: libyaml's parser where PyYAML was built with it (its wheels are), else PyYAML's own: the
#: same events, nodes and marks; column3.yaml read in 1.1 ms of CPU instead of 10. Every YAML
#: formctl reads goes through it (a report reads the scenario.yaml of each run it shows).
SAFE_LOADER: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(SAFE_LOADER):  # type: ignore[valid-type, misc]
    """SafeLoader that reads ``1e-3`` as a float (YAML 1.1 demands a dot and a signed exponent)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)

_MERGE = "tag:yaml.org,2002:merge"


def _one_line(text: object) -> str:
    return shown(" ".join(str(text).split()))


def shown(text: object) -> str:
    """``text`` on one line: newlines, NULs and other unprintable characters escaped."""
    return printable(str(text), lines=False)


def _yaml_problem(exc: yaml.YAMLError, origin: str, text: str) -> ScenarioError:
    """One line for a parser error: the line where it gave up and, when it differs, the line
    of the construct left open (an unclosed bracket, a quote)."""
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        return ScenarioError(
            f"{origin}:{line}: malformed YAML: character {exc.character!r} is not allowed"
        )
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 1
        if "maximum nesting depth" in str(exc.problem):  # libyaml's scanner, reading ahead
            return ScenarioError(f"{origin}:{line}: nested deeper than {MAX_DEPTH} levels")
        msg = f"{origin}:{line}: malformed YAML: {_one_line(exc.problem or exc)}"
        ctx = exc.context_mark
        if ctx is not None and exc.context and ctx.line + 1 != line:
            msg += f" ({_one_line(exc.context)} started at line {ctx.line + 1})"
        return ScenarioError(msg)
    return ScenarioError(f"{origin}:1: malformed YAML: {_one_line(exc)}")


def _line_of(mark: Any) -> int:
    return int(mark.line) + 1 if mark is not None else 1


def _scan(text: str, origin: str, max_nodes: int) -> int:
    """Depth, size and document count from the event stream; returns the node count."""
    depth = nodes = docs = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.DocumentStartEvent):
            docs += 1
            if docs > 1:
                line = _line_of(event.start_mark)
                raise ScenarioError(f"{origin}:{line}: a second YAML document; give one only")
        elif isinstance(event, yaml.NodeEvent):
            nodes += 1
            if nodes > max_nodes:
                line = _line_of(event.start_mark)
                raise ScenarioError(f"{origin}:{line}: more than {max_nodes:,} YAML nodes")
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_DEPTH:
                    line = _line_of(event.start_mark)
                    raise ScenarioError(f"{origin}:{line}: nested deeper than {MAX_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1
    return nodes


def _expanded(node: yaml.Node, origin: str, max_nodes: int) -> None:
    """Size and depth of the tree the aliases expand to, computed once per node object."""
    memo: dict[int, tuple[int, int]] = {}
    busy: set[int] = set()

    def visit(n: yaml.Node, level: int) -> tuple[int, int]:
        key = id(n)
        if key in memo:
            return memo[key]
        if level > MAX_DEPTH + 1:
            raise ScenarioError(
                f"{origin}:{n.start_mark.line + 1}: aliases nest deeper than {MAX_DEPTH} levels"
            )
        if key in busy:
            raise ScenarioError(
                f"{origin}:{n.start_mark.line + 1}: an alias refers to its own anchor"
            )
        busy.add(key)
        size, depth = 1, 0
        if isinstance(n, yaml.MappingNode):
            children = [c for kv in n.value for c in kv]
        elif isinstance(n, yaml.SequenceNode):
            children = list(n.value)
        else:
            children = []
        for c in children:
            s, d = visit(c, level + 1)
            size, depth = size + s, max(depth, d)
            if size > max_nodes:
                raise ScenarioError(
                    f"{origin}:{n.start_mark.line + 1}: aliases expand to more than "
                    f"{max_nodes:,} YAML nodes"
                )
        if children or isinstance(n, yaml.CollectionNode):
            depth += 1
        if depth > MAX_DEPTH:
            raise ScenarioError(
                f"{origin}:{n.start_mark.line + 1}: aliases nest deeper than {MAX_DEPTH} levels"
            )
        busy.discard(key)
        memo[key] = (size, depth)
        return size, depth

    visit(node, 1)


def _walk(node: yaml.Node, path: tuple[Any, ...], out: Lines, origin: str) -> None:
    """Record the line of every key and item; refuse duplicate and non-scalar keys."""
    if isinstance(node, yaml.MappingNode):
        first: dict[Any, int] = {}
        for k, v in node.value:
            line = k.start_mark.line + 1
            if k.tag == _MERGE:
                _walk(v, path, out, origin)
                continue
            field = shown(".".join(map(str, path)) or "(top level)")
            if not isinstance(k, yaml.ScalarNode):
                raise ScenarioError(f"{origin}:{line}: {field}: a key must be a plain name")
            if k.value in first:
                dotted = shown(".".join(map(str, (*path, k.value))))
                raise ScenarioError(
                    f"{origin}:{line}: {dotted}: duplicate key (first at line {first[k.value]})"
                )
            first[k.value] = line
            key = (*path, k.value)
            out[key] = line
            _walk(v, key, out, origin)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            key = (*path, i)
            out[key] = v.start_mark.line + 1
            _walk(v, key, out, origin)


def load_bounded(
    text: str, origin: str, max_bytes: int = MAX_BYTES, max_nodes: int = MAX_NODES
) -> tuple[Any, Lines, bool]:
    """(data, line of every key and item, whether the text held a document at all);
    `ScenarioError` for text that breaks a bound or is not YAML."""
    if len(text) > max_bytes:
        raise ScenarioError(f"{origin}: larger than {max_bytes >> 20} MiB")
    try:
        nodes = _scan(text, origin, max_nodes)
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None, {}, nodes > 0
            _expanded(node, origin, max_nodes)
            lines: Lines = {}
            _walk(node, (), lines, origin)
            try:
                data = loader.construct_document(node)
            except (ValueError, TypeError, OverflowError, IndexError, KeyError) as exc:  # !!float x
                raise ScenarioError(
                    f"{origin}:1: a value does not match its YAML tag: {_one_line(exc)}"
                ) from None
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _yaml_problem(exc, origin, text) from None
    return data, lines, True


def parse_yaml_value(text: str, origin: str = "value") -> Any:
    """Parse one YAML scalar or flow value (as ``--set`` does): '0.1' → 0.1, '[1, 2]' → [1, 2].

    Bounded like a file (`load_bounded`); raises `ScenarioError`."""
    data, _, _ = load_bounded(text, origin)
    return data
