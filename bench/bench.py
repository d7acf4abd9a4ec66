"""`make bench`: formctl's throughput against a plain numpy loop measured in the same run.

A robot-step is one robot advanced by one control tick. For formctl it includes everything a
tick does: planning, the filtered differentiator, the adaptive law, the simulator's substeps and
the metrics. The **plain loop** only integrates unicycles (Euler) under a proportional
go-to-point controller, vectorised, for the same robot-steps: for the sweep, in its fastest
layout (formctl's batch widths, two halves or one array), so that formctl's batch size cannot
flatter the ratio.

Counted as a user meets it: the **wall time of the whole command** — Python start-up,
imports, loading the compiled kernels, building the scenarios, simulating, writing the folder —
against the plain loop over the **useful** robot-steps only (`formctl sweep mu --values <1000
values> --no-baseline` on column3: 1000 × 3 robots × 6000 ticks = 18 M), for

* the command in this process, with ``--workers 2``, and on a Dask cluster of two local workers
  (``dask scheduler`` and ``dask worker`` started here on 127.0.0.1, warmed by one small sweep:
  a cluster outlives a sweep);
* what the two targets ask of this machine, in the same run: the **two-core gain** (the plain
  loop compiled, its halves one after the other, then at once in two threads: the most
  ``--workers 2`` can gain), the serial part both targets together allow at that gain, and
  ``python -c "import numpy, numba"`` (a floor under every command that simulates);
* ``--edge`` against the 1000-point grid for the same edge (runs, seconds, and the edges), and
  against a 10⁴-point grid (run once here with ``--workers 2``; ``--no-grid10k`` skips it):
  the edge should lie within 1 % of that grid's in ≤ 5 % of its runs.

Also measured: the **physics backend** — the single column3 run on rigid bodies (`--backend
physics`, MuJoCo, 1 ms physics steps through the per-tick loop), timed once (target: under 10 s
on 2 cores); a **tracker** figure (`tracker_bench`: `formctl track` on rendered 1280×720 frames of
a 2 × 1.5 m arena, six robots with 5 cm markers, on one core: frames per second,
capture-to-send latency, accuracy against the true poses; ``--tracker-only`` runs just that).

First, **start-up**: whole commands as a user types them (a fresh interpreter each, best of
``--repeat``), as seconds and as ratios to ``python -c "import typer"`` measured in the same
run: ``formctl --help``, ``formctl validate``, ``formctl run column3`` with and without its
figures, and a report of 200 runs (its size, and the time headless Chromium needs to open it,
minus its time for a blank page). The targets are seconds on this machine when it is idle,
where ``import typer`` takes `TYPER_IDLE_S`; the ratio target is target / `TYPER_IDLE_S`, so
a loaded machine (slower typer too) is judged fairly.

Beside it, the **engine figure**: the sweep engine alone in this process, the
1000-point sweep *with* its baseline counted as 2000 scenarios' robot-steps, against the plain
loop over those. A benchmark, not a test: nothing fails.

    .venv/bin/python bench/bench.py [--points 1000] [--repeat 3] [--no-grid10k] [--startup-only]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from formctl.experiments.run import variants_of
from formctl.loop.runner import simulate
from formctl.scenario import Scenario, load_scenario
from formctl.sweep.run import run_sweep
from formctl.sweep.spec import SweepSpec, build_spec

ROOT = Path(__file__).resolve().parents[1]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
BIN = Path(sys.executable).parent


def plain_loop(width: int, ticks: int, dt: float, seed: int = 0) -> float:
    """Seconds to drive ``width`` unicycles for ``ticks`` Euler steps of ``dt`` [s] toward
    goal points with v = k_ρ·ρ·cos α, ω = k_α·α (α: bearing error wrapped to (−π, π])."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-1, 1, width), rng.uniform(-1, 1, width)
    psi = rng.uniform(-np.pi, np.pi, width)
    gx, gy = rng.uniform(-1, 1, width), rng.uniform(-1, 1, width)
    k_rho, k_alpha = 0.5, 1.5
    start = time.perf_counter()
    for _ in range(ticks):
        dx, dy = gx - x, gy - y
        rho = np.hypot(dx, dy)
        alpha = (np.arctan2(dy, dx) - psi + np.pi) % (2 * np.pi) - np.pi
        v = k_rho * rho * np.cos(alpha)
        w = k_alpha * alpha
        x = x + v * np.cos(psi) * dt
        y = y + v * np.sin(psi) * dt
        psi = psi + w * dt
    return time.perf_counter() - start


