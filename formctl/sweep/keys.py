"""The run keys of a sweep's plan: which runs are identical (`formctl.sweep.plan`).

A run's key is `run_key`: the canonical JSON of its resolved scenario with the fields it ignores
set aside (`IGNORED`, `ROBOT_IGNORED`, `LAW_IGNORED`), its seed last. The plan finds each run's
owner, the first run in grid order with the same key, in one of two ways:

* `DigestKeys`, for any sweep: each run's key text, assembled from the JSON of its sections
  (`_KeyText`), kept as a 16-byte BLAKE2b digest; 12 µs a variant of a μ point.
* `GridKeys`, for a grid over fields of sections (not ``controller.law``, which a validator
  rewrites): two runs of one variant and seed have equal keys exactly when their points'
  scenarios hold equal values in every swept field the variant does not ignore. Everything
  else in their scenarios is the base's, and JSON writes distinct numbers, bools and strings
  of one type distinctly (a non-finite float aside: pydantic writes NaN and ±inf alike as
  null). So the key is a number: the variant, the seed and the point's kept values on the axes
  the variant reads, numbered per axis, in mixed radix, computed for every run at once with
  numpy. The owners are those `DigestKeys` gives (tests/sweep/test_plan_keys.py holds the plans
  equal), for 1–2 µs a point instead of 12 µs a variant.

`GridKeys` declines (`GridKeyError`) where a kept value is not one it can key (a non-finite
float, a list, one value kept as two different ones); the plan then starts again with
`DigestKeys`.
"""

from __future__ import annotations

import hashlib
import math
import operator
from array import array
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel

from formctl.experiments.run import VARIANT_OF_LAW, variants_of
from formctl.scenario import Scenario
from formctl.scenario.overrides import COUPLED
from formctl.sweep.point_scenarios import section_leaf

if TYPE_CHECKING:
    from formctl.sweep.spec import SweepSpec

#: Fields no run reads from the simulator's point of view: (section path, field).
IGNORED: tuple[tuple[str, ...], ...] = (("name",), ("description",), ("drive",))
#: Fields of each robot entry only the real-robot loop reads.
ROBOT_IGNORED = ("port", "tracker_id")
#: Fields a variant without Θ ignores.
NON_ADAPTIVE_IGNORED = ("mu", "theta_limit", "ki")
#: Fields each law ignores (`NON_ADAPTIVE_IGNORED` for none: with Θ ≡ 0 neither enters).
LAW_IGNORED = {"none": NON_ADAPTIVE_IGNORED, "adaptive": ("ki",), "integral": ("mu",)}


def run_key(s: Scenario) -> bytes:
    """Canonical JSON of what a run of ``s`` depends on (`IGNORED` left out), its seed last:
    equal keys, equal results. Serialised by pydantic in the models' field order (the same for
    every scenario), a tenth of the cost of dumping to Python and sorting keys through
    ``json``; JSON is one-to-one on the values, so distinct runs never share a key."""
    return s.model_dump_json(exclude=_ignored(s)).encode() + b"/seed=%d" % s.seed


def _digests(s: Scenario, seeds: Sequence[int], text: _KeyText | None = None) -> list[bytes]:
    """`run_key` of ``s`` with each of ``seeds``, as 16-byte BLAKE2b digests (a sweep of 10⁶ runs
    keeps one per owner: 16 bytes, not the few kB of the JSON), serialising ``s`` once (through
    ``text``'s cache of sections when given)."""
    body = text(s) if text is not None else s.model_dump_json(exclude=_ignored(s)).encode()
    return [hashlib.blake2b(body + b"/seed=%d" % seed, digest_size=16).digest() for seed in seeds]


class _KeyText:
    """`run_key`'s JSON without the seed, assembled from the JSON of each top-level field, the
    last one of each field kept with its object: the points of a sweep share their untouched
    sections with the base (`formctl.scenario.overrides`), so a μ sweep serialises one section a
    point, not the whole scenario (5 µs, not 20), and holds one section's text per field, however
    many points. Pydantic writes a model as ``{"field":value,…}`` in field order with no spaces,
    so the pieces join to its very text (tests/sweep/test_share.py holds them equal)."""

    def __init__(self) -> None:
        self._fields = tuple(Scenario.model_fields)
        # (law, has robots) -> the fields' state: `_ignored`, the kept fields' ``exclude``, their
        # getter, and the last values seen with their JSON pieces
        self._kept: dict[tuple[str, bool], _FieldTexts] = {}

    def __call__(self, s: Scenario) -> bytes:
        which = (s.controller.law, bool(s.robots))
        state = self._kept.get(which)
        if state is None:
            state = self._kept[which] = _FieldTexts(_ignored(s), self._fields)
        values = state.get(s)
        last = state.values
        parts = list(state.parts)
        for k in [k for k, (a, b) in enumerate(zip(values, last, strict=True)) if a is not b]:
            text = _field_json(values[k], state.excludes[k])
            if text is None:
                return s.model_dump_json(exclude=state.ignored).encode()
            parts[k] = state.heads[k] + text
        state.values, state.parts = values, parts
        return b"{" + b",".join(parts) + b"}"


