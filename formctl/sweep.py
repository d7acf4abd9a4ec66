"""Parameter sweeps: grids of scenario variants run as batched simulations, resumable.

A sweep is a **base scenario**, a **grid** (one list of values per swept dotted field; the points
are their cartesian product, first parameter slowest) and a list of **seeds**. Every point × seed
is a *unit*; it runs the adaptive variant and, unless ``baseline`` is off, the baseline without Θ
(`formctl.experiment.variants_of`) — same seed, same noise, same disturbances.

Grid syntax (``formctl sweep`` arguments)::

    mu                           shorthand with its default values (`DEFAULT_VALUES`)
    mu=0.01,0.05,0.1             comma list (each item read as YAML; brackets keep their commas)
    controller.mu=logspace(-4,0,41)   41 values 10^-4 … 10^0, log-spaced (numpy's convention)
    disturbance.scale=0:4:41     41 values 0 … 4, evenly spaced (ints when start/stop/step are)

Shorthands (`SHORTHANDS`): mu, dt, spacing, speed, noise (position noise std) and scale. Any
other dotted field of the scenario can be swept (``controller.differentiator.tau``,
``robots.0.axle``); unknown names get a "did you mean".

Execution. Units whose scenarios share `formctl.runner.shape_key` (robots, dt, duration, …) are
grouped; each group is cut into batches of at most ``batch_size`` scenarios (variants included),
so the memory of one batch stays bounded (≈0.6 MB per scenario for column3) while each batch is
still one vectorised simulation over its batch axis. Batches run in this process, or on any
`concurrent.futures.Executor`: `open_executor` gives a local ``ProcessPoolExecutor``
(``--workers``) or a Dask cluster's ``Client(address).get_executor()`` (``--scheduler``).

Results (`formctl.results.ResultFolder`, ``results/sweeps/<scenario>-<params>/<stamp>/``):

* ``sweep.yaml`` — written first: the resolved base scenario, the grid, seeds, baseline, the
  fingerprint, and what a resume needs (``batch_size``, ``source``, ``created``);
* ``ledger.jsonl`` — one flushed JSON line per finished batch:
  ``{"batch": i, "points": [...], "seeds": [...], "units": [[point, seed], ...], "rows": [...]}``
  where rows are the `points.csv` rows of that batch;
* ``points.csv`` — one row per point × seed × variant (sorted), `formctl.sweep_analysis`;
* ``sweep.png`` / ``seeds.png`` — `formctl.sweep_plots`; ``summary.json`` last.

Resume. The batch plan is a pure function of the grid, the seeds, the baseline flag and the batch
size, so ``--resume`` re-plans, skips the batches in the ledger and runs exactly the missing ones:
the final ``points.csv`` is identical to an uninterrupted sweep's. A resume whose base scenario,
grid, seeds or baseline differ from the folder's (`SweepSpec.fingerprint`) is refused.

Metrics of a diverged variant are left empty in the rows (they would describe only the ticks
before it diverged); its ``diverged``, ``diverged_at_s`` and verdicts are kept.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import math
import re
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, get_args, get_origin

import numpy as np
import yaml
from pydantic import BaseModel

from formctl.errors import InputError, RunError, ScenarioError
from formctl.experiment import variants_of
from formctl.results import ResultFolder
from formctl.runner import shape_key, simulate
from formctl.scenario import Scenario, load_scenario, parse_yaml_value, scenario_with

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

MAX_RUNS = 1_000_000  # points × seeds beyond which a sweep needs ``yes=True``
DEFAULT_BATCH = 512  # scenarios (variants included) per batched simulation

SWEEP_YAML = "sweep.yaml"
LEDGER = "ledger.jsonl"

Progress = Callable[[float, int], None]  # (units done, possibly fractional; units in total)


# --------------------------------------------------------------------------------------------
# Field names


def _close(word: str, choices: Sequence[str]) -> str | None:
    import difflib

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
    name = name.strip()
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
        return [_tidy(v) for v in np.logspace(lo, hi, n)]
    if re.fullmatch(r"[^,\[\]{}]*:[^,\[\]{}]*:[^,\[\]{}]*", text) and "'" not in text:
        a, b, _ = text.split(":")
        lo, hi = _number(a, what), _number(b, what)
        step = (hi - lo) / (n - 1) if n > 1 else 0.0
        ints = all(re.fullmatch(r"\s*[-+]?\d+\s*", s) for s in (a, b)) and step == int(step)
        if ints:
            return [int(lo) + int(step) * i for i in range(n)]
        return [_tidy(v) for v in np.linspace(lo, hi, n)]
    values = []
    for item in _split_top(text):
        if not item:
            raise InputError(f"{what}: empty item in {text!r}")
        try:
            values.append(parse_yaml_value(item))
        except yaml.YAMLError:
            raise InputError(f"{what}: cannot read {item!r}") from None
    return values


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
    can re-read it and notice an edited scenario file.
    """

    base: Scenario
    axes: list[Axis]
    seeds: list[int]
    baseline: bool = True
    batch_size: int = DEFAULT_BATCH
    source: dict[str, Any] = field(default_factory=lambda: {"file": None, "set": []})
    tasks: list[Task] = field(default_factory=list, repr=False, compare=False)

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
        return "-".join([self.base.name, *(short_name(p) for p in self.params)])

    def assignments(self) -> Iterator[dict[str, Any]]:
        """The points in grid order, as {dotted field: value}."""
        for combo in itertools.product(*(a.values for a in self.axes)):
            yield dict(zip(self.params, combo, strict=True))

    def identity(self) -> dict[str, Any]:
        """What the fingerprint covers."""
        return {
            "base": self.base.model_dump(mode="json"),
            "grid": self.grid,
            "seeds": list(self.seeds),
            "baseline": self.baseline,
        }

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
        return doc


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


