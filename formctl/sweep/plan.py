"""The batch plan of a sweep, and the runs it shares: work is never done twice.

A sweep's *units* (point × seed) each need one run per variant (`variants_of`: the adaptive one
and, unless ``baseline`` is off, the baseline without Θ). Two runs whose **resolved scenarios
are identical once the fields they ignore are set aside** (`formctl.sweep.keys.run_key`) give
the same numbers, so only the first of them in grid order (its *owner*) is simulated; the others
are *shared*: their rows in ``points.csv`` are copies of the owner's row with their own point,
seed and swept values (`formctl.sweep.rows.add_shared`). The baseline of a μ sweep is the
example: it ignores μ, so a 41-point μ sweep runs 42 scenarios, not 82. The ledger holds the
owners' rows only; a resume re-plans and re-derives the shared ones, so the finished
``points.csv`` is byte-identical to a sweep that ran every run (tests/sweep/test_share.py holds
them equal).

What a run ignores (`formctl.sweep.keys.IGNORED`, by what the simulator reads): the scenario's
``name`` and ``description``, the real-robot sections (``drive``, a robot's ``port`` and
``tracker_id``), and the fields of the laws a variant does not run (`keys.LAW_IGNORED`): for
the baseline (``controller.law: none``) those of the adaptive contour and of integral action
(``controller.mu``, ``controller.theta_limit``, ``controller.ki``: with Θ ≡ 0 none enters the
loop), ``controller.ki`` for the adaptive law, ``controller.mu`` for the integral one.
Everything else counts, so a new scenario section is part of the key until it is listed there.

Batches. Units whose scenarios share `shape_key` form a group (first appearance order); a
group is cut into the fewest batches of at most ``batch_size`` simulated runs, of nearly equal
sizes, in grid order, a unit never split. The plan is a pure function of the spec (grid,
seeds, baseline, batch size), which is what lets a resume run exactly the missing batches.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from formctl.experiments.run import variant_names
from formctl.loop import budget
from formctl.loop.batch import geometry_key, shape_key
from formctl.scenario import Scenario, scenario_with
from formctl.sweep.exec import Task
from formctl.sweep.keys import DigestKeys, GridKeyError, GridKeys
from formctl.sweep.point_scenarios import PointScenarios, point_scenario

if TYPE_CHECKING:
    from formctl.sweep.spec import SweepSpec

#: (point, seed, variant) of one run.
RunId = tuple[int, int, str]
#: (point, seed, swept values (a dict, or a tuple in `Task.params` order), variants simulated)
#: of one unit.
Unit = tuple[int, int, Any, list[str]]


def plan(spec: SweepSpec, share: bool = True, as_values: bool = False) -> list[Task]:
    """The batches of a sweep, a pure function of the spec (resume relies on it); also sets
    ``spec.shared`` ({shared run: its owner}). ``share=False`` simulates every run (the
    reference the sharing is tested against). Every point's scenario is validated here, one at
    a time (none kept); ``as_values``: a 1-D sweep whose values were not checked on their own,
    whose errors name the value (`point_scenario`).

    The runs' keys come from the grid where it can key them (`GridKeys`), else from their
    scenarios' JSON (`DigestKeys`): the same owners either way (`formctl.sweep.keys`)."""
    grid = GridKeys.of(spec) if share else None
    if grid is not None:
        try:
            return _plan(spec, grid, as_values)
        except GridKeyError:
            pass
    return _plan(spec, DigestKeys(spec) if share else None, as_values)


def _plan(spec: SweepSpec, keys: GridKeys | DigestKeys | None, as_values: bool) -> list[Task]:
    """`plan` with the run keys of ``keys`` (None: no run shared).

    Runs are numbered in grid order (point, seed, variant); their owners are found at the end
    (``keys.owners``), each point's cost is four numbers in arrays (`_Costs`), the runs' point,
    seed and variant too, and each unit's tuple is rewritten in place once its simulated
    variants are known: about 40 bytes a run while planning, where a dictionary of keys and
    one of costs took some 420 bytes a point of a 10⁶-point plan."""
    n = spec.points
    costs = _Costs(n)
    # per group: its units (point, seed, values, the point's variant names) and the number of
    # each unit's first run
    groups: dict[tuple[object, ...], tuple[list[Unit], array[int]]] = {}
    run_point, run_seed, run_name = array("q"), array("q"), array("B")  # name: in `variant`
    variant: dict[str, int] = {}
    lists: dict[tuple[str, ...], list[str]] = {}
    points = PointScenarios(spec.base, spec.params)
    for i, point in enumerate(spec.assignments()):
        s = points(point) or point_scenario(spec.base, i, point, as_values)
        names = variant_names(s, spec.baseline)
        names = lists.setdefault(tuple(names), names)
        costs.set(i, s)
        group, firsts = groups.setdefault(shape_key(s), ([], array("q")))
        if keys is not None:
            keys.add(point, s)
        name_ids = [variant.setdefault(n, len(variant)) for n in names]
        values = tuple(point.values())  # in spec.params' order (`Task.params`)
        for seed in spec.seeds:
            group.append((i, seed, values, names))
            firsts.append(len(run_point))
            for name_id in name_ids:
                run_point.append(i)
                run_seed.append(seed)
                run_name.append(name_id)
    runs = len(run_point)
    named = list(variant)
    every = np.arange(runs)
    owner = every if keys is None else keys.owners(run_point, run_seed, run_name, named)
    owns = owner == every
    is_owner = owns.tolist()
    mine_of: dict[tuple[str, ...], list[str]] = {}
    units: list[list[Unit]] = []
    for group, firsts in groups.values():
        for u, ((i, seed, values, names), first) in enumerate(zip(group, firsts, strict=True)):
            mine = tuple(n for k, n in enumerate(names) if is_owner[first + k])
            group[u] = (i, seed, values, mine_of.setdefault(mine, list(mine)))  # in place
        units.append(group)
    del groups, is_owner
    moved = np.flatnonzero(~owns).tolist()
    ids: dict[int, RunId] = {}  # one tuple per owner, however many runs it serves
    spec.shared = {
        (run_point[k], run_seed[k], named[run_name[k]]): ids.setdefault(
            o, (run_point[o], run_seed[o], named[run_name[o]])
        )
        for k, o in zip(moved, owner[moved].tolist(), strict=True)
    }
    return _tasks(spec.base, units, costs, spec.batch_size, spec.baseline, 0, spec.params)


