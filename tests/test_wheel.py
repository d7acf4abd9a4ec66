"""The wheel installs anywhere: built from this tree, installed with its dependencies into a
fresh virtual environment (no system site-packages, no PYTHONPATH), run from a folder outside
the repository by scenario name.

Slow (an install of numpy, numba, pandas, matplotlib… and the first compilation), so it is
marked ``wheel`` and left out of the default run; ``.ci/run`` runs it on its own:

    python -m pytest -m wheel tests/test_wheel.py

pip uses the machine's configuration (its index and wheel cache), as a user's pip would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.wheel


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, f"{cmd}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done


def test_the_wheel_installs_in_a_fresh_venv_and_runs_column3_by_name(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cache")  # a fresh install's empty cache
    dist, venv, work = tmp_path / "dist", tmp_path / "venv", tmp_path / "elsewhere"
    work.mkdir()
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)],
         tmp_path, env)  # fmt: skip
    (wheel,) = dist.glob("formctl-*.whl")
    _run([sys.executable, "-m", "venv", str(venv)], tmp_path, env)
    bin_ = venv / "bin"
    _run([str(bin_ / "python"), "-m", "pip", "install", "-q", str(wheel)], tmp_path, env)

    site = _run([str(bin_ / "python"), "-c", "import formctl, sys; print(formctl.__file__)"],
                work, env).stdout.strip()  # fmt: skip
    pkg = Path(site).parent
    assert str(ROOT) not in site and (pkg / "py.typed").is_file()
    assert (pkg / "scenarios" / "column3.yaml").is_file()

    ran = _run([str(bin_ / "formctl"), "run", "column3", "--no-plots", "--json"], work, env)
    notice = "compiling the simulation kernels once"
    assert ran.stderr.count(notice) == 1  # a fresh install compiles, and says so once
    again = _run([str(bin_ / "formctl"), "run", "column3", "--no-plots", "--json"], work, env)
    assert notice not in again.stderr  # loaded from the cache the first run wrote
    assert json.loads(again.stdout)["variants"] == json.loads(ran.stdout)["variants"]
    doc = json.loads(ran.stdout)
    assert doc["variants"]["adaptive"]["pass"] and not doc["variants"]["baseline"]["pass"]
    run_dir = work / doc["run_dir"]  # results/column3/<stamp>, under the current folder
    assert run_dir.resolve().is_relative_to(work.resolve())
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["provenance"]["git"] is None  # an installed package is no checkout

    version = _run([str(bin_ / "python"), "-m", "formctl", "--version"], work, env).stdout
    assert version.startswith("formctl ")
    _run([str(bin_ / "formctl"), "init", "lab"], work, env)
    assert (work / "lab" / "scenarios" / "polyline3.yaml").is_file()
