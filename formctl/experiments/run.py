"""One experiment, as `formctl run` performs it: the paper's comparison, written to results/.

The scenario is simulated with its law (``controller.law``, the paper's Θ by default) and, unless
asked not to, with the baseline that drops it (``controller.law: none``) — same seed, same
disturbances, same noise, one batch of B=2; or with one variant per law of ``laws``
(``formctl run --laws adaptive,integral,none``), named by law (`VARIANT_OF_LAW`).
Both are evaluated in the steady regime and written to a new results folder:

    scenario.yaml     the resolved scenario (after overrides)
    timeseries.csv    one row per tick per robot per variant
    metrics.csv       per variant: a row per robot and a group row (`metrics_table`)
    summary.json      criteria, parameters, eq. (2) bounds, group metrics and verdicts per
                      variant, and the provenance (`formctl.results.provenance`)
    fig2_trajectories.png, fig3a_deviations.png, fig3b_heading_theta.png

`write_run` is shared with `formctl drive`, which produces the same folder from real robots.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import formctl
from formctl.errors import InputError
from formctl.experiments.seeds import other_seeds, seed_list, spread
from formctl.loop import budget
from formctl.loop.recorder import COLUMNS
from formctl.loop.runner import Batch, LoopResult, Progress, TickObserver, build_batch, simulate
from formctl.results import provenance
from formctl.results.label import RunLabel
from formctl.results.schema import METRICS, OUTCOME, RunParameters, RunSummary, unverified
from formctl.results.store import SUMMARY, ResultFolder
from formctl.scenario import Scenario, dump_scenario
from formctl.timing import phase
from formctl.trajectory import dense_points

log = logging.getLogger(__name__)

#: A variant's name by its ``controller.law``: the law's own, the baseline for ``none``.
VARIANT_OF_LAW = {"adaptive": "adaptive", "integral": "integral", "none": "baseline"}


def variant_name(scenario: Scenario) -> str:
    """The name of a scenario's variant: its law's (`VARIANT_OF_LAW`)."""
    return VARIANT_OF_LAW[scenario.controller.law]


def with_law(scenario: Scenario, law: str) -> Scenario:
    """``scenario`` with ``controller.law`` set to ``law``."""
    ctl = scenario.controller.model_copy(update={"law": law, "adaptive": law == "adaptive"})
    return scenario.model_copy(update={"controller": ctl})


def variants_of(
    scenario: Scenario, baseline: bool = True, laws: Sequence[str] | None = None
) -> tuple[list[str], list[Scenario]]:
    """The variants of one run: the scenario as given (named by its law, `variant_name`) and
    its baseline without Θ (law none); with ``laws``, one variant per law instead, in that
    order, each the scenario with its ``controller.law``."""
    if laws is not None:
        scenarios = [with_law(scenario, law) for law in laws]
        return [variant_name(v) for v in scenarios], scenarios
    names = variant_names(scenario, baseline)
    return names, [scenario] + [with_law(scenario, "none") for _ in names[1:]]


def variant_names(scenario: Scenario, baseline: bool = True) -> list[str]:
    """The names of `variants_of`'s variants (without ``laws``), without making them: the
    scenario's, then the baseline's unless it is off or the scenario has no Θ itself."""
    names = [variant_name(scenario)]
    if baseline and scenario.controller.law != "none":
        names.append("baseline")
    return names


def parse_laws(text: str) -> list[str]:
    """``--laws adaptive,integral,none`` → the laws, each known and given once (`InputError`)."""
    laws = [t.strip() for t in text.split(",") if t.strip()]
    known = tuple(VARIANT_OF_LAW)
    bad = [t for t in laws if t not in known]
    if bad or not laws:
        raise InputError(f"--laws {text!r}: laws are {', '.join(known)}, comma-separated")
    if len(set(laws)) < len(laws):
        raise InputError(f"--laws {text!r}: a law is named twice")
    return laws


BACKENDS = ("sim", "physics")


def backend_of(scenario: Scenario, backend: str | None = None) -> str:
    """The backend a run uses: the one asked for, else ``physics`` when the scenario's
    ``physics.enabled`` says so, else the kinematic simulator ``sim``."""
    if backend is None:
        return "physics" if scenario.physics.enabled else "sim"
    if backend not in BACKENDS:
        raise InputError(f"--backend {backend}: expected one of {', '.join(BACKENDS)}")
    return backend


@dataclass
class RunOutcome:
    """Where a run was written and what it found."""

    folder: Path
    summary: dict[str, Any]
    #: ``--seeds``: the other seeds were interrupted; the run (its own seed) is complete.
    seeds_interrupted: bool = False


def parameters(s: Scenario) -> dict[str, Any]:
    """The key parameters shown in summaries and reports (`RunParameters` names them)."""
    return RunParameters(
        mu=s.controller.mu,
        ki=s.controller.ki,
        A=s.controller.A_matrix(),
        dt=s.time.dt,
        duration=s.time.duration,
        settle=s.time.settle,
        robots=s.formation.robots,
        formation=s.formation.kind,
        spacing=s.formation.spacing,
        trajectory=s.trajectory.kind,
        speed=s.trajectory.speed,
        differentiator=s.controller.differentiator.kind,
        tau=s.controller.differentiator.tau,
        disturbance_scale=s.disturbance.scale,
        noise_xy=s.sensing.noise_xy,
        noise_psi=s.sensing.noise_psi,
        seed=s.seed,
    ).given()


def metrics_table(result: LoopResult, names: list[str]) -> dict[str, Any]:
    """metrics.csv as columns (`formctl.results.table.Columns`), one type per column.

    Per variant, one row per robot (``group`` false, ``robot`` its index) and then its group
    row (``group`` true, ``robot`` empty). Columns: variant, group, robot; the per-robot
    metrics (`formctl.loop.metrics.MetricAccumulator.per_robot`: a robot's own value, on the
    group row the group's value where `METRICS` has one by that name, e.g. path deviation);
    the group metrics of `METRICS` (group rows only, empty on robot rows); then the variant's
    outcome (`OUTCOME`: steady ticks, diverged, pass…) on every row of the variant, so that
    these columns are whole (integers and booleans without gaps).
    Read it with ``pd.read_csv(path, dtype={"robot": "Int64"})``; ``df[df.group]`` are the
    group rows.
    """
    per = result.recorder.metrics.per_robot()
    summary = result.summary()
    robots = next(iter(per.values())).shape[1]
    group_keys = [m.key for m in METRICS if m.key not in per]
    cols: dict[str, list[Any]] = {"variant": [], "group": [], "robot": []}
    for key in [*per, *group_keys, *OUTCOME]:
        cols[key] = []
    for b, name in enumerate(names):
        for i in [*range(robots), None]:
            cols["variant"].append(name)
            cols["group"].append(i is None)
            cols["robot"].append(i)
            for key, arr in per.items():
                value: Any = summary[b].get(key) if i is None else float(arr[b, i])
                cols[key].append(np.nan if value is None else float(value))
            for key in group_keys:
                value = summary[b].get(key) if i is None else None
                cols[key].append(np.nan if value is None else float(value))
            for key in OUTCOME:
                cols[key].append(summary[b].get(key))
    table: dict[str, Any] = {k: v for k, v in cols.items()}
    for key in [*per, *group_keys, "diverged_at_s"]:
        table[key] = np.asarray(cols[key], dtype=float)
    return table


def write_run(
    folder: ResultFolder,
    scenario: Scenario,
    result: LoopResult,
    names: list[str],
    backend: str = "sim",
    plots: bool = True,
    extra: dict[str, Any] | None = None,
    formats: Sequence[str] = ("png",),
    epoch0: float | None = None,
    started: str | None = None,
    source: str | Path | None = None,
) -> dict[str, Any]:
    """Write every file of a run folder (summary.json last) and mark it complete; the figures in
    each of ``formats`` (`formctl.results.store.FIGURE_FORMATS`), in the figure style in force
    (`formctl.figures.style.using`).

    ``extra`` adds to (or overrides) summary.json's fields, e.g. ``poses`` (default
    ``sim-true``); a run whose ``poses`` is `formctl.results.schema.UNVERIFIED`, or whose
    ``extra`` gives an ``unverified`` reason, gets ``pass: null`` in every variant.
    ``epoch0``: the Unix time [s] of t = 0, which adds an ``epoch`` column (µs, as text:
    ``%.9g`` would round it to 10 s) after ``t`` in timeseries.csv (drives, to line up with
    tracker logs and video). ``started``: when the run began (`formctl.results.provenance.now`;
    default: now), for ``created`` and the provenance; ``source``: the scenario's file, whose
    repository's commit the provenance records (``scenario_git``)."""
    started = started or provenance.now()
    folder.write_text("scenario.yaml", dump_scenario(scenario))
    columns = result.timeseries_columns(names)
    if epoch0 is not None:
        t = columns["t"]
        stamps = np.array([f"{epoch0 + x:.6f}" for x in t], dtype=object)
        columns = {"t": t, "epoch": stamps, **{k: v for k, v in columns.items() if k != "t"}}
    folder.write_csv("timeseries.csv", columns)
    folder.write_csv("metrics.csv", metrics_table(result, names))
    if plots:
        from formctl.figures.run import run_figures  # matplotlib only when figures are wanted
        from formctl.figures.style import current

        crit = scenario.criteria.formation_error_pct / 100 * scenario.formation.spacing
        path_xy = dense_points(scenario.trajectory)[::20]
        with phase(log, "draw the figures"):
            figures = run_figures(columns, path_xy, crit, scenario.time.settle, scenario.name)
        for name, fig in figures.items():
            for fmt in formats:
                folder.write_figure(str(Path(name).with_suffix(f".{fmt}")), fig, current().dpi)
    result_variants = dict(zip(names, result.summary(), strict=True))
    summary: dict[str, Any] = {
        "formctl": formctl.__version__,
        "run_dir": str(folder.path),
        "scenario": scenario.name,
        "description": scenario.description,
        "created": started,
        "backend": backend,
        "poses": "sim-true",
        "status": "interrupted" if result.interrupted else "complete",
        "ticks": result.ticks,
        "ticks_planned": scenario.time.ticks,
        "criteria": scenario.criteria.model_dump(),
        "parameters": parameters(scenario),
        "disturbance_bounds": scenario.disturbance.bounds(scenario.formation.robots),
        "variants": result_variants,
    }
    if extra:
        summary.update(extra)
    if unverified(summary["poses"], summary.get("unverified")):
        for v in result_variants.values():
            v["pass"] = None
    summary["provenance"] = provenance.collect(started, source)
    summary = RunSummary.model_validate(summary).document()
    folder.write_json(SUMMARY, summary)
    if not result.interrupted:
        folder.finish()
    return summary


