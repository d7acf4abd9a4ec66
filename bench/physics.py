"""`make bench`, physics part: the MuJoCo backend against MuJoCo's own stepping, in one run.

Two ratios, each measured side by side in this process and alternated ``--repeat`` times (the
best of each side, and the median ratio of the pairs, so a machine shared with other work
is judged on timings taken under the same load):

* **physics against raw ``mj_step``** (target ≤ 1.3): the column3 run (adaptive and baseline,
  6000 ticks, 2 substeps of 5 physics steps: 120,000 ``mj_step``) through the per-tick loop,
  timed inside `PhysicsBackend.step` (wheel targets, stepping, poses, noise, observation),
  against a bare loop that replays the very MuJoCo calls of that run — each variant's
  actuator targets written, then ``mj_step(model, data, nstep)`` — on the same models from the
  same settled state (the replay ends on the run's own final positions, bit for bit, which is
  checked). Also shown: the whole `simulate` (planner, controller, recorder around it) against
  the same replay.
* **the command** (target ≤ 3): ``formctl run column3 --backend physics --no-plots`` against
  ``formctl run column3 --backend sim --no-plots``, whole commands in fresh interpreters.

The load average before and after is printed: the machine's other work slows both sides.

    .venv/bin/python bench/physics.py [--repeat 3] [--no-command]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from formctl.backends.physics import PhysicsBackend, physics_backend, require_mujoco
from formctl.experiments.run import variants_of
from formctl.loop.runner import build_batch, recorder, run_loop
from formctl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
BIN = Path(sys.executable).parent


class _Recording:
    """``mujoco`` as the backend calls it, logging every ``mj_step``: (variant, ctrl, nstep)."""

    def __init__(self, mj: Any, data: list[Any]) -> None:
        self._mj, self.calls = mj, []
        self._index = {id(d): b for b, d in enumerate(data)}

    def __getattr__(self, name: str) -> Any:
        return getattr(self._mj, name)

    def mj_step(self, model: Any, data: Any, nstep: int = 1) -> None:
        self.calls.append((self._index[id(data)], data.ctrl.copy(), nstep))
        self._mj.mj_step(model, data, nstep)


def _run(variants: list[Any], record: bool = False) -> tuple[float, float, PhysicsBackend, Any]:
    """One physics run through the per-tick loop: (seconds in `PhysicsBackend.step`, seconds
    of the whole loop, the backend, the recording of its MuJoCo calls or None)."""
    batch = build_batch(variants)
    be = physics_backend(batch)
    rec = _Recording(be.mj, be.data) if record else None
    if rec is not None:
        be.mj, reset = rec, be.reset

        def settled() -> Any:  # the loop's calls only: the replay starts settled
            obs = reset()
            rec.calls.clear()
            return obs

        be.reset = settled  # type: ignore[method-assign]
    step, spent = be.step, [0.0]

    def timed(u: Any) -> Any:
        t = time.perf_counter()
        out = step(u)
        spent[0] += time.perf_counter() - t
        return out

    be.step = timed  # type: ignore[method-assign]
    t = time.perf_counter()
    run_loop(batch, be, recorder(batch, True), variants[0].time.ticks)
    return spent[0], time.perf_counter() - t, be, rec


def _replay(variants: list[Any], calls: list[tuple[int, Any, int]]) -> tuple[float, Any]:
    """The recorded MuJoCo calls on a fresh backend's models and settled data, bare: seconds,
    and the variants' final positions (B, nq)."""
    mj = require_mujoco()
    be = physics_backend(build_batch(variants))
    be.reset()
    models, data = be.models, be.data
    ctrl = [d.ctrl for d in data]
    t = time.perf_counter()
    for b, c, n in calls:
        ctrl[b][:] = c
        mj.mj_step(models[b], data[b], n)
    return time.perf_counter() - t, np.stack([d.qpos.copy() for d in data])


def _command(backend: str, out: Path) -> float:
    cmd = [str(BIN / "formctl"), "run", str(COLUMN3), "--backend", backend, "--no-plots"]
    t = time.perf_counter()
    subprocess.run([*cmd, "--out", str(out), "-q"], check=True, capture_output=True)
    return time.perf_counter() - t


def _pairs(n: int, a: Callable[[], float], b: Callable[[], float]) -> tuple[list[float], ...]:
    """n alternated timings of a and b."""
    ta, tb = [], []
    for _ in range(n):
        ta.append(a())
        tb.append(b())
    return ta, tb


def _line(label: str, ta: list[float], tb: list[float], target: float) -> str:
    ratios = [x / y for x, y in zip(ta, tb, strict=True)]
    med = statistics.median(ratios)
    verdict = "meets" if med <= target else "misses"
    return (
        f"{label:<38} {min(ta):7.2f} s / {min(tb):6.2f} s   best {min(ta) / min(tb):5.2f}×   "
        f"median of pairs {med:5.2f}×  (target ≤ {target:g}: {verdict})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="alternated pairs of each timing")
    ap.add_argument("--no-command", action="store_true", help="skip the whole-command timings")
    args = ap.parse_args()
    base = load_scenario(COLUMN3)
    _, variants = variants_of(base)
    print(f"physics bench — column3, {len(variants)} variants, {base.time.ticks} ticks; load "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")  # fmt: skip

    _run(variants)  # warm-up: compiled kernels, MuJoCo's first model
    _, _, be, rec = _run(variants, record=True)
    steps = sum(n for _, _, n in rec.calls)
    raw_s, final = _replay(variants, rec.calls)
    same = np.array_equal(final, np.stack([d.qpos for d in be.data]))
    print(f"{steps:,} mj_step in {len(rec.calls):,} calls; the replay ends where the run did: "
          f"{'yes, bit for bit' if same else 'NO'}")  # fmt: skip
    backend, loop, raw = [], [], []
    for _ in range(args.repeat):
        s, total, _, _ = _run(variants)
        backend.append(s)
        loop.append(total)
        raw.append(_replay(variants, rec.calls)[0])
    print(_line("PhysicsBackend.step / raw mj_step", backend, raw, 1.3))
    print(_line("whole simulate() / raw mj_step", loop, raw, 3.0))

    if not args.no_command:
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp)
            _command("sim", out)  # warm the caches of both
            _command("physics", out)
            phys, sim = _pairs(
                args.repeat, lambda: _command("physics", out), lambda: _command("sim", out)
            )
        print(_line("formctl run --backend physics / sim", phys, sim, 3.0))
    print(f"load {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