def _grid_size(tokens: Sequence[str], values: str | None) -> int:
    total = 1
    for token in tokens:
        name, eq, text = token.partition("=")
        param = resolve_param(name)
        spec = text if eq else values if values is not None else DEFAULT_VALUES.get(param, "x")
        total *= value_count(spec, f"sweep {param}")
    return total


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
) -> SweepSpec:
    """Parse and validate a sweep: every field, every value and every point's scenario.

    Raises `InputError` (exit 2) for an unknown field, an unreadable or invalid value, an empty
    grid, duplicate values, or more than `MAX_RUNS` points × seeds without ``yes``.
    """
    if seeds < 1:
        raise InputError(f"--seeds {seeds}: need at least one seed")
    if batch_size < 1:
        raise InputError(f"--batch-size {batch_size}: need at least one scenario per batch")
    if stored_grid is None:
        runs = _grid_size(tokens, values) * seeds if tokens else 0
        if runs > MAX_RUNS and not yes:
            raise InputError(
                f"sweep: {runs:,} runs (points × seeds) is over {MAX_RUNS:,}; pass --yes to run it"
            )
    axes = []
    for param, vals in parse_grid(tokens, values, stored_grid):
        if not vals:
            raise InputError(f"sweep {param}: the value list is empty")
        seen: list[Any] = []
        for v in vals:
            if v in seen:
                raise InputError(f"sweep {param}: value {v!r} appears twice")
            seen.append(v)
            _check_value(base, param, v)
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
    )
    spec.tasks = plan(spec)  # builds every point's scenario: combinations can break rules too
    return spec


# --------------------------------------------------------------------------------------------
# Planning and running batches


@dataclass
class Task:
    """One batch: units (point index, seed, the point's field values) of one shape group."""

    index: int
    base: Scenario
    units: list[tuple[int, int, dict[str, Any]]]
    baseline: bool

    @property
    def points(self) -> list[int]:
        return sorted({p for p, _, _ in self.units})


def _point_scenario(base: Scenario, index: int, point: dict[str, Any]) -> Scenario:
    """The scenario of one grid point; an invalid combination is an `InputError` naming it."""
    try:
        return scenario_with(base, point)
    except ScenarioError as exc:
        problem = exc.problems[0]
        for key, value in point.items():
            problem = problem.removeprefix(f"--set {key}={json.dumps(value)}: ")
        problem = re.sub(r"^<[^>]*>:\d+: ", "", problem)
        what = ", ".join(f"{k}={v!r}" for k, v in point.items())
        raise InputError(f"sweep point {index} ({what}): {problem}") from None


