"""Results folders for the report tests, made like a user makes them: runs by the real
`formctl run` (short: 8 s, settled after 3 s), an interrupted one, a crashed one, a broken one,
and sweep folders written by hand after the `formctl sweep` contract (complete, without plots or
fields, incomplete, two-parameter with diverged points)."""

from __future__ import annotations

import itertools
import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from matplotlib.figure import Figure
from typer.testing import CliRunner

from formctl.cli import app
from formctl.experiments.run import run_experiment
from formctl.scenario import dump_scenario, load_scenario

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "formctl" / "scenarios" / "column3.yaml"
SHORT = ["--set", "time.duration=8", "--set", "time.settle=3"]
PNG = b"\x89PNG\r\n\x1a\n"


def cli(*args: str, ok: bool = True) -> Any:
    """Run formctl in-process; by default assert it succeeded."""
    result = CliRunner().invoke(app, list(args), catch_exceptions=False)
    if ok:
        assert result.exit_code == 0, result.output
    return result


def fresh_run(root: Path, *extra: str) -> Path:
    """`formctl run` into root with the short settings; returns the new run folder."""
    before = set(root.glob("*/*"))
    cli("run", str(SCENARIO), "--out", str(root), *SHORT, *extra)
    (new,) = set(root.glob("*/*")) - before
    return new


# ------------------------------------------------------------------------------------------
# sweep folders after the contract of `formctl sweep`


