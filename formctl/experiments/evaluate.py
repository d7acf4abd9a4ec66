"""`evaluate_recording`: judge an external recording (a ROS bag, MCAP, CSV, JSON lines) by the
same metrics, verdicts, figures and results folder as a run, with ``backend: recording`` and
``poses: recording``.

The recorded poses of each robot are put on the scenario clock t_k = k·dt (k = 0 … K − 1,
K ≤ ``time.ticks``, t = 0 at the recording's first valid pose, or ``t0``; the run ends at the
last tick some robot covers). A tick *has a pose* when a valid pose (finite x, y, ψ: an occluded
marker is NaN, inf or blank) lies within dt/2 of it; a run of ticks without one between two valid
poses is bridged by linear interpolation (x, y and the unwrapped heading) when it is at most
``evaluate.max_gap_ticks`` long. A longer gap, and every tick before a robot's first or after
its last pose, is **missing**: NaN in the time series, never interpolated, reported in
``summary.json`` ``coverage`` with its times. A tick counts toward the metrics when every robot
has a pose there (the recorder leaves the others out, `formctl.loop.recorder`).

A robot's *coverage* is the fraction of the scenario's steady-regime ticks (t ≥ ``time.settle``,
to ``time.duration``) on which it has a pose. Below ``evaluate.coverage`` the verdict is
UNVERIFIED (``pass: null``, ``summary.json`` ``unverified`` says which robot, its coverage and
longest gap): a recording cannot pass on poses it does not have.

Each tick then goes through the very pieces a run uses: the recorder
(`formctl.loop.recorder.Recorder`, whose compiled `formctl.kernels.block_metrics` places every
robot's prescribed position from the recorded leader and computes the metrics, as for a run:
`formctl.loop.metrics`) accumulates them, and `formctl.experiments.run.write_run` writes the
folder. Nothing the recording cannot know is invented: commands, Θ and m are not recorded (NaN
in the time series; no Θ residual), nor is the reference the controller chased (no controller
tracking error; the x_ref, y_ref columns are the planner's references from the recorded leader,
held at its last valid pose while it is missing), and the heading reference is the lane
tangent.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from formctl.errors import InputError
from formctl.experiments.recording import Recording, Tracks, read_recording
from formctl.timing import phase

if TYPE_CHECKING:  # the loop and the writers load on use: a hostile recording is refused first
    from formctl.experiments.run import RunOutcome
    from formctl.loop.batch import LoopResult
    from formctl.results.label import RunLabel
    from formctl.scenario import Scenario

log = logging.getLogger(__name__)

BACKEND = "recording"
#: Long gaps listed per robot in ``summary.json`` (all are counted).
LISTED_GAPS = 20
#: Ticks × robots a recording may span on the scenario clock (each costs about 200 bytes
#: through the recorder): 6 h at 10 ms for 9 robots.
MAX_ROBOT_TICKS = 20_000_000


@dataclass(frozen=True)
class OnClock:
    """Poses on the scenario clock: poses (K, N, 3) [m, m, rad], NaN where missing; known
    (K, N) whether robot n has a pose at tick k; start, the recording time of t = 0 [s]."""

    poses: np.ndarray
    known: np.ndarray
    start: float


def _runs(missing: np.ndarray) -> list[tuple[int, int]]:
    """[first, last + 1) of each run of True in a (K,) mask."""
    edges = np.diff(np.concatenate(([0], missing.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()
    return list(zip(starts, ends, strict=True))


def _valid(track: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    t, x, y, psi = track
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(psi)
    return t[ok], x[ok], y[ok], psi[ok]


def on_clock(
    tracks: Tracks, dt: float, ticks: int, max_gap: int, t0: float | None = None
) -> OnClock:
    """The tracks on t_k = k·dt, gaps longer than ``max_gap`` ticks missing (module docstring)."""
    valid = {i: _valid(tr) for i, tr in tracks.items()}
    firsts = [v[0][0] for v in valid.values() if len(v[0])]
    if not firsts:
        raise InputError("no robot has a valid pose (finite x, y, ψ) in the recording")
    start = float(min(firsts)) if t0 is None else float(t0)
    end = max(float(v[0][-1]) for v in valid.values() if len(v[0])) - start
    k = min(int(np.floor(end / dt + 0.5 + 1e-6)) + 1, ticks) if end >= 0 else 0
    if k < 2:
        raise InputError("the recording covers less than two control periods")
    n = len(tracks)
    if k * n > MAX_ROBOT_TICKS:
        raise InputError(
            f"the recording spans {k:,} ticks of {dt:g} s for {n} robots, more than "
            f"{MAX_ROBOT_TICKS:,} robot-ticks (is --t0 right? else raise time.dt or shorten "
            "time.duration)"
        )
    t = np.arange(k) * dt
    poses = np.full((k, n, 3), np.nan)
    known = np.zeros((k, n), bool)
    for i in range(n):
        ti, x, y, psi = valid[i]
        if not len(ti):
            continue
        ti = ti - start
        j = np.searchsorted(ti, t)
        near = np.minimum(
            np.abs(t - ti[np.clip(j - 1, 0, len(ti) - 1)]),
            np.abs(ti[np.clip(j, 0, len(ti) - 1)] - t),
        )
        have = near <= dt / 2 + 1e-9
        for a, b in _runs(~have):
            inside = t[a] > ti[0] and t[b - 1] < ti[-1]
            if inside and b - a <= max_gap:
                have[a:b] = True
        known[:, i] = have
        poses[have, i, 0] = np.interp(t[have], ti, x)
        poses[have, i, 1] = np.interp(t[have], ti, y)
        poses[have, i, 2] = np.angle(np.exp(1j * np.interp(t[have], ti, np.unwrap(psi))))
    return OnClock(poses, known, start)


def _long_gaps(known: np.ndarray, ticks: int, longer: int) -> list[tuple[int, int]]:
    """[first, last + 1) of each run of ticks without a pose longer than ``longer`` ticks, of a
    (K,) mask on a clock of ``ticks`` ≥ K ticks (the ticks after K have none)."""
    runs = _runs(~known)
    if len(known) < ticks:
        if runs and runs[-1][1] == len(known):
            runs[-1] = (runs[-1][0], ticks)
        else:
            runs.append((len(known), ticks))
    return [(a, b) for a, b in runs if b - a > longer]


def coverage(scenario: Scenario, known: np.ndarray) -> tuple[dict[str, Any], str | None]:
    """``summary.json`` ``coverage`` of known (K, N) against the scenario's steady regime (the
    ticks after K have no pose), and why the verdict is UNVERIFIED (None: every robot is
    covered)."""
    dt, ticks, settle = scenario.time.dt, scenario.time.ticks, scenario.time.settle
    need = scenario.evaluate.coverage
    first = int(np.ceil(settle / dt - 1e-9))
    steady = max(ticks - first, 0)
    robots: dict[str, Any] = {}
    short: list[str] = []
    for i in range(known.shape[1]):
        gaps = _long_gaps(known[:, i], ticks, scenario.evaluate.max_gap_ticks)
        longest = max(gaps, key=lambda g: g[1] - g[0], default=None)
        with_pose = int(known[first:, i].sum())
        frac = with_pose / steady if steady else 0.0
        robots[str(i)] = {
            "steady_ticks_with_pose": with_pose,
            "coverage": frac,
            "long_gaps": len(gaps),
            "longest_gap_s": (longest[1] - longest[0]) * dt if longest else 0.0,
            "gaps_s": [[a * dt, b * dt] for a, b in gaps[:LISTED_GAPS]],
        }
        if frac < need:
            where = f" from {longest[0] * dt:.2f} s" if longest else ""
            gap = f"longest gap {robots[str(i)]['longest_gap_s']:.2f} s{where}"
            short.append(f"robot {i} has a pose on {100 * frac:.1f} % of the steady ticks, {gap}")
    doc = {
        "threshold": need,
        "max_gap_ticks": scenario.evaluate.max_gap_ticks,
        "steady_ticks": steady,
        "robots": robots,
    }
    if not short:
        return doc, None
    why = "; ".join(short) + f" (a verdict needs {100 * need:g} %: evaluate.coverage)"
    return doc, why


def judge(scenario: Scenario, clock: OnClock, name: str = BACKEND) -> LoopResult:
    """The metrics of the poses on the scenario's clock, through planner and recorder."""
    from formctl.controller import Controller, ControlOutput
    from formctl.loop.batch import LoopResult, build_batch, recorder

    poses, known = clock.poses, clock.known
    batch = build_batch([scenario])
    rec = recorder(batch, keep=True)
    rec.metrics.chased_known = False
    planner = batch.planner
    dt = scenario.time.dt
    lead = known[:, 0]
    if lead.any():
        last = poses[int(np.argmax(lead)), 0, :2].copy()
    else:  # no leader pose at all: the path's start, only to place the references
        x0, y0, _, _ = planner.paths.sample(np.zeros(1), planner.path_index)
        last = np.array([float(x0[0]), float(y0[0])])
    planner.reset(last[:1], last[1:])
    n = poses.shape[1]
    nan2 = np.full((1, n, 2), np.nan)
    nan1 = np.full((1, n), np.nan)
    alive = np.zeros(1, bool)
    for k in range(poses.shape[0]):
        t = k * dt
        if lead[k]:
            last = poses[k, 0, :2]
        ref = planner.plan(t, last[:1], last[1:])
        out = ControlOutput(u=nan2, theta=nan2, F_psi=nan1, psi_rate=nan1,
                            psi_ref=ref.heading, diverged=alive)  # fmt: skip
        rec.record(t, poses[None, k], ref, out, None)
    rec.flush()
    ctl = Controller(batch.params, n)
    return LoopResult(rec, ctl, poses.shape[0], False, np.arange(poses.shape[0]) * dt)