def _compiled_plain_loop() -> Callable[..., None]:
    """`plain_loop`'s arithmetic compiled (numba, GIL released), in place on x, y, ψ."""
    from numba import njit

    @njit(nogil=True, cache=False)
    def loop(x, y, psi, gx, gy, ticks, dt):
        for _ in range(ticks):
            for i in range(x.shape[0]):
                dx, dy = gx[i] - x[i], gy[i] - y[i]
                rho = np.hypot(dx, dy)
                alpha = (np.arctan2(dy, dx) - psi[i] + np.pi) % (2 * np.pi) - np.pi
                v = 0.5 * rho * np.cos(alpha)
                x[i] += v * np.cos(psi[i]) * dt
                y[i] += v * np.sin(psi[i]) * dt
                psi[i] += 1.5 * alpha * dt

    return loop


def two_core_gain(width: int, ticks: int, dt: float, repeat: int) -> tuple[float, float, float]:
    """What two cores give this machine now to compiled code like formctl's kernels: the plain
    loop compiled, its two halves one after the other in one thread, then both at once in two
    threads (the GIL released, as `--workers 2` runs batches). → (one after the other [s],
    both at once [s], gain), each the best of ``repeat``: the most ``--workers 2`` could gain
    with no serial part at all."""
    import threading

    loop = _compiled_plain_loop()
    rng = np.random.default_rng(0)

    def half() -> list[np.ndarray]:
        n = width // 2
        return [rng.uniform(-1, 1, n) for _ in range(5)]

    def one_after_the_other() -> float:
        return sum(_timed(lambda h=h: loop(*h, ticks, dt)) for h in [half(), half()])

    def at_once() -> float:
        threads = [threading.Thread(target=loop, args=(*half(), ticks, dt)) for _ in range(2)]
        start = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return time.perf_counter() - start

    loop(*half(), 2, dt)  # compile
    alone, both = best_of(repeat, one_after_the_other), best_of(repeat, at_once)
    return alone, both, alone / both


def _wall_import(repeat: int) -> float:
    """Best wall time of ``python -c "import numpy, numba"``: a floor under any command that
    simulates [s]."""
    cmd = [sys.executable, "-c", "import numpy, numba"]
    return best_of(repeat, lambda: _timed(lambda: subprocess.run(cmd, check=True)))


def best_of(repeat: int, fn: Callable[[], float]) -> float:
    return min(fn() for _ in range(repeat))


