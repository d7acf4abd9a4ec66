"""Running sweep batches: one batch → its rows, in any process; executors and their stopping.

`run_task` simulates one `Task` (a batch of units of one shape group) without keeping time
series and returns its rows. `execute` runs tasks in this process or on any
`concurrent.futures.Executor` — local worker threads (``--workers``, `WorkerThreads`), a local
process pool (``--workers`` on the physics backend) or a Dask cluster's
``Client(address).get_executor()`` (``--scheduler``), all made by `open_executor`; the executor
interface is the only seam. Dask is imported only when a scheduler is asked for.

Why threads. The compiled simulation (`formctl.kernels.sweep_soa_block`) releases the GIL, so N
threads of this process simulate N batches at once, and none of them re-imports formctl and
re-loads the compiled kernels as a spawned process does (about a second each). Only the
Python around a batch (building its scenarios and pieces, its rows) is serialised. A process
pool is kept for the physics backend, whose per-tick loop is Python and MuJoCo calls.

Metrics of a diverged variant are left empty in its row (they would describe only the ticks
before it diverged); its ``diverged``, ``diverged_at_s`` and verdicts are kept.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    CancelledError,
    Executor,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from dataclasses import dataclass
from typing import Any

from formctl.errors import InputError, RunError
from formctl.experiments.run import backend_of, variants_of
from formctl.loop.runner import simulate
from formctl.regime import classify_many
from formctl.results.schema import jsonable
from formctl.scenario import Scenario, scenario_with_checked


@dataclass
class Task:
    """One batch: units (point index, seed, the point's field values) of one shape group. The
    values are a {field: value} dict, or, when ``params`` names the fields, a tuple of the
    values in that order (a grid's plan: 48 bytes a point, not a 184-byte dict); `values_of`
    gives the dict either way."""

    index: int
    base: Scenario
    units: list[tuple[int, int, Any]]
    baseline: bool
    work: int = 0  # robot-ticks: ticks × robots × variants, summed over the units
    memory: int = 0  # estimated memory of simulating the batch [bytes]
    rows: int = 0  # result rows the batch gives: one per simulated run
    #: per unit, the variants it simulates (None: all); the others are shared with an earlier
    #: identical run (`formctl.sweep.plan`)
    variants: list[list[str]] | None = None
    params: tuple[str, ...] = ()

    def values_of(self, values: Any) -> dict[str, Any]:
        """A unit's values as {dotted field: value}."""
        return dict(zip(self.params, values, strict=True)) if self.params else dict(values)

    @property
    def points(self) -> list[int]:
        return sorted({p for p, _, _ in self.units})


class BatchInterrupted(KeyboardInterrupt):
    """A batch's simulation was stopped (Ctrl-C, SIGTERM) before its last tick."""


def _clean(row: dict[str, object]) -> dict[str, Any]:
    """JSON-ready metrics (`jsonable`); a diverged variant's steady-tick count is blanked like
    its errors, since it measured no steady regime."""
    out: dict[str, Any] = jsonable(row)
    if out.get("diverged"):
        out["steady_ticks"] = None
    return out


def run_task(
    task: Task, progress: Callable[[int, int], None] | None = None
) -> list[dict[str, Any]]:
    """Simulate one batch (no time series kept) → its rows: point, seed, variant, the swept
    values, then the group metrics of `LoopResult.summary` and the run's ``regime``
    (`formctl.regime.classify_many`), one per simulated run (shared runs have none:
    `formctl.sweep.plan`). Runs in any process."""
    scenarios: list[Scenario] = []
    labels: list[tuple[int, int, str, dict[str, Any]]] = []
    runs: list[Scenario] = []
    for k, (point, seed, given) in enumerate(task.units):
        values = task.values_of(given)
        s = scenario_with_checked(task.base, values)  # the plan validated every point
        if s.seed != seed:
            s = s.model_copy(update={"seed": seed})
        names, variants = variants_of(s, task.baseline)
        wanted = names if task.variants is None else task.variants[k]
        for n, v in zip(names, variants, strict=True):
            if n in wanted:
                scenarios.append(v)
                labels.append((point, seed, n, values))
                runs.append(v)
    if not scenarios:  # every run of the batch is shared with an earlier batch's
        return []
    result = simulate(scenarios, keep=False, progress=progress, backend=backend_of(scenarios[0]))
    if result.interrupted:
        raise BatchInterrupted(f"batch {task.index} interrupted")
    summaries = result.summary()
    rows = []
    for (point, seed, name, values), metrics, regime in zip(
        labels, summaries, classify_many(runs, summaries), strict=True
    ):
        row: dict[str, Any] = {"point": point, "seed": seed, "variant": name}
        row.update(values)
        row.update(_clean(metrics))
        row["regime"] = regime
        rows.append(row)
    return rows


class WorkerThreads(ThreadPoolExecutor):
    """Threads of this process running batches (`run_task`). A thread cannot be killed: an
    interrupt sets `stop`, which each running batch checks after every block of ticks (a few
    milliseconds) and then ends as `BatchInterrupted`; `stop_executor` waits for that."""

    def __init__(self, workers: int):
        super().__init__(max_workers=workers, thread_name_prefix="formctl-sweep")
        self.stop = threading.Event()

    def check(self, done: int, total: int) -> None:
        """`run_task`'s progress hook: raise `BatchInterrupted` once `stop` is set."""
        if self.stop.is_set():
            raise BatchInterrupted("stopped")


def _ignore_sigint() -> None:  # pragma: no cover - runs in pool workers
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: Default bound [s] on reaching a Dask scheduler: the TCP connect, the protocol handshake and
#: the client's registration together (``--scheduler-timeout``); also how long the client tries
#: to reconnect to a scheduler that went away, and Dask's connect timeout for every further
#: connection it opens (``distributed.comm.timeouts.connect``).
SCHEDULER_TIMEOUT_S = 10.0


def _dask_client(distributed: Any, scheduler: str, timeout_s: float) -> Any:
    """A ``distributed.Client`` connected to ``scheduler`` within ``timeout_s`` [s], or `RunError`.

    ``Client(timeout=…)`` and ``distributed.comm.timeouts.connect`` bound the TCP connect and
    the registration, but the handshake right after the connect reads with no bound: a peer
    that accepts TCP and never answers (a wrong port, a stalled scheduler, a firewall that
    proxies) holds ``Client(...)`` forever. So the client is built in a daemon thread that the
    caller stops waiting for after ``timeout_s`` plus a second's grace; an abandoned attempt
    leaves only daemon threads, which end with the process.
    """
    box: dict[str, Any] = {}

    def attempt() -> None:
        try:
            box["client"] = distributed.Client(scheduler, timeout=timeout_s, set_as_default=False)
        except BaseException as exc:  # handed to the waiting thread
            box["error"] = exc

    thread = threading.Thread(target=attempt, name="formctl-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 1.0)
    if thread.is_alive():
        raise RunError(
            f"--scheduler {scheduler}: no answer from a Dask scheduler within {timeout_s:g} s "
            "(raise --scheduler-timeout if it is only slow)"
        )
    error = box.get("error")
    if isinstance(error, (OSError, TimeoutError, ValueError)):
        raise RunError(f"--scheduler {scheduler}: cannot connect: {error}") from None
    if error is not None:
        raise error
    return box["client"]


@contextlib.contextmanager
def open_executor(
    workers: int | None = None,
    scheduler: str | None = None,
    processes: bool = False,
    scheduler_timeout: float = SCHEDULER_TIMEOUT_S,
) -> Iterator[Executor | None]:
    """None (run in this process), ``workers`` threads (`WorkerThreads`; a spawned process
    pool with ``processes``), or a Dask cluster.

    The Dask client is imported only here, and only for ``scheduler``; connecting happens before
    anything is written and gives up after ``scheduler_timeout`` [s] (`_dask_client`: connect,
    handshake and registration; `RunError`, exit 3). Pool workers ignore SIGINT: the main
    process decides what an interrupt means and stops them (`stop_executor`). A Dask worker
    that dies loses only its running batch, which the scheduler gives to another worker; a
    scheduler that goes away (the client gives up reconnecting after ``scheduler_timeout``)
    cancels every batch, which ends the sweep as interrupted (`execute` raises `RunError`:
    exit 3, resumable). Dask's own log lines are silenced.
    """
    if workers is not None and scheduler is not None:
        raise InputError("--workers and --scheduler exclude each other: pick one")
    if scheduler is not None:
        if not (math.isfinite(scheduler_timeout) and scheduler_timeout > 0):
            raise InputError(
                f"--scheduler-timeout {scheduler_timeout:g}: need a positive number of seconds"
            )
        try:
            import dask.config
            import distributed
        except ImportError:
            raise InputError(
                "--scheduler needs Dask's distributed client: pip install 'formctl[dask]'"
            ) from None
        # The client logs a lost scheduler with tracebacks; the sweep says it in one line.
        for name in ["distributed", *logging.root.manager.loggerDict]:
            if name.startswith("distributed"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
        bound = f"{scheduler_timeout}s"
        with dask.config.set({"distributed.comm.timeouts.connect": bound}):
            client = _dask_client(distributed, scheduler, scheduler_timeout)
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
    if not processes:
        threads = WorkerThreads(workers)
        try:
            yield threads
        finally:
            threads.stop.set()
            threads.shutdown(wait=True, cancel_futures=True)
        return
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
    terminated, worker threads stopped after their current block (their batches are lost and
    re-run on resume); Dask tasks are cancelled."""
    for f in futures:
        f.cancel()
    if isinstance(executor, WorkerThreads):
        executor.stop.set()
        executor.shutdown(wait=True, cancel_futures=True)
    elif isinstance(executor, ProcessPoolExecutor):
        procs = list((getattr(executor, "_processes", None) or {}).values())
        executor.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(5)
    else:
        executor.shutdown(wait=False)


#: How often [s] the main thread looks at the stop flag while batches run elsewhere.
STOP_POLL_S = 0.05


def execute(
    tasks: Sequence[Task],
    on_done: Callable[[Task, list[dict[str, Any]]], None],
    executor: Executor | None = None,
    progress: Callable[[float], None] | None = None,
    stop: Callable[[], object] | None = None,
) -> None:
    """Run tasks in this process (in order) or on ``executor`` (as they complete; those that
    complete together in batch order), handing each finished batch to ``on_done``.
    ``progress(units_done_in_running_batch)`` is called during in-process batches. A failed
    batch raises `RunError`; an interrupt propagates.

    ``stop``: a flag (truthy once a stop was asked for, e.g. `formctl.cli.common.Interrupts`
    holding the stop signals) read between batches, after each block of ticks of an in-process
    batch and every `STOP_POLL_S` while batches run elsewhere; once set, the sweep ends as
    interrupted (`BatchInterrupted`) at that point. Raising the interrupt only there, never from
    a signal handler inside whatever runs, keeps it from being turned into another error on
    its way out (numpy, for one, reports an exception raised while it compares structured
    arrays as a TypeError)."""

    def check() -> None:
        if stop is not None and stop():
            raise BatchInterrupted("stopped")

    if executor is None:
        for task in tasks:
            check()
            n = len(task.units)

            def tick(k: int, total: int, n: int = n) -> None:
                check()
                if progress is not None and k < total:  # the batch's end is on_done's to tell
                    progress(n * k / total)

            hook = tick if progress is not None or stop is not None else None
            on_done(task, run_task(task, hook))
        return
    if isinstance(executor, WorkerThreads):
        futures = {executor.submit(run_task, task, executor.check): task for task in tasks}
    else:
        futures = {executor.submit(run_task, task): task for task in tasks}
    try:
        pending = set(futures)
        while pending:
            check()
            finished, pending = wait(pending, timeout=STOP_POLL_S, return_when=FIRST_COMPLETED)
            for fut in sorted(finished, key=lambda f: futures[f].index):
                task = futures[fut]
                try:
                    rows = fut.result()
                except KeyboardInterrupt:  # a thread's BatchInterrupted: the sweep was stopped
                    raise
                except CancelledError:
                    raise RunError(
                        f"batch {task.index} was cancelled: the Dask scheduler went away "
                        "(or cancelled it)"
                    ) from None
                except Exception as exc:
                    raise RunError(
                        f"batch {task.index} failed: {type(exc).__name__}: {exc}".rstrip(": ")
                    ) from None
                on_done(task, rows)
    except BaseException:
        stop_executor(executor, list(futures))
        raise
