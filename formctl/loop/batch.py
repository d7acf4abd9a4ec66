"""A batch of scenario variants: its batched pieces, and what running it produced.

`build_batch` turns a list of scenarios that share their array shapes (`shape_key`: robot count,
dt, duration, substeps, sensing rate, differentiator kind, settle time) into batched pieces: one
planner, one set of controller parameters, one disturbance, one path table for all B variants;
`simulator` and `recorder` make the simulator backend and the recorder for it. The loops that
run a batch are `formctl.loop.runner.run_loop` (one tick at a time, any backend) and
`formctl.loop.fused.run_fused` (the simulator, block by block in compiled code); both return a
`LoopResult`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formctl.backends.sim import SimBackend
from formctl.controller import LAWS, Controller, ControllerParams, ControlOutput
from formctl.differentiator import ORDER
from formctl.disturbance import Disturbance
from formctl.errors import InputError, RunError
from formctl.loop.distinct import fleets, per_distinct, robot_rows
from formctl.loop.recorder import Recorder, TickRows
from formctl.planning import Planner, References, formation_offsets
from formctl.plant import Plant
from formctl.scenario import Scenario, TrajectoryConfig
from formctl.trajectory import PathTable

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

Progress = Callable[[int, int], None]  # (ticks done, ticks in total)
#: Called after each tick with what the recorder got: t [s], poses (B, N, 3) (true where
#: known), the references, the controller's output and m (B, N, 2) (None when unknown).
TickObserver = Callable[[float, Array, References, ControlOutput, Array | None], None]
#: Makes the per-tick observer of a batch (`formctl.loop.runner.simulate`).
Watch = Callable[["Batch"], TickObserver]


def _assumed_delays(s: Scenario) -> tuple[int, int]:
    """The (command, pose) delays [ticks] the predictor carries the pose over: the plant's, or
    ``controller.predict_delay`` when it is given."""
    if s.controller.predict_delay is None:
        return s.plant.delay_ticks(s.time.dt)
    command, pose = s.controller.predict_delay
    return int(round(command / s.time.dt)), int(round(pose / s.time.dt))


def _delay_key(s: Scenario) -> tuple[object, ...]:
    """What `_assumed_delays` reads of ``s``."""
    return (id(s.plant), s.controller.predict_delay, s.time.dt)


def shape_key(s: Scenario) -> tuple[object, ...]:
    """Scenarios with equal keys can share one batch."""
    return (
        s.formation.robots,
        s.time.dt,
        s.time.ticks,
        s.time.substeps,
        s.sensing.rate,
        s.controller.differentiator.kind,
        s.time.settle,
        s.physics.enabled,  # one backend per batch
    )


def geometry_key(s: Scenario) -> str:
    """Scenarios with equal keys share one path table."""
    return s.trajectory.model_copy(update={"speed": 1.0}).model_dump_json()


#: The last path tables built, by (geometry keys, reach): the batches of a sweep mostly share
#: their paths, which took 5 ms a batch to build (a third of a 0.5 s run's batch of 128). Two
#: are kept (two worker threads' batches), each only if small: a geometry sweep's batch of many
#: long paths is counted in its own batch's memory (`formctl.loop.budget`), not kept beyond it.
_PATHS: dict[tuple[tuple[str, ...], float], PathTable] = {}
_PATHS_KEPT = 2
_PATHS_MAX_BYTES = 32 << 20
_PATHS_LOCK = threading.Lock()


def _path_table(keys: tuple[str, ...], configs: list[TrajectoryConfig], reach: float) -> PathTable:
    """`PathTable.build` of ``configs`` (whose `geometry_key` are ``keys``) extended by ``reach``
    metres at both ends, or the same table built before (tables are never written to)."""
    with _PATHS_LOCK:
        paths = _PATHS.get((keys, reach))
    if paths is None:
        paths = PathTable.build(configs, before=reach, after=reach)
        if paths.table.nbytes + paths.delta.nbytes > _PATHS_MAX_BYTES:
            return paths
        with _PATHS_LOCK:
            _PATHS[(keys, reach)] = paths
            while len(_PATHS) > _PATHS_KEPT:
                del _PATHS[next(iter(_PATHS))]
    return paths


@dataclass
class Batch:
    """Everything needed to run B variants: scenarios and their batched pieces."""

    scenarios: list[Scenario]
    paths: PathTable
    path_index: Array
    planner: Planner
    params: ControllerParams
    disturbance: Disturbance
    initial: Array
    offsets: Array
    plant: Plant

    @property
    def size(self) -> int:
        return len(self.scenarios)


def build_batch(scenarios: list[Scenario]) -> Batch:
    """Batched pieces for scenarios that share `shape_key`."""
    if not scenarios:
        raise InputError("nothing to run: no scenarios")
    keys = {shape_key(s) for s in scenarios}
    if len(keys) > 1:
        raise InputError("scenarios of one batch must share robots, dt, duration and substeps")
    n = scenarios[0].formation.robots
    geo: dict[str, int] = {}
    configs: list[TrajectoryConfig] = []
    index: list[int] = []
    key_of: dict[int, str] = {}  # by trajectory object: a sweep's batch shares one
    for s in scenarios:
        key = key_of.get(id(s.trajectory))
        if key is None:
            key = key_of[id(s.trajectory)] = geometry_key(s)
        if key not in geo:
            geo[key] = len(configs)
            configs.append(s.trajectory)
        index.append(geo[key])
    formations = [s.formation for s in scenarios]
    offsets = np.stack(per_distinct(formations, id, formation_offsets))  # (B, N, 2)
    reach = float(np.abs(offsets[..., 0]).max()) + 2.0  # straight extensions kept in the table
    paths = _path_table(tuple(geo), configs, reach)
    path_index = np.asarray(index, np.intp)
    speed = np.array([s.trajectory.speed for s in scenarios])
    planner = Planner(paths, path_index, offsets, speed)

    fleet = fleets(scenarios, n)

    def robot_array(attr: str) -> Array:
        return np.array(robot_rows(fleet, attr), float)

    delays = np.array(per_distinct(scenarios, _delay_key, _assumed_delays), np.intp)  # (B, 2)
    controllers = [s.controller for s in scenarios]
    params = ControllerParams(
        A=np.array(per_distinct(controllers, lambda c: id(c.A), lambda c: c.A_matrix())),
        mu=np.array([s.controller.mu for s in scenarios]),
        adaptive=np.array([s.controller.adaptive for s in scenarios]),
        feedforward=np.array([s.controller.feedforward for s in scenarios]),
        order=ORDER[scenarios[0].controller.differentiator.kind],
        tau=np.array([s.controller.differentiator.tau for s in scenarios]),
        theta_limit=np.array([s.controller.theta_limit for s in scenarios], float),
        diverge_error=np.array([s.controller.diverge_error for s in scenarios]),
        wheel_radius=robot_array("wheel_radius"),
        axle=robot_array("axle"),
        wheel_limit=robot_array("wheel_limit"),
        steps_per_rev=robot_array("steps_per_rev"),
        predict=np.array([s.controller.predict for s in scenarios]),
        lead=delays.sum(axis=1),  # command + pose delay [ticks]
        ahead=delays[:, 0].copy(),  # command delay [ticks], contiguous as the kernels take it
        law=np.array([LAWS.index(s.controller.law) for s in scenarios], np.intp),
        ki=np.array([s.controller.ki for s in scenarios], float),
    )
    disturbance = Disturbance.build([s.disturbance for s in scenarios], n)
    initial = _initial_poses(scenarios, planner)
    plant = Plant.build(scenarios, n)
    return Batch(
        scenarios, paths, path_index, planner, params, disturbance, initial, offsets, plant
    )


def _initial_poses(scenarios: list[Scenario], planner: Planner) -> Array:
    """(B, N, 3): each robot on its reference at t = 0 unless the scenario gives a pose."""
    ref = planner.at_start()
    poses = np.stack([ref.x, ref.y, ref.heading], axis=-1)
    for j, s in enumerate(scenarios):
        for i, r in enumerate(s.robots):
            if r.initial is not None:
                poses[j, i] = r.initial
    return poses


def simulator(batch: Batch) -> SimBackend:
    """The simulator backend for a batch."""
    s0 = batch.scenarios[0]
    rate = s0.sensing.rate
    every = 1 if rate is None else max(int(round(1.0 / (rate * s0.time.dt))), 1)
    return SimBackend(
        initial=batch.initial,
        disturbance=batch.disturbance,
        dt=s0.time.dt,
        substeps=s0.time.substeps,
        noise_xy=np.array([s.sensing.noise_xy for s in batch.scenarios]),
        noise_psi=np.array([s.sensing.noise_psi for s in batch.scenarios]),
        sense_every=every,
        seeds=np.array([s.seed for s in batch.scenarios]),
        plant=batch.plant,
    )


def recorder(batch: Batch, keep: bool = True, block: int = 256) -> Recorder:
    """A recorder for the batch's variants (metrics, and the time series when ``keep``)."""
    s0 = batch.scenarios[0]
    return Recorder(
        batch=batch.size,
        robots=s0.formation.robots,
        dt=s0.time.dt,
        settle=s0.time.settle,
        paths=batch.paths,
        path_index=batch.path_index,
        offsets=batch.offsets,
        speed=batch.planner.speed,
        spacing=np.array([s.formation.spacing for s in batch.scenarios]),
        criteria=np.array(
            [[s.criteria.formation_error_pct, s.criteria.path_deviation_m] for s in batch.scenarios]
        ),
        keep=keep,
        block=block,
    )


def tick_rows(batch: Batch) -> TickRows:
    """The rows of timeseries.csv of the batch's latest tick, as the loop runs (`TickRows`)."""
    return TickRows(recorder(batch, keep=False, block=1))


@dataclass
class LoopResult:
    """What a closed loop produced: the recorder (metrics, time series) and the divergence state.

    ticks: ticks completed; interrupted: the loop was stopped early; tick_times: (ticks,) [s];
    error: the backend's `RunError` that ended the loop (only with ``keep_errors``).
    """

    recorder: Recorder
    controller: Controller
    ticks: int
    interrupted: bool
    tick_times: Array
    error: RunError | None = None

    def summary(self) -> list[dict[str, object]]:
        c = self.controller
        return self.recorder.metrics.summary(c.diverged, c.diverged_at, c.law != LAWS.index("none"))

    def timeseries(self, variants: list[str]) -> Any:
        """The time series as a pandas DataFrame (`Recorder.dataframe`; imports pandas)."""
        return self.recorder.dataframe(variants)

    def timeseries_columns(self, variants: list[str]) -> dict[str, Array]:
        """The time series as columns (`Recorder.columns`; numpy only)."""
        return self.recorder.columns(variants)
