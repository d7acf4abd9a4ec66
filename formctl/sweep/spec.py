"""What a sweep is: its grid, seeds and base scenario (`SweepSpec`), its batch plan, its
fingerprint and its ``sweep.yaml`` document, built from the command line or from a folder to
resume.

A sweep is a **base scenario**, a **grid** (one list of values per swept dotted field, parsed by
`formctl.sweep.grid`; the points are their cartesian product, first parameter slowest) and a
list of **seeds**. Every point × seed is a *unit*; it runs the adaptive variant and, unless
``baseline`` is off, the baseline without Θ (`formctl.experiments.run.variants_of`) — same
seed, same noise, same disturbances.

Planning (`formctl.sweep.plan.plan`, re-exported). Units whose scenarios share
`formctl.loop.runner.shape_key` (robots, dt, duration, …) are grouped; each group is cut into the
fewest batches of at most ``batch_size`` simulated runs, so the memory of one batch stays bounded
while each batch is still one vectorised simulation over its batch axis; a run identical to an
earlier one (the baseline across μ) is not simulated again but shared. The plan is a pure
function of the grid, the seeds, the baseline flag and the batch size, which is what lets a
resume run exactly the missing batches (`formctl.sweep.run`).

``sweep.yaml`` (`SweepSpec.document`) holds the resolved base scenario, the grid, seeds,
baseline, the fingerprint, and what a resume needs (``batch_size``, ``source``, ``created``).
A resume whose base scenario, grid, seeds or baseline differ from the folder's
(`SweepSpec.fingerprint`) is refused (`formctl.sweep.resume.resume_spec`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from formctl.errors import InputError, ScenarioError
from formctl.loop import budget
from formctl.scenario import Scenario, scenario_with
from formctl.sweep.edge import EdgeSearch
from formctl.sweep.exec import Task
from formctl.sweep.grid import grid_size, parse_grid, resolve_param, short_name
from formctl.sweep.plan import RunId, plan
from formctl.sweep.point_scenarios import point_scenario

MAX_RUNS = 1_000_000  # points × seeds beyond which a sweep needs ``yes=True``
#: Scenarios (variants included) per batched simulation: enough to fill the compiled loop,
#: few enough that --workers threads share the batches of one grid evenly (a batch of
#: diverging points costs almost nothing: `formctl.kernels.sweep_block`).
DEFAULT_BATCH = 128
#: Batches each of W ≥ 2 local workers gets by default (`default_batch`).
BATCHES_PER_WORKER = 10
#: The smallest default batch: below it the Python around a batch outweighs the simulation.
MIN_BATCH = 16


def default_batch(runs: int, workers: int | None) -> int:
    """``--batch-size`` when none is given, for ``runs`` points × seeds: `DEFAULT_BATCH`, or on
    W ≥ 2 local workers about `BATCHES_PER_WORKER` batches each (at least `MIN_BATCH`
    scenarios). A batch of diverging points costs almost nothing, so with a few batches the last
    heavy ones leave a core idle: 1000 column3 μ points on 2 threads ran in 2.62–2.70 s as 8
    batches of 125 and 2.37–2.46 s as 20 of 50. ``points.csv`` does not depend on the batch
    size; the plan does, and a resume keeps the one in ``sweep.yaml``."""
    if workers is None or workers < 2:
        return DEFAULT_BATCH
    return max(MIN_BATCH, min(DEFAULT_BATCH, math.ceil(runs / (BATCHES_PER_WORKER * workers))))


SWEEP_YAML = "sweep.yaml"


# --------------------------------------------------------------------------------------------
# The sweep


@dataclass(frozen=True)
class Axis:
    """One swept field: its dotted name and its values (in the order given)."""

    param: str
    values: tuple[Any, ...]


@dataclass
class SweepSpec:
    """Everything that defines a sweep's results: base scenario, grid, seeds, baseline, batches.

    ``source`` records where the base came from ({"file": path | None, "set": [...]}) so a resume
    can re-read it and notice an edited scenario file. ``named``: the sweep's ``--name``,
    ``--tag`` and ``--note`` (`formctl.results.label.RunLabel.fields`), kept by a resume.
    """

    base: Scenario
    axes: list[Axis]
    seeds: list[int]
    baseline: bool = True
    batch_size: int = DEFAULT_BATCH
    source: dict[str, Any] = field(default_factory=lambda: {"file": None, "set": []})
    tasks: list[Task] = field(default_factory=list, repr=False, compare=False)
    #: the edge search (`formctl.sweep.edge`); the axes are then the other parameters
    edge: EdgeSearch | None = None
    #: shared run → the identical earlier run whose row it copies (set by `plan`)
    shared: dict[RunId, RunId] = field(default_factory=dict, repr=False, compare=False)
    named: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def params(self) -> list[str]:
        return [a.param for a in self.axes]

    @property
    def grid(self) -> dict[str, list[Any]]:
        return {a.param: list(a.values) for a in self.axes}

    @property
    def points(self) -> int:
        return math.prod(len(a.values) for a in self.axes)

    @property
    def label(self) -> str:
        """Folder name: ``<scenario>-<params>``, e.g. ``column3-mu`` or ``column3-mu-dt``."""
        edge = [f"{short_name(self.edge.param)}-edge"] if self.edge else []
        return "-".join([self.base.name, *edge, *(short_name(p) for p in self.params)])

    def assignments(self) -> Iterator[dict[str, Any]]:
        """The points in grid order, as {dotted field: value}."""
        for combo in itertools.product(*(a.values for a in self.axes)):
            yield dict(zip(self.params, combo, strict=True))

    def assignment(self, index: int) -> dict[str, Any]:
        """Point ``index`` (grid order) as {dotted field: value}, without listing the others."""
        combo = []
        for a in reversed(self.axes):
            index, r = divmod(index, len(a.values))
            combo.append(a.values[r])
        return dict(zip(self.params, reversed(combo), strict=True))

    def identity(self) -> dict[str, Any]:
        """What the fingerprint covers."""
        return {
            "base": self.base.model_dump(mode="json"),
            "grid": self.grid,
            "seeds": list(self.seeds),
            "baseline": self.baseline,
        } | ({"edge": self.edge.document()} if self.edge else {})

    @property
    def fingerprint(self) -> str:
        """16 hex digits of SHA-256 over the canonical JSON of base, grid, seeds and baseline."""
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def document(self, created: str) -> dict[str, Any]:
        """The content of sweep.yaml."""
        doc = self.identity()
        doc["fingerprint"] = self.fingerprint
        doc["batch_size"] = self.batch_size
        doc["source"] = self.source
        doc["created"] = created
        return doc | self.named


def _check_value(base: Scenario, param: str, value: Any) -> None:
    try:
        scenario_with(base, {param: value})
    except ScenarioError as exc:
        prefix = f"--set {param}={json.dumps(value)}: "
        problem = re.sub(r"^<[^>]*>:\d+: ", "", exc.problems[0].removeprefix(prefix))
        raise InputError(f"sweep {param}: value {value!r}: {problem}") from None


def build_spec(
    base: Scenario,
    tokens: Sequence[str],
    values: str | None = None,
    seeds: int = 1,
    baseline: bool = True,
    batch_size: int = DEFAULT_BATCH,
    yes: bool = False,
    source: dict[str, Any] | None = None,
    stored_grid: dict[str, list[Any]] | None = None,
    edge: EdgeSearch | None = None,
) -> SweepSpec:
    """Parse and validate a sweep: every field, every value and every point's scenario.

    With ``edge`` (`formctl.sweep.edge`) the tokens are the other parameters (possibly none)
    and only the adaptive variant runs.

    Raises `InputError` (exit 2) for an unknown field, an unreadable or invalid value, an empty
    grid, duplicate values, or more than `MAX_RUNS` points × seeds without ``yes``.
    """
    if seeds < 1:
        raise InputError(f"--seeds {seeds}: need at least one seed")
    if batch_size < 1:
        raise InputError(f"--batch-size {batch_size}: need at least one scenario per batch")
    if edge is not None:
        baseline = False
        _check_value(base, edge.param, edge.start[0])
        _check_value(base, edge.param, edge.start[-1])
        if base.controller.law == "none":
            raise InputError("--edge: the base scenario has controller.law none (no Θ)")
        if edge.param in [resolve_param(t.partition("=")[0]) for t in tokens]:
            raise InputError(f"sweep {edge.param}: swept and searched for an edge at once")
    variants = 2 if baseline else 1
    if stored_grid is None and tokens:
        runs = grid_size(tokens, values) * seeds if tokens else 0
        if runs > MAX_RUNS and not yes:
            raise InputError(
                f"sweep: {runs:,} runs (points × seeds) is over {MAX_RUNS:,}; pass --yes to run it"
            )
        # Before any value is made: the rows alone of 10^9 points do not fit in memory.
        budget.check(
            runs * variants * budget.ROW_BYTES,
            budget.MAX_SWEEP_BYTES,
            yes,
            f"sweep: {runs:,} runs (points × seeds) × {variants} variants",
            "sweep fewer points, or pass --yes",
        )
    axes = []
    parsed = parse_grid(tokens, values, stored_grid) if tokens or edge is None else []
    # A 1-D grid's point scenarios are its values' scenarios: `plan` validates each once and
    # names a bad one as its value, unless a duplicate (or --seeds with a seed sweep) comes
    # first, whose error the values before it decide, checked here as before.
    by_plan = len(parsed) == 1 and edge is None
    for param, vals in parsed:
        if not vals:
            raise InputError(f"sweep {param}: the value list is empty")
        seen: set[str] = set()
        twice = None
        for k, v in enumerate(vals):
            # a float's JSON is its repr (nan, inf aside, which only floats give): 5× cheaper
            key = repr(v) if type(v) is float else json.dumps(v, sort_keys=True)
            if key in seen:
                twice = k
                break
            seen.add(key)
        if not by_plan or twice is not None or (seeds > 1 and param == "seed"):
            for v in vals[: len(vals) if twice is None else twice]:
                _check_value(base, param, v)
            by_plan = False
        if twice is not None:
            raise InputError(f"sweep {param}: value {vals[twice]!r} appears twice")
        axes.append(Axis(param, tuple(vals)))
    if seeds > 1 and "seed" in [a.param for a in axes]:
        raise InputError("sweep seed: sweep the seed or use --seeds, not both")
    spec = SweepSpec(
        base,
        axes,
        [base.seed + i for i in range(seeds)],
        baseline,
        batch_size,
        source or {"file": None, "set": []},
        edge=edge,
    )
    if edge is not None:
        _check_edge(spec, edge, yes)
        return spec
    spec.tasks = plan(spec, as_values=by_plan)  # every point's scenario, validated once
    _check_budget(spec, yes)
    return spec


def _check_edge(spec: SweepSpec, edge: EdgeSearch, yes: bool) -> None:
    """Every point's scenario at both ends of the search, and the work of the search at most
    (the start values, then two edges' halvings per point) against the robot-tick limit."""
    per_point = len(edge.start) + 2 * edge.rounds_per_edge()
    work = 0
    for i, point in enumerate(spec.assignments()):
        for v in (edge.start[0], edge.start[-1]):
            s = point_scenario(spec.base, i, {**point, edge.param: v})
        work += s.time.ticks * s.formation.robots * per_point * len(spec.seeds)
    if work > budget.MAX_SWEEP_ROBOT_TICKS and not yes:
        raise InputError(
            f"sweep: up to {work:.3g} robot-ticks for the edge search is over "
            f"{budget.MAX_SWEEP_ROBOT_TICKS:.3g}; search fewer points, or pass --yes"
        )


def _check_budget(spec: SweepSpec, yes: bool) -> None:
    """Robot-ticks and memory (the rows kept, plus the largest batch) against the limits."""
    work = sum(t.work for t in spec.tasks)
    if work > budget.MAX_SWEEP_ROBOT_TICKS and not yes:
        raise InputError(
            f"sweep: {work:.3g} robot-ticks (ticks × robots × variants over every point × seed) "
            f"is over {budget.MAX_SWEEP_ROBOT_TICKS:.3g}, hours of computing; sweep fewer or "
            "shorter points, or pass --yes"
        )
    rows = sum(len(t.units) for t in spec.tasks) * (2 if spec.baseline else 1)
    batch = max((t.memory for t in spec.tasks), default=0)
    budget.check(
        rows * budget.ROW_BYTES + batch,
        budget.MAX_SWEEP_BYTES,
        yes,
        f"sweep: {rows:,} result rows and a batch of {batch / 1e9:.3g} GB",
        "lower --batch-size, sweep fewer points, or pass --yes",
    )