def evaluate_recording(
    recording: str | Path,
    scenario: Scenario,
    mapping: dict[str, int] | None = None,
    root: str | Path = "results",
    variant: str | None = None,
    t0: float | None = None,
    plots: bool = True,
    label: RunLabel | None = None,
    source: str | Path | None = None,
) -> RunOutcome:
    """Read, put on the clock, judge and write; the folder is ``<root>/<scenario>/<stamp>/``
    (``<stamp>-<name>`` with a ``label``, `formctl.results.label`; ``source``: the scenario's
    file, for the provenance).

    ``summary.json`` says ``poses: recording`` with ``recording`` (file, format, mapping, the
    recording time of t = 0), ``coverage`` per robot and, below the threshold, ``unverified``."""
    if t0 is not None and not (math.isfinite(t0) and abs(t0) < 1e11):
        raise InputError(f"--t0 {t0}: expected a finite recording time [s]")
    n = scenario.formation.robots
    with phase(log, f"read {recording}"):
        rec: Recording = read_recording(recording, mapping, n, variant)
    t = scenario.time
    clock = on_clock(rec.tracks, t.dt, t.ticks, scenario.evaluate.max_gap_ticks, t0)
    cover, why = coverage(scenario, clock.known)
    # the loop and the writers (numba, matplotlib) load once the recording has been read
    from formctl.experiments.run import RunOutcome, write_run
    from formctl.results.store import ResultFolder

    log.info("recording: %s; coverage %s", rec.source(), cover)
    with phase(log, "judge"):
        result = judge(scenario, clock)
    extra: dict[str, Any] = {
        "poses": "recording",
        "recording": rec.source() | {"t0": clock.start},
        "coverage": cover,
    }
    if why:
        extra["unverified"] = why
    if label is not None:
        extra |= label.fields()
    folder = ResultFolder.create(root, scenario.name, name=None if label is None else label.name)
    with phase(log, "write the results folder"):
        summary = write_run(
            folder, scenario, result, [BACKEND], backend=BACKEND, plots=plots, extra=extra,
            source=source,
        )  # fmt: skip
    return RunOutcome(folder.path, summary)