def _unit_variants(point_scenario: Scenario, baseline: bool) -> int:
    return len(variants_of(point_scenario, baseline)[0])


def plan(spec: SweepSpec) -> list[Task]:
    """The batches of a sweep, a pure function of the spec (resume relies on it).

    Units are grouped by `shape_key` (first appearance order); each group is cut into the fewest
    batches of at most ``batch_size`` scenarios, of nearly equal sizes, in grid order.
    """
    groups: dict[tuple[object, ...], list[tuple[int, int, dict[str, Any]]]] = {}
    width: dict[tuple[object, ...], int] = {}
    for i, point in enumerate(spec.assignments()):
        s = _point_scenario(spec.base, i, point)
        key = shape_key(s)
        width.setdefault(key, _unit_variants(s, spec.baseline))
        groups.setdefault(key, []).extend((i, seed, point) for seed in spec.seeds)
    tasks: list[Task] = []
    for key, units in groups.items():
        per = max(spec.batch_size // width[key], 1)  # units per batch at most
        n = math.ceil(len(units) / per)
        size = math.ceil(len(units) / n)
        for j in range(n):
            chunk = units[j * size : (j + 1) * size]
            if chunk:
                tasks.append(Task(len(tasks), spec.base, chunk, spec.baseline))
    return tasks


class BatchInterrupted(KeyboardInterrupt):
    """A batch's simulation was stopped (Ctrl-C, SIGTERM) before its last tick."""


_KEEP_WHEN_DIVERGED = {"diverged", "diverged_at_s", "pass", "formation_pass", "path_pass"}


def _clean(row: dict[str, object]) -> dict[str, Any]:
    """JSON-ready metrics: numpy scalars → Python, non-finite → None, diverged → errors blank."""
    diverged = bool(row.get("diverged"))
    out: dict[str, Any] = {}
    for key, value in row.items():
        v: Any = value.item() if isinstance(value, np.generic) else value
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        if diverged and key not in _KEEP_WHEN_DIVERGED and not isinstance(v, bool):
            v = None
        out[key] = v
    return out


def run_task(
    task: Task, progress: Callable[[int, int], None] | None = None
) -> list[dict[str, Any]]:
    """Simulate one batch (no time series kept) → its rows: point, seed, variant, the swept
    values, then the group metrics of `LoopResult.summary`. Runs in any process."""
    scenarios: list[Scenario] = []
    labels: list[tuple[int, int, str, dict[str, Any]]] = []
    for point, seed, values in task.units:
        s = scenario_with(task.base, values)
        if s.seed != seed:
            s = s.model_copy(update={"seed": seed})
        names, variants = variants_of(s, task.baseline)
        scenarios.extend(variants)
        labels.extend((point, seed, n, values) for n in names)
    result = simulate(scenarios, keep=False, progress=progress)
    if result.interrupted:
        raise BatchInterrupted(f"batch {task.index} interrupted")
    rows = []
    for (point, seed, name, values), metrics in zip(labels, result.summary(), strict=True):
        row: dict[str, Any] = {"point": point, "seed": seed, "variant": name}
        row.update(values)
        row.update(_clean(metrics))
        rows.append(row)
    return rows


def _ignore_sigint() -> None:  # pragma: no cover - runs in pool workers
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def open_executor(
    workers: int | None = None, scheduler: str | None = None
) -> Iterator[Executor | None]:
    """None (run in this process), a local process pool of ``workers``, or a Dask cluster.

    The Dask client is imported only here, and only for ``scheduler``; connecting happens before
    anything is written. Pool workers ignore SIGINT: the main process decides what an interrupt
    means and stops them (`stop_executor`).
    """
    if workers is not None and scheduler is not None:
        raise InputError("--workers and --scheduler exclude each other: pick one")
    if scheduler is not None:
        try:
            import distributed
        except ImportError:
            raise InputError(
                "--scheduler needs Dask's distributed client: pip install 'formctl[dask]'"
            ) from None
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise RunError(f"--scheduler {scheduler}: cannot connect: {exc}") from None
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    if workers is None:
        yield None
        return
    if workers < 1:
        raise InputError(f"--workers {workers}: need at least one worker")
    import multiprocessing

    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_ignore_sigint,
    )
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def stop_executor(executor: Executor, futures: Sequence[Future[Any]]) -> None:
    """Cancel what has not started and stop what runs: a pool's worker processes are
    terminated (their batches are lost and re-run on resume); Dask tasks are cancelled."""
    for f in futures:
        f.cancel()
    if isinstance(executor, ProcessPoolExecutor):
        procs = list((getattr(executor, "_processes", None) or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(5)
    else:
        executor.shutdown(wait=False)


def execute(
    tasks: Sequence[Task],
    on_done: Callable[[Task, list[dict[str, Any]]], None],
    executor: Executor | None = None,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Run tasks in this process (in order) or on ``executor`` (as they complete), handing each
    finished batch to ``on_done``. ``progress(units_done_in_running_batch)`` is called during
    in-process batches. A failed batch raises `RunError`; an interrupt propagates."""
    if executor is None:
        for task in tasks:
            n = len(task.units)

            def tick(k: int, total: int, n: int = n) -> None:
                if progress is not None and k < total:  # the batch's end is on_done's to tell
                    progress(n * k / total)

            on_done(task, run_task(task, tick if progress is not None else None))
        return
    futures = {executor.submit(run_task, task): task for task in tasks}
    try:
        for fut in as_completed(futures):
            task = futures[fut]
            try:
                rows = fut.result()
            except KeyboardInterrupt:
                raise
            except Exception as exc:
                raise RunError(
                    f"batch {task.index} failed: {type(exc).__name__}: {exc}".rstrip(": ")
                ) from None
            on_done(task, rows)
    except BaseException:
        stop_executor(executor, list(futures))
        raise


# --------------------------------------------------------------------------------------------
# Sweep folders


@dataclass
class SweepOutcome:
    """Where a sweep was written, its summary and whether it finished."""

    folder: Path
    summary: dict[str, Any]
    status: str  # complete | interrupted
    error: RunError | None = None


def read_ledger(folder: ResultFolder) -> dict[int, dict[str, Any]]:
    """Finished batches of a sweep folder by index; a torn last line (a kill mid-write) is cut."""
    path = folder.path / LEDGER
    if not path.exists():
        return {}
    done: dict[int, dict[str, Any]] = {}
    for entry in folder.read_lines(LEDGER):
        if isinstance(entry, dict) and "batch" in entry and "rows" in entry:
            done[int(entry["batch"])] = entry
    return done


def load_document(path: str | Path) -> tuple[ResultFolder, dict[str, Any]]:
    """An existing sweep folder and its sweep.yaml (for ``--resume``)."""
    p = Path(path)
    doc_path = p / SWEEP_YAML
    if not p.is_dir():
        raise InputError(f"--resume {path}: no such folder")
    if not doc_path.exists():
        raise InputError(f"--resume {path}: not a sweep folder (no {SWEEP_YAML})")
    try:
        doc = yaml.safe_load(doc_path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise InputError(f"--resume {path}: {SWEEP_YAML} is unreadable: {exc}") from None
    need = {"base", "grid", "seeds", "baseline", "fingerprint"}
    if not isinstance(doc, dict) or not need <= set(doc):
        raise InputError(f"--resume {path}: {SWEEP_YAML} lacks {', '.join(sorted(need))}")
    return ResultFolder(p), doc


def _first_difference(a: Any, b: Any, where: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return _first_difference(a.get(k), b.get(k), f"{where}.{k}" if where else str(k))
    return f"{where or 'value'}: {a!r} there, {b!r} now"


def resume_spec(
    path: str | Path,
    scenario: str | Path | None = None,
    sets: Sequence[str] | None = None,
    tokens: Sequence[str] = (),
    values: str | None = None,
    seeds: int | None = None,
    baseline: bool | None = None,
) -> tuple[SweepSpec, ResultFolder, dict[str, Any]]:
    """The spec of a sweep to resume, checked against the folder's fingerprint.

    What is not given is taken from the folder: the scenario is re-read from the recorded file
    with the recorded ``--set`` overrides (so an edited file is noticed), parameters named
    without values take the recorded ones, seeds and baseline the recorded ones.
    """
    folder, doc = load_document(path)
    source = dict(doc.get("source") or {"file": None, "set": []})
    if scenario is None and not sets:
        file = source.get("file")
        if file is not None and not Path(file).exists():
            raise InputError(f"--resume {path}: its scenario {file} is gone; pass --scenario")
        base = load_scenario(file, list(source.get("set") or []))
    else:
        source = {"file": None if scenario is None else str(scenario), "set": list(sets or [])}
        base = load_scenario(scenario, list(sets or []))
    stored_grid = {str(k): list(v) for k, v in dict(doc["grid"]).items()}
    spec = build_spec(
        base,
        list(tokens) or list(stored_grid),
        values,
        seeds=len(doc["seeds"]) if seeds is None else seeds,
        baseline=bool(doc["baseline"]) if baseline is None else baseline,
        batch_size=int(doc.get("batch_size", DEFAULT_BATCH)),
        yes=True,
        source=source,
        stored_grid=stored_grid if not values else None,
    )
    if spec.fingerprint != doc["fingerprint"]:
        before = {k: doc.get(k) for k in ("base", "grid", "seeds", "baseline")}
        change = _first_difference(before, spec.identity())
        raise InputError(
            f"--resume {path}: the sweep there differs ({change}); "
            "refusing to mix results — start a new sweep instead"
        )
    return spec, folder, doc


def run_sweep(
    spec: SweepSpec,
    root: str | Path = "results",
    executor: Executor | None = None,
    progress: Progress | None = None,
    resume: tuple[ResultFolder, dict[str, Any]] | None = None,
    plots: bool = True,
    metric: str = "path_deviation_max_m",
) -> SweepOutcome:
    """Run (or finish) a sweep and write its folder; an interrupt or a failed batch still leaves
    the ledger, ``points.csv`` and a ``summary.json`` with ``status: interrupted``.

    ``progress(units_done, units_total)`` reports after each batch (and during in-process ones).
    """
    from formctl import sweep_analysis  # pandas-heavy; keeps worker imports lean

    sweep_analysis.check_metric(metric)
    tasks = spec.tasks or plan(spec)
    if resume is None:
        created = datetime.now().isoformat(timespec="seconds")
        folder = ResultFolder.create(root, "sweeps", spec.label)
        folder.write_text(SWEEP_YAML, yaml.safe_dump(spec.document(created), sort_keys=False))
        done: dict[int, dict[str, Any]] = {}
    else:
        folder, doc = resume
        created = str(doc.get("created") or datetime.now().isoformat(timespec="seconds"))
        done = read_ledger(folder)
        by_index = {t.index: t for t in tasks}
        for i, entry in done.items():
            t = by_index.get(i)
            if t is None or [list(u[:2]) for u in t.units] != [list(u) for u in entry["units"]]:
                raise InputError(
                    f"--resume {folder.path}: {LEDGER} does not match the sweep's plan"
                )
    rows = [r for entry in done.values() for r in entry["rows"]]
    total = sum(len(t.units) for t in tasks)
    finished = sum(len(t.units) for t in tasks if t.index in done)
    todo = [t for t in tasks if t.index not in done]

    def on_done(task: Task, batch_rows: list[dict[str, Any]]) -> None:
        nonlocal finished
        folder.append_line(
            LEDGER,
            {
                "batch": task.index,
                "points": task.points,
                "seeds": sorted({s for _, s, _ in task.units}),
                "units": [[p, s] for p, s, _ in task.units],
                "rows": batch_rows,
            },
        )
        rows.extend(batch_rows)
        finished += len(task.units)
        if progress is not None:
            progress(finished, total)

    def partial(units: float) -> None:
        if progress is not None:
            progress(finished + units, total)

    if progress is not None:
        progress(finished, total)
    status, error = "complete", None
    try:
        execute(todo, on_done, executor, partial)
    except KeyboardInterrupt:
        status = "interrupted"
    except RunError as exc:
        status, error = "interrupted", exc
    summary = sweep_analysis.write_results(
        folder,
        spec,
        rows,
        status=status,
        created=created,
        metric=metric,
        plots=plots and status == "complete",
        units_done=finished,
        units_total=total,
        error=None if error is None else "; ".join(error.problems),
    )
    if status == "complete":
        folder.finish()
    return SweepOutcome(folder.path, summary, status, error)