def tiny_png(text: str) -> bytes:
    import io

    fig = Figure(figsize=(2, 1))
    fig.text(0.5, 0.5, text, ha="center")
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_sweep(
    root: Path,
    label: str,
    stamp: str,
    grid: dict[str, list[Any]],
    seeds: tuple[int, ...] = (1, 2),
    diverged: Callable[[dict[str, Any]], bool] = lambda p: False,
    finished: bool = True,
    plot: bool = True,
    full_summary: bool = True,
) -> Path:
    """A sweep folder as `formctl sweep` leaves it. Adaptive metrics grow with μ (path deviation
    0.0005 + 0.02 μ + 1e-4·seed m, formation error 1 + 40 μ %); the baseline sits at 0.05 m /
    45 %; ``diverged(point)`` marks adaptive rows diverged. ``finished=False`` stops after the
    ledger (INCOMPLETE, no points.csv, no summary)."""
    d = root / "sweeps" / label / stamp
    d.mkdir(parents=True)
    base = yaml.safe_load(dump_scenario(load_scenario(SCENARIO)))
    params = list(grid)
    (d / "INCOMPLETE").write_text("this folder was not finished\n")
    spec = {
        "base": base,
        "grid": grid,
        "seeds": list(seeds),
        "baseline": True,
        "fingerprint": f"fp-{label}-{stamp}",
    }
    (d / "sweep.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    rows: list[dict[str, Any]] = []
    for i, values in enumerate(itertools.product(*grid.values())):
        point = dict(zip(params, values, strict=True))
        mu = float(point.get("controller.mu", 0.05))
        for seed in seeds:
            for variant in ("adaptive", "baseline"):
                div = variant == "adaptive" and diverged(point)
                dev, fe = (
                    (0.0005 + 0.02 * mu + 1e-4 * seed, 1 + 40 * mu)
                    if variant == "adaptive"
                    else (0.05, 45.0)
                )
                rows.append(
                    {
                        "point": i,
                        "seed": seed,
                        "variant": variant,
                        **point,
                        "formation_error_max_pct": None if div else fe,
                        "path_deviation_max_m": None if div else dev,
                        "pass": (not div) and fe <= 5 and dev <= 0.01,
                        "diverged": div,
                        "diverged_at_s": 0.4 if div else None,
                    }
                )
    batches = [rows[k : k + 4] for k in range(0, len(rows), 4)]
    with open(d / "ledger.jsonl", "w") as f:
        for k, batch in enumerate(batches if finished else batches[:3]):
            f.write(json.dumps({"batch": k, "rows": batch}) + "\n")
        if not finished:
            f.write('{"batch": 3, "rows": [{"point"')  # torn by the kill
    if not finished:
        return d
    import pandas as pd

    pd.DataFrame(rows).to_csv(d / "points.csv", index=False)
    n_points = len(list(itertools.product(*grid.values())))
    n_div = len({r["point"] for r in rows if r["diverged"]})
    summary: dict[str, Any] = {
        "formctl": "0.1.0",
        "sweep_dir": str(d),
        "scenario": "column3",
        "created": f"{stamp[:4]}-{stamp[4:6]}-{stamp[6:8]}T{stamp[9:11]}:{stamp[11:13]}:"
        f"{stamp[13:15]}",
        "status": "complete",
        "params": params,
        "grid": grid,
        "points": n_points,
        "seeds": list(seeds),
        "diverged": n_div,
        "metric": "path_deviation_max_m",
    }
    if full_summary:
        summary.update(
            {
                "stable_interval": {"low": 0.01, "high": 0.5},
                "predicted_bound": {"controller.mu": 0.0008},
                "best": {
                    "controller.mu": 0.01,
                    "path_deviation_max_m": 0.00085,
                    "formation_error_max_pct": 1.4,
                },
                "plots": ["sweep.png"],
            }
        )
    if plot:
        (d / "sweep.png").write_bytes(tiny_png(f"{label} sweep.png"))
    (d / "summary.json").write_text(json.dumps(summary, indent=2))
    (d / "INCOMPLETE").unlink()
    return d


MU = [0.001, 0.002, 0.01, 0.05, 0.2, 0.5]


def below(limit: float) -> Callable[[dict[str, Any]], bool]:
    return lambda p: float(p["controller.mu"]) < limit


# ------------------------------------------------------------------------------------------
# the fixture tree


class Tree:
    """The fixture results/ folder and what each folder is."""

    root: Path
    plotted: Path  # complete, figures written; adaptive PASS, baseline FAIL
    mu01: Path  # complete, --no-plots, μ = 0.1 and stronger disturbances
    strict: Path  # complete, criteria.path_deviation_m = 0.0005: adaptive FAIL by its own rule
    diverged: Path  # complete, μ = 0.002: adaptive diverges
    interrupted: Path  # Ctrl-C during the simulation, --no-plots, the adaptive variant alone
    crashed: Path
    broken: Path
    junk: Path
    sweep_full: Path
    sweep_bare: Path
    sweep_running: Path
    sweep_2d: Path


def build_tree(root: Path, plotted: Path) -> Tree:
    """The fixture folders in ``root``; ``plotted`` (a `fresh_run` with its figures) is copied
    in under its own scenario and stamp."""
    t = Tree()
    t.root = root
    t.plotted = root / plotted.parent.name / plotted.name
    shutil.copytree(plotted, t.plotted)
    t.mu01 = fresh_run(
        root, "--no-plots", "--set", "controller.mu=0.1", "--set", "disturbance.scale=1.5"
    )
    t.strict = fresh_run(root, "--no-plots", "--set", "criteria.path_deviation_m=0.0005")
    t.diverged = fresh_run(root, "--no-plots", "--set", "controller.mu=0.002")

    calls = []

    def stop(done: int, total: int) -> None:  # Ctrl-C after the first progress report
        calls.append(done)
        if done < total:
            raise KeyboardInterrupt

    s = load_scenario(SCENARIO, ["time.duration=8", "time.settle=3"])
    t.interrupted = run_experiment(s, root, baseline=False, plots=False, progress=stop).folder
    t.crashed = root / "column3" / "20200101-000000"
    shutil.copytree(t.plotted, t.crashed)
    (t.crashed / "summary.json").unlink()
    for png in t.crashed.glob("*.png"):
        png.unlink()
    (t.crashed / "INCOMPLETE").write_text("this folder was not finished\n")
    t.broken = root / "column3" / "20200101-000001"
    shutil.copytree(t.mu01, t.broken)
    (t.broken / "summary.json").write_text('{"scenario": "column3", "variants": ')
    t.junk = root / "notes" / "misc"
    t.junk.mkdir(parents=True)
    (t.junk / "todo.txt").write_text("nothing to see\n")
    t.sweep_full = write_sweep(
        root, "column3-mu", "20261212-101500", {"controller.mu": MU}, diverged=below(0.005)
    )
    t.sweep_bare = write_sweep(
        root,
        "column3-mu",
        "20261212-101600",
        {"controller.mu": MU},
        diverged=below(0.005),
        plot=False,
        full_summary=False,
    )
    t.sweep_running = write_sweep(
        root, "column3-mu", "20261212-101700", {"controller.mu": MU}, finished=False
    )
    t.sweep_2d = write_sweep(
        root,
        "column3-mu-dt",
        "20261212-101800",
        {"controller.mu": [0.002, 0.01, 0.05], "time.dt": [0.005, 0.01]},
        seeds=(1,),
        diverged=below(0.005),
        plot=False,
        full_summary=False,
    )
    return t


def images(page: str) -> list[str]:
    """The ``src`` of every image of an HTML page (thumbnails included)."""
    return re.findall(r'<img\b[^>]*?\ssrc="([^"]*)"', page)