class _Costs:
    """Per point: robot-ticks and lanes of one run, its geometry and path-table bytes, as
    `_tasks` reads them (``costs[i]``), held in arrays (a geometry string per distinct path)."""

    def __init__(self, n: int):
        self.work = np.zeros(n, np.int64)
        self.lanes = np.zeros(n, np.int64)
        self.path = np.zeros(n, np.int64)
        self.geo = np.zeros(n, np.int32)
        self._geos: dict[str, int] = {}
        self._names: list[str] = []
        self._last: tuple[object, object, int, int] | None = None

    def set(self, i: int, s: Scenario) -> None:
        robots = s.formation.robots
        # The last point's sections, kept by their objects: a sweep's points share untouched
        # sections with the base (`formctl.scenario.overrides`), so their geometry is not rebuilt.
        last = self._last
        if last is None or last[0] is not s.trajectory or last[1] is not s.formation:
            key = geometry_key(s)
            g = self._geos.get(key)
            if g is None:
                g = self._geos[key] = len(self._names)
                self._names.append(key)
            last = self._last = (s.trajectory, s.formation, g, budget.path_bytes(s))
        self.work[i], self.lanes[i] = s.time.ticks * robots, robots
        self.geo[i], self.path[i] = last[2], last[3]

    def __getitem__(self, i: int) -> tuple[int, int, str, int]:
        return (
            int(self.work[i]),
            int(self.lanes[i]),
            self._names[int(self.geo[i])],
            int(self.path[i]),
        )


def pack(
    base: Scenario, units: Sequence[Unit], batch_size: int, baseline: bool, start: int = 0
) -> list[Task]:
    """Batches for arbitrary units (the rounds of an edge search, `formctl.sweep.edge`): grouped
    by `shape_key` and cut as `plan` cuts a grid's, numbered from ``start``."""
    groups: dict[tuple[object, ...], list[Unit]] = {}
    costs = _Costs(len(units))
    for k, (_, seed, values, names) in enumerate(units):
        s = scenario_with(base, values)
        costs.set(k, s)
        groups.setdefault(shape_key(s), []).append((k, seed, values, names))
    tasks = _tasks(base, list(groups.values()), costs, batch_size, baseline, start)
    for t in tasks:  # back from unit numbers to the units' own points
        t.units = [(units[k][0], seed, values) for k, seed, values in t.units]
    return tasks


def _tasks(
    base: Scenario,
    groups: list[list[Unit]],
    cost: _Costs,
    batch_size: int,
    baseline: bool,
    start: int = 0,
    params: Sequence[str] = (),
) -> list[Task]:
    """Each group cut into batches (`_cut`) with their work, memory and row estimates; a batch's
    ``variants`` are the units' own lists (`plan` shares one per combination: no one changes
    them)."""
    tasks: list[Task] = []
    for units in groups:
        for chunk in _cut(units, batch_size):
            runs = [(cost[p], len(names)) for p, _, _, names in chunk]
            paths = {c[2]: c[3] for c, k in runs if k}
            memory = sum(c[1] * k for c, k in runs) * budget.LANE_BYTES + sum(paths.values())
            tasks.append(
                Task(
                    start + len(tasks),
                    base,
                    [(p, seed, values) for p, seed, values, _ in chunk],
                    baseline,
                    work=sum(c[0] * k for c, k in runs),
                    memory=memory,
                    rows=sum(k for _, k in runs),
                    variants=[names for *_, names in chunk],
                    params=tuple(params),
                )
            )
    return tasks


def _cut(units: Sequence[tuple[Any, Any, Any, list[str]]], size: int) -> list[list[Any]]:
    """Consecutive chunks of at most ``size`` runs (at least one unit each), the fewest such
    chunks, of nearly equal run counts."""
    total = sum(len(u[3]) for u in units)
    n = max(math.ceil(total / size), 1)
    target = max(math.ceil(total / n), 1)
    chunks: list[list[Any]] = [[]]
    runs = 0
    for u in units:
        k = len(u[3])
        if chunks[-1] and runs + k > target:
            chunks.append([])
            runs = 0
        chunks[-1].append(u)
        runs += k
    return chunks