def tracker_bench(frames: int) -> None:
    """The camera tracker on ``frames`` rendered frames (rendering not timed), one OpenCV
    thread: frames/s, capture-to-send latency p50/p99, position and heading error p99,
    detection rate (the issue's targets: ≥ 30 frames/s, ≤ 3 mm, ≤ 2°, ≥ 99 %)."""
    try:
        import cv2
    except ImportError:
        print("\ntracker: skipped (pip install 'formctl[camera]')")
        return
    from formctl.scenario import TrackingAnchor
    from formctl.tracking.floor import Anchors
    from formctl.tracking.frames import from_images
    from formctl.tracking.outputs import datagram
    from formctl.tracking.render import Scene, SyntheticCamera, overhead_camera
    from formctl.tracking.tracker import Tracker, TrackerSetup

    cv2.setNumThreads(1)
    corners = [(0.05, 0.05), (1.95, 0.05), (1.95, 1.45), (0.05, 1.45)]
    anchors = Anchors.from_config(
        [TrackingAnchor(id=46 + i, position=p) for i, p in enumerate(corners)], 0.05
    )
    scene = Scene(anchors)
    cal, pose = overhead_camera(1280, 720, scene)
    cam = SyntheticCamera(cal, pose, scene, seed=1)
    rng = np.random.default_rng(0)
    ids = list(range(6))
    truths, images = [], []
    while len(truths) < frames:
        p = np.column_stack(
            [rng.uniform(0.15, 1.85, 6), rng.uniform(0.15, 1.35, 6), rng.uniform(-np.pi, np.pi, 6)]
        )
        d = np.hypot(*(p[:, None, :2] - p[None, :, :2]).transpose(2, 0, 1))
        if (d + np.eye(6)).min() > 0.1:  # 70 mm robots do not overlap
            truths.append(p)
            images.append(cam.render(ids, p))
    tracker = Tracker(TrackerSetup(cal, anchors, ids, 0.05, 0.05, "DICT_4X4_50"))
    latency, pos, head, seen = [], [], [], 0
    start = time.perf_counter()
    for frame, truth in zip(from_images(images), truths, strict=True):
        tf = tracker.process(frame)
        datagram(tf)
        latency.append(time.monotonic() - frame.mono)
        for i, p in zip(tf.robots.ids.tolist(), tf.robots.poses, strict=True):
            seen += 1
            pos.append(np.hypot(*(p[:2] - truth[i, :2])))
            head.append(abs((p[2] - truth[i, 2] + np.pi) % (2 * np.pi) - np.pi))
    wall = time.perf_counter() - start
    px = cal.camera_matrix[0, 0] * 0.05 / pose.centre[2]
    print(
        f"\ntracker, one core: {frames} frames 1280x720, 6 robots, 5 cm markers (~{px:.0f} px): "
        f"{frames / wall:.1f} frames/s; capture-to-send latency p50 "
        f"{np.percentile(latency, 50) * 1e3:.1f} ms, p99 {np.percentile(latency, 99) * 1e3:.1f} ms"
    )
    print(
        f"tracker accuracy: position p99 {np.percentile(pos, 99) * 1e3:.2f} mm, heading p99 "
        f"{np.degrees(np.percentile(head, 99)):.2f}°, detected {seen / (6 * frames):.1%} "
        "(targets ≥ 30 frames/s, ≤ 3 mm, ≤ 2°, ≥ 99 %)"
    )


def _timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in [str(ROOT), env.get("PYTHONPATH")] if p)
    return env