class _FieldTexts:
    """`_KeyText`'s state for one set of ignored fields: which fields it writes, with what
    ``exclude``, and the last value of each with its JSON piece (``"name":…``)."""

    def __init__(self, ignored: dict[str, Any], fields: Sequence[str]):
        self.ignored = ignored
        names = [n for n in fields if ignored.get(n) is not True]
        self.excludes = [ignored.get(n) for n in names]
        self.heads = [b'"%s":' % n.encode() for n in names]
        self.get = operator.attrgetter(*names)
        self.values: tuple[object, ...] = (_UNSEEN,) * len(names)
        self.parts: list[bytes] = [b""] * len(names)


#: A value no field holds: `_FieldTexts` has seen none yet.
_UNSEEN = object()


def _field_json(value: object, exclude: Any) -> bytes | None:
    """One top-level field's JSON as pydantic writes it within the scenario (``exclude`` as
    `_ignored` gives it for that field); None for a field that is neither a section nor a list
    of them (none is, today), which the whole scenario's serialisation then writes."""
    if isinstance(value, BaseModel):
        return value.model_dump_json(exclude=exclude).encode()
    if isinstance(value, list) and all(isinstance(r, BaseModel) for r in value):  # robots
        inner = exclude["__all__"] if exclude else None
        return b"[" + b",".join(r.model_dump_json(exclude=inner).encode() for r in value) + b"]"
    return None


def _ignored(s: Scenario) -> dict[str, Any]:
    """`IGNORED` as pydantic's ``exclude`` for ``s`` (the seed, too: `run_key` appends it)."""
    out: dict[str, Any] = {name: True for (name,) in IGNORED}
    out["seed"] = True
    if s.robots:
        out["robots"] = {"__all__": set(ROBOT_IGNORED)}
    out["controller"] = set(LAW_IGNORED[s.controller.law])
    return out


class GridKeyError(Exception):
    """A grid `GridKeys` cannot key: a kept value it cannot number, or keys beyond int64."""


class DigestKeys:
    """Run keys as 16-byte digests of `run_key`'s text, for any sweep: ``add`` a point's runs
    (its seeds, each with its variants, in the plan's run order), then ``owners``."""

    def __init__(self, spec: SweepSpec):
        self._spec = spec
        self._text = _KeyText()
        self._digests = bytearray()

    def add(self, point: dict[str, Any], s: Scenario) -> None:
        variants = variants_of(s, self._spec.baseline)[1]
        keys = [_digests(v, self._spec.seeds, self._text) for v in variants]
        for j in range(len(self._spec.seeds)):
            for key_of in keys:
                self._digests += key_of[j]

    def owners(
        self, run_point: array[int], run_seed: array[int], run_name: array[int], named: list[str]
    ) -> np.ndarray:
        """Per run, the number of the first run with its key (itself when it is the first)."""
        keys = np.frombuffer(bytes(self._digests), dtype=[("hi", ">u8"), ("lo", ">u8")])
        return _first(keys)