#: Upper bound of one ``timeseries.csv`` cell: ``%.9g`` and a separator [bytes].
CELL_BYTES = 16
#: Figures, summary, scenario and metrics of one run, at most [bytes].
FIXED_BYTES = 2_000_000


def results_bytes(scenario: Scenario, variants: int) -> int:
    """An upper estimate of a run folder's size [bytes]: the time series dominates, one row per
    tick, robot and variant of t, variant, robot and the recorder's `COLUMNS`."""
    rows = scenario.time.ticks * scenario.formation.robots * variants
    return rows * (len(COLUMNS) + 3) * CELL_BYTES + FIXED_BYTES


def run_experiment(
    scenario: Scenario,
    root: str | Path = "results",
    baseline: bool = True,
    plots: bool = True,
    progress: Progress | None = None,
    writing: Callable[[], AbstractContextManager[object]] = nullcontext,
    yes: bool = False,
    formats: Sequence[str] = ("png",),
    backend: str | None = None,
    seeds: int = 1,
    laws: Sequence[str] | None = None,
    label: RunLabel | None = None,
    source: str | Path | None = None,
    watch: Callable[[Batch, float], TickObserver] | None = None,
    started: str | None = None,
) -> RunOutcome:
    """Validate-time checks done, simulate and write one run; returns its folder and summary.

    ``seeds`` > 1 also judges the scenario's next seeds − 1 noise seeds (`formctl.experiments.
    seeds`): ``summary.json`` ``seeds`` and ``seeds.csv`` hold the verdict's spread.

    ``writing`` guards the writing of the folder (the CLI passes one that holds Ctrl-C and
    SIGTERM until the files are complete, so a finished simulation is not thrown away).
    A run whose memory estimate (`formctl.loop.budget.run_bytes`) is over
    `~formctl.loop.budget.MAX_RUN_BYTES` needs ``yes`` (an `InputError` otherwise).

    ``backend``: ``sim`` (model (1)) or ``physics`` (MuJoCo); default: `backend_of`.
    ``laws``: one variant per ``controller.law`` instead of the scenario and its baseline
    (`variants_of`), all on the same seed, disturbances, noise and plant.
    ``label``: the run's name (also in its folder's name), tags and note; ``source``: the
    scenario's file (`write_run`).
    ``watch``: given the batch and the Unix time [s] of the run's t = 0 (``started``, as
    summary.json records it), makes an observer of every tick of the run (`formctl.live`; the
    run is then simulated tick by tick, with the same numbers). ``started``: when the run
    began (`formctl.results.provenance.now`; default: now).
    """
    backend = backend_of(scenario, backend)
    if backend == "physics":  # without MuJoCo: the install hint, before anything is written
        from formctl.backends.physics import require_mujoco

        require_mujoco()
    names, scenarios = variants_of(scenario, baseline, laws)
    budget.check(
        budget.run_bytes(scenario, len(names)),
        budget.MAX_RUN_BYTES,
        yes,
        f"the run ({scenario.time.ticks:,} ticks × {scenario.formation.robots} robots × "
        f"{len(names)} variants)",
        "shorten time.duration, raise time.dt, or pass --yes",
    )
    seed_run = seed_list(scenario.seed, seeds)
    log.info("run %s: backend %s, variants %s, seeds %s", scenario.name, backend, names, seed_run)
    log.info("parameters: %s", parameters(scenario))
    started = started or provenance.now()
    build_batch(scenarios)  # fail on bad geometry before a folder exists
    ResultFolder.preflight(root, results_bytes(scenario, len(names)), "the run's results")
    share = 1.0 / len(seed_run)  # of the progress: the run, then the other seeds
    epoch = provenance.epoch(started)
    with phase(log, f"simulate {len(names)} variants, {scenario.time.ticks} ticks"):
        result = simulate(
            scenarios,
            keep=True,
            progress=_part(progress, 0.0, share),
            backend=backend,
            watch=None if watch is None else (lambda batch: watch(batch, epoch)),
        )
    extra: dict[str, Any] | None = None
    spread_table = None
    spread_interrupted = False
    if len(seed_run) > 1 and not result.interrupted:
        with phase(log, f"simulate seeds {seed_run[1]}…{seed_run[-1]}"):
            others = other_seeds(scenarios, seed_run[1:], backend, _part(progress, share, 1.0))
        if others is None:
            spread_interrupted = True
        else:
            field, spread_table = spread(names, seed_run, [result.summary(), *others])
            extra = {"seeds": field}
    if label is not None:
        extra = (extra or {}) | label.fields()
    with writing(), phase(log, "write the results folder"):
        folder = ResultFolder.create(
            root, scenario.name, name=None if label is None else label.name
        )
        if spread_table is not None:
            folder.write_csv("seeds.csv", spread_table)
        summary = write_run(
            folder, scenario, result, names, backend=backend, plots=plots, formats=formats,
            started=started, extra=extra, source=source,
        )  # fmt: skip
    return RunOutcome(folder.path, summary, spread_interrupted)


def _part(progress: Progress | None, lo: float, hi: float) -> Progress | None:
    """``progress`` reporting one simulation as the fraction lo…hi of the whole command."""
    if progress is None:
        return None

    def part(done: int, total: int) -> None:
        scale = 1_000_000
        progress(int(scale * (lo + (hi - lo) * done / max(total, 1))), scale)

    return part