def command(out: Path, *args: str) -> tuple[float, dict]:
    """Wall time of ``formctl sweep ARGS --json --no-plots`` as a user runs it, and its summary."""
    argv = [str(BIN / "formctl"), "sweep", *args, "--json", "--no-plots", "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(argv, env=_env(), capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"bench: {' '.join(argv[1:4])} … failed: {done.stderr.strip()[-300:]}")
    return seconds, json.loads(done.stdout)


class LocalDask:
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1 (the real CLIs)."""

    def __init__(self, tmp: Path, workers: int = 2):
        file = tmp / "scheduler.json"
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": _env()}
        self.procs = [
            subprocess.Popen(
                [
                    str(BIN / "dask"),
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(file),
                ],
                **quiet,
            )  # fmt: skip
        ]
        while not file.exists():
            time.sleep(0.05)
        self.address = json.loads(file.read_text())["address"]
        for _ in range(workers):
            self.procs.append(
                subprocess.Popen(
                    [
                        str(BIN / "dask"),
                        "worker",
                        "--scheduler-file",
                        str(file),
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--no-dashboard",
                    ],
                    **quiet,
                )  # fmt: skip
            )

    def close(self) -> None:
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            p.wait(20)


#: ``python -c "import typer"`` on this machine when idle [s] (2 cores, measured 0.064 s).
TYPER_IDLE_S = 0.065
#: Start-up targets on this machine when idle [s].
STARTUP_TARGETS = {"help": 0.25, "validate": 0.4, "run --no-plots": 0.6, "run": 1.2}
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _wall(cmd: list[str], cwd: Path) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=ENV, check=True, capture_output=True)
    return time.perf_counter() - start


def startup(repeat: int) -> None:
    """Whole commands in fresh interpreters, against ``import typer`` in the same run."""
    fc = [sys.executable, "-m", "formctl"]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        out = ["--out", str(work / "results")]
        _wall([*fc, "run", "column3", "--no-plots", *out], work)  # compiled and cached
        cases = {
            "help": [*fc, "--help"],
            "validate": [*fc, "validate", str(COLUMN3)],
            "run --no-plots": [*fc, "run", "column3", "--no-plots", *out],
            "run": [*fc, "run", "column3", *out],
        }
        typer_s = best_of(repeat, lambda: _wall([sys.executable, "-c", "import typer"], work))
        print(f"start-up (best of {repeat}; import typer: {typer_s:.3f} s now, "
              f"{TYPER_IDLE_S:.3f} s idle)")  # fmt: skip
        print(f"{'formctl …':24} {'seconds':>8} {'× typer':>8} {'target':>8} {'target ×':>9}")
        for name, cmd in cases.items():
            t = best_of(repeat, lambda cmd=cmd: _wall(cmd, work))
            target = STARTUP_TARGETS[name]
            print(f"{name:24} {t:>8.3f} {t / typer_s:>8.1f} {target:>8.2f} "
                  f"{target / TYPER_IDLE_S:>9.1f}")  # fmt: skip
        report_of_200(work)
    print()


def report_of_200(work: Path) -> None:
    """Size of the report of 200 runs and the time headless Chromium takes to open it."""
    folders = sorted((work / "results" / "column3").iterdir())
    first = next(f for f in folders if (f / "fig2_trajectories.png").exists())
    for old in folders:
        if old != first:
            shutil.rmtree(old)
    for k in range(1, 200):
        shutil.copytree(first, first.parent / f"20260110-10{k // 60:02d}{k % 60:02d}")
    page_dir = work / "report"
    cmd = [sys.executable, "-m", "formctl", "report", str(work / "results"), "--format", "html"]
    subprocess.run([*cmd, "--out", str(page_dir)], env=ENV, check=True, capture_output=True)
    page = page_dir / "index.html"
    size = page.stat().st_size
    line = f"report of 200 runs: {size / 1e6:.1f} MB (target < 20 MB)"
    browser = next((b for b in ("chromium", "chromium-browser", "google-chrome")
                    if shutil.which(b)), None)  # fmt: skip
    if browser is None:
        print(line + "; no chromium to time its opening")
        return
    blank = work / "blank.html"
    blank.write_text("<!DOCTYPE html><title>blank</title>")

    def opened(p: Path) -> float:
        profile = f"--user-data-dir={work / 'profile'}"
        cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", profile]
        cmd += ["--dump-dom", p.resolve().as_uri()]
        start = time.perf_counter()
        subprocess.run(cmd, capture_output=True, env={**os.environ, "HOME": str(work)})
        return time.perf_counter() - start

    t = min(opened(page) for _ in range(2)) - min(opened(blank) for _ in range(2))
    print(line + f"; opens in {t:.2f} s in headless Chromium beyond a blank page (target < 2 s)")


def kernel_ns(points: int, repeat: int, lanes: bool) -> float:
    """ns per nominal robot-step (scenarios × robots × ticks, diverged ones counted in full) of
    the sweep's compiled block on the column3 μ sweep of ``points`` values in batches of 128
    (the command's in-process batch), ``lanes``: `kernels.sweep_soa_block`, else
    `kernels.sweep_block`. Only the blocks are timed, not building the batches, in this
    thread's CPU time (`time.thread_time`): the compute the block costs, which other jobs on
    the machine do not inflate the way they inflate its wall time."""
    from formctl.loop.fused import run_fused
    from formctl.loop.runner import build_batch, recorder, simulator

    base = load_scenario(COLUMN3)
    mus = np.logspace(-4, 0, points)
    scen = [
        base.model_copy(update={"controller": base.controller.model_copy(update={"mu": float(m)})})
        for m in mus
    ]
    ticks = base.time.ticks

    def once() -> float:
        seconds = 0.0
        for i in range(0, points, 128):
            batch = build_batch(scen[i : i + 128])
            sim = simulator(batch)
            rec = recorder(batch, False, sim.block)
            start = time.thread_time()
            run_fused(batch, sim, rec, ticks, lanes=lanes)
            seconds += time.thread_time() - start
        return seconds

    once()  # warm-up: the compiled kernels
    return best_of(repeat, once) / (points * base.formation.robots * ticks) * 1e9


def _planned(base: Scenario, n: int) -> SweepSpec:
    """The plan of a μ grid of ``n`` points with its baseline, every point validated."""
    return build_spec(base, [f"mu=logspace(-4,0,{n})"], yes=True)


def compute_limit(repeat: int, sizes: list[int]) -> None:
    """The sweep against its compute limit, measured in this run: the compiled sweep tick's ns
    per nominal robot-step (structure of arrays; variant by variant beside it), then the whole
    command `formctl sweep 'mu=logspace(-4,0,N)' --no-baseline --no-plots` at each N, in this
    process and with ``--workers 2``, as seconds and as multiples of the limit (the kernel's
    ns × N × robots × ticks: what the simulation alone costs on one core). Planning (every
    point validated, the runs it shares found) is timed on its own at 10⁴ and 10⁵ points."""
    base = load_scenario(COLUMN3)
    robots, ticks = base.formation.robots, base.time.ticks
    soa = kernel_ns(1000, repeat, lanes=True)
    by_variant = kernel_ns(1000, repeat, lanes=False)
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores)")
    print("Sweep kernel, column3 μ = logspace(-4, 0, 1000) (a third diverge), batches of 128:")
    print(f"  structure of arrays (sweep_soa_block)  {soa:6.1f} ns per nominal robot-step")
    print(
        f"  variant by variant (sweep_block)       {by_variant:6.1f} ns per nominal robot-step "
        f"({by_variant / soa:.2f}× the lanes)"
    )
    for n in (10_000, 100_000):
        plan_s = best_of(1 if n > 10_000 else repeat, lambda n=n: _timed(lambda: _planned(base, n)))
        print(
            f"  planning {n:>7,} points with the baseline (build_spec)  {plan_s:6.2f} s "
            f"({plan_s / n * 1e6:.0f} µs a point)"
        )
    print(f"{'whole command':34} {'seconds':>8} {'× limit':>8} {'--workers 2':>12} {'gain':>6}")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for n in sizes:
            limit = soa * 1e-9 * n * robots * ticks
            grid = [f"mu=logspace(-4,0,{n})", "--no-baseline"]
            if n > 10_000:
                grid.append("--yes")
            one, _ = command(tmp / f"a{n}", *grid)
            two, _ = command(tmp / f"b{n}", *grid, "--workers", "2")
            print(
                f"  {n:>7,} points (limit {limit:6.2f} s) {one:>7.2f}s {one / limit:>7.2f}× "
                f"{two:>11.2f}s {one / two:>5.2f}×"
            )
    print(f"load average after: {os.getloadavg()[0]:.2f}\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=1000, help="μ values of the sweep")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for the short timings")
    ap.add_argument("--no-grid10k", action="store_true", help="skip the 10⁴-point grid")
    ap.add_argument("--tracker-only", action="store_true", help="only the tracker figures")
    ap.add_argument("--tracker-frames", type=int, default=300, help="frames of the tracker bench")
    ap.add_argument("--startup-only", action="store_true", help="only the start-up figures")
    ap.add_argument("--limit-only", action="store_true", help="only the compute-limit figures")
    ap.add_argument(
        "--points100k", action="store_true", help="also the 10⁵-point sweep against the limit"
    )
    args = ap.parse_args()
    if args.limit_only:
        compute_limit(args.repeat, [1000, 10_000] + ([100_000] if args.points100k else []))
        return
    if not args.tracker_only:
        startup(args.repeat)
    if args.startup_only:
        return
    if args.tracker_only:
        tracker_bench(args.tracker_frames)
        return

    compute_limit(args.repeat, [1000, 10_000] + ([100_000] if args.points100k else []))
    base = load_scenario(COLUMN3)
    ticks, dt, robots = base.time.ticks, base.time.dt, base.formation.robots
    print(
        f"formctl bench — {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}, numpy {np.__version__}"
    )
    print(f"column3: {robots} robots, {ticks} ticks of {dt:g} s\n")

    # Single run: adaptive + baseline, as `formctl run` (time series kept).
    _, variants = variants_of(base)
    simulate(variants, keep=True)  # warm-up: compiled kernels, caches
    single_s = best_of(args.repeat, lambda: _timed(lambda: simulate(variants, keep=True)))
    single_steps = len(variants) * robots * ticks
    plain_single_s = best_of(args.repeat, lambda: plain_loop(len(variants) * robots, ticks, dt))
    # The same run on the physics backend (MuJoCo): once, it takes seconds.
    physics_s = _timed(lambda: simulate(variants, keep=True, backend="physics"))

    values = build_spec(base, [f"mu=logspace(-4,0,{args.points})"]).grid["controller.mu"]
    mu = ",".join(repr(v) for v in values)
    useful = args.points * robots * ticks
    lean = build_spec(base, ["mu"], values=mu, baseline=False)
    # The plain loop's best layout of the same robot-steps, whatever formctl's batch size:
    # the command's batch widths, two halves, or one array.
    total = args.points * robots
    layouts = {
        "formctl's batches": [len(t.units) * robots for t in lean.tasks],
        "two halves": [total // 2, total - total // 2],
        "one array": [total],
    }

    def plain_useful() -> float:
        times = {k: sum(plain_loop(w, ticks, dt) for w in ws) for k, ws in layouts.items()}
        fastest = min(times, key=lambda k: times[k])
        plain_layout.append(f"{fastest} ({', '.join(f'{k} {v:.2f} s' for k, v in times.items())})")
        return times[fastest]

    plain_layout: list[str] = []

    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        # Engine counting: the engine in this process, baseline runs counted.
        spec = build_spec(base, [f"mu=logspace(-4,0,{args.points})"])
        old_steps = 2 * args.points * robots * ticks
        old_s = _timed(lambda: run_sweep(spec, tmp / "old", plots=False))
        old_widths = [2 * len(t.units) * robots for t in spec.tasks]
        plain_old_s = sum(plain_loop(w, ticks, dt) for w in old_widths)

        # New counting: whole commands, useful robot-steps, plain loop in the same run.
        cmd = ["mu", "--values", mu, "--no-baseline"]
        p1 = plain_useful()
        inproc_s, grid = command(tmp / "a", *cmd)
        workers_s, _ = command(tmp / "b", *cmd, "--workers", "2")
        cluster = LocalDask(tmp)
        try:
            command(tmp / "warm", "mu=0.01,0.1", "--no-baseline", "--scheduler", cluster.address)
            dask_s, _ = command(tmp / "c", *cmd, "--scheduler", cluster.address)
        finally:
            cluster.close()
        edge_s, edge = command(tmp / "d", "mu", "--edge")
        p2 = plain_useful()
        grid10k = None
        if not args.no_grid10k:
            grid10k = command(
                tmp / "e", "mu=logspace(-4,0,10000)", "--no-baseline", "--workers", "2"
            )
    plain_s = min(p1, p2)

    print("Counted as a user meets it: whole command wall time, useful robot-steps")
    print(f"{'':44} {'robot-steps':>12} {'formctl':>9} {'plain loop':>11} {'formctl/plain':>14}")
    rows = [
        (f"{args.points}-point μ sweep, in-process", useful, inproc_s, plain_s),
        (f"{args.points}-point μ sweep, --workers 2", useful, workers_s, plain_s),
        (f"{args.points}-point μ sweep, Dask 2 local workers", useful, dask_s, plain_s),
    ]
    for label, steps, t, tp in rows:
        print(f"{label:44} {steps:>12,} {t:>8.2f}s {tp:>10.2f}s {tp / t:>13.1%}")
    print(
        f"  --workers 2: {inproc_s / workers_s:.2f}× in-process; Dask (2 workers): "
        f"{inproc_s / dask_s:.2f}× in-process; plain loop {p1:.2f} s before, {p2:.2f} s after"
    )
    print(f"  plain loop: its fastest layout of the same robot-steps, {plain_layout[-1]}")
    # What the two targets ask of this machine, measured in this run: the most two cores give,
    # and the start-up no command that simulates can go below.
    alone, both, gain = two_core_gain(total, ticks, dt, args.repeat)
    floor = _wall_import(args.repeat)
    print(
        f"  two cores: the plain loop compiled, its halves {alone:.2f} s one after the other, "
        f"{both:.2f} s at once in two threads: {gain:.2f}× (the most --workers 2 gains here)"
    )
    if gain > 1.7:
        # Serial part S, parallel part P: S + P ≤ 2 × plain and (S + P)/(S + P/g) ≥ 1.7
        # together need S ≤ 2 × plain × (1 − 1.7/g)/(1.7 − 1.7/g): 0.35 × plain at g = 2.
        room = 2 * plain_s * (1 - 1.7 / gain) / (1.7 - 1.7 / gain)
        allowed = f"allow a serial part (start-up, planning, writing) of at most {room:.2f} s"
    else:
        allowed = "cannot hold here: two cores give less than 1.7× even with no serial part"
    print(
        f"  both targets together {allowed}; python -c 'import numpy, numba' alone takes "
        f"{floor:.2f} s"
    )

    (point,) = edge["edges"]
    e = point["edges"][0]
    low = grid["stable_interval"]["low"]
    print(f"\n--edge against the {args.points}-point grid (whole commands, --no-baseline)")
    print(
        f"  grid:   {args.points:>6} runs {inproc_s:7.2f} s   stable from μ = {low:.5g}\n"
        f"  --edge: {edge['runs_done']:>6} runs {edge_s:7.2f} s   edge μ = {e['value']:.5g} "
        f"[{e['bracket']['low']:.5g}, {e['bracket']['high']:.5g}]   "
        f"({abs(e['value'] / low - 1):.2%} from the grid's, {edge['runs_done'] / args.points:.1%} "
        f"of its runs, {inproc_s / edge_s:.1f}× faster); plain loop for its runs "
        f"{plain_s * edge['runs_done'] / args.points:.2f} s"
    )
    if grid10k is not None:
        g_s, g = grid10k
        g_low = g["stable_interval"]["low"]
        print(
            f"  10⁴ grid (--workers 2): 10000 runs {g_s:7.1f} s, stable from μ = {g_low:.5g}: "
            f"the edge is {abs(e['value'] / g_low - 1):.2%} from it in "
            f"{edge['runs_done'] / 10000:.2%} of its runs (target: ≤ 1 % in ≤ 5 %)"
        )

    print("\nEngine figure (the engine alone, baseline robot-steps counted)")
    print(f"{'':44} {'robot-steps':>12} {'formctl':>9} {'robot-steps/s':>14} {'formctl/plain':>14}")
    for label, steps, t, tp in [
        ("single column3 run (B=2, 6 robots)", single_steps, single_s, plain_single_s),
        ("the same, physics backend (MuJoCo)", single_steps, physics_s, plain_single_s),
        (f"{args.points}-point μ sweep + baseline, engine", old_steps, old_s, plain_old_s),
    ]:
        print(f"{label:44} {steps:>12,} {t:>8.2f}s {steps / t:>14,.0f} {tp / t:>13.1%}")
    print(
        "\ntargets: whole command ≥ 50 % of the plain loop, --workers 2 ≥ 1.7× in-process; "
        "single run ≥ 100,000 robot-steps/s, engine ≥ 25 %; physics single run < 10 s"
    )
    si, pb = grid["stable_interval"], grid["predicted_bound"]["controller.mu"]
    print(
        f"column3 μ sweep: stable {si['low']:.4g} ≤ μ ≤ {si['high']:.4g}, predicted "
        f"bound μ ≥ {pb:.4g}, {grid['diverged']} of {grid['points']} points diverged"
    )

    tracker_bench(args.tracker_frames)


if __name__ == "__main__":
    main()