class GridKeys:
    """Run keys from the grid: (variant, seed, the point's values on the axes the variant
    reads) as one number (see the module's docstring). ``of(spec)``: None for a sweep it cannot
    key (no axis, a field outside the sections or one a validator rewrites from another:
    `COUPLED`, a value that is not a number, a bool, a string or null); ``add`` raises
    `GridKeyError` for a point whose scenario keeps a value it cannot key.

    A value is keyed as validation keeps it: ``scale=0.5,1`` is kept as 0.5 and 1.0, and
    ``1`` and ``1.0`` on one axis are one value (one run), as their scenarios are one."""

    def __init__(self, spec: SweepSpec):
        self._spec = spec
        self._get = [operator.attrgetter(p) for p in spec.params]
        self._values = [a.values for a in spec.axes]
        # the last point's place on each axis (grid order: the last axis fastest)
        self._index = [0] * len(spec.axes)
        self._index[-1] = -1
        # per axis: the number of each value kept otherwise than given (by its place); a value
        # kept as given is numbered by its place
        self._number: list[dict[int, int]] = [{} for _ in spec.axes]
        # per axis, once a value is kept otherwise: every value's (type, repr) -> its number
        self._numbers: list[dict[tuple[type, str], int] | None] = [None] * len(spec.axes)

    @classmethod
    def of(cls, spec: SweepSpec) -> GridKeys | None:
        params = spec.params
        if not params or any(p in COUPLED or section_leaf(p) is None for p in params):
            return None
        if any(type(v) not in _PLAIN for a in spec.axes for v in a.values):
            return None
        return cls(spec)

    def add(self, point: dict[str, Any], s: Scenario) -> None:
        """The next point of the grid (in grid order) and its validated scenario."""
        index = self._index
        k = len(index) - 1
        index[k] += 1
        while k and index[k] == len(self._values[k]):
            index[k] = 0
            k -= 1
            index[k] += 1
        for k, (get, value) in enumerate(zip(self._get, point.values(), strict=True)):
            kept = get(s)
            kind = type(kept)
            if kind is float and not math.isfinite(kept):
                raise GridKeyError  # pydantic writes NaN and ±inf alike
            number = self._number[k]
            if kept is value or (kind is type(value) and repr(kept) == repr(value)):
                if number and index[k] in number:  # one value kept as two
                    raise GridKeyError
                continue
            if kind not in _PLAIN:
                raise GridKeyError
            mine = self._number_of(k, kind, kept)
            if number.setdefault(index[k], mine) != mine:  # one value kept as two
                raise GridKeyError

    def _number_of(self, k: int, kind: type, kept: Any) -> int:
        numbers = self._numbers[k]
        if numbers is None:
            numbers = {(type(v), repr(v)): j for j, v in enumerate(self._values[k])}
            self._numbers[k] = numbers
        return numbers.setdefault((kind, repr(kept)), len(numbers))

    def owners(
        self, run_point: array[int], run_seed: array[int], run_name: array[int], named: list[str]
    ) -> np.ndarray:
        """Per run (its point, seed and variant, ``named[run_name[k]]``, in run order), the
        number of the first run with its key."""
        spec = self._spec
        shape = [len(values) for values in self._values]
        index = np.unravel_index(np.frombuffer(run_point, np.int64), shape)
        kept, sizes = [], []
        for k, n in enumerate(shape):
            numbers = np.arange(n)
            for place, number in self._number[k].items():
                if number < n and number in self._number[k]:  # kept as a value kept otherwise
                    raise GridKeyError
                numbers[place] = number
            kept.append(numbers[index[k]])
            known = self._numbers[k]
            sizes.append(n if known is None else len(known))
        seeds, seed = np.unique(np.frombuffer(run_seed, np.int64), return_inverse=True)
        seed = seed.ravel()
        name = np.frombuffer(run_name, np.uint8)
        values = math.prod(sizes)
        if len(named) * len(seeds) * values >= 2**63:  # beyond int64: the digests key them
            raise GridKeyError
        key = np.empty(len(name), np.int64)  # < variants × seeds × values
        law_of = {variant: law for law, variant in VARIANT_OF_LAW.items()}
        for v, variant in enumerate(named):
            read = [k for k, p in enumerate(spec.params) if not ignored_by(p, law_of[variant])]
            mine = name == v
            at = (
                np.ravel_multi_index([kept[k][mine] for k in read], [sizes[k] for k in read])
                if read
                else 0
            )
            key[mine] = (v * len(seeds) + seed[mine]) * values + at
        return _first(key)


#: The types of values `GridKeys` keys: JSON writes distinct ones of a type distinctly.
_PLAIN = (float, int, bool, str, type(None))


def ignored_by(param: str, law: str) -> bool:
    """Whether a run of ``law`` ignores the dotted field ``param`` (`IGNORED`, `LAW_IGNORED`)."""
    top, _, rest = param.partition(".")
    return (top,) in IGNORED or (top == "controller" and rest in LAW_IGNORED[law])


def _first(keys: np.ndarray) -> np.ndarray:
    """Per key (in run order), the number of the first run with an equal key."""
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return np.asarray(first[inverse.ravel()], np.int64)
