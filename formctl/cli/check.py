"""`formctl validate` and `formctl schema`: scenario files checked without running anything.

Both load only the scenario model (pydantic and yaml): no numpy, no numba.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from formctl.cli.common import SCENARIO_HELP, SetOption, app, err, handles_errors, scenario_file
from formctl.cli.complete import scenarios
from formctl.cli.verbosity import error
from formctl.errors import FormctlError
from formctl.scenario import Scenario, json_schema, load_scenario

VALIDATE_HELP = """Check scenario files without running them: every file given is checked and
reported, one line each (every problem of a bad file on its own line); exit 2 if any is bad.
"""


def _facts(s: Scenario) -> dict[str, Any]:
    """What `validate` tells about a good scenario (disturbance bounds of eq. (2) [m/s, rad/s])."""
    bounds = s.disturbance.bounds(s.formation.robots)
    return {
        "name": s.name,
        "robots": s.formation.robots,
        "formation": s.formation.kind,
        "trajectory": s.trajectory.kind,
        "duration_s": s.time.duration,
        "dt_s": s.time.dt,
        "mu": s.controller.mu,
        "m_v_max": max(b["m_v_max"] for b in bounds),
        "m_omega_max": max(b["m_omega_max"] for b in bounds),
    }


def _line(f: dict[str, Any]) -> str:
    return (
        f"{f['name']}: {f['robots']} robots, {f['formation']}, {f['trajectory']}, "
        f"{f['duration_s']:g} s at dt={f['dt_s']:g} s, mu={f['mu']:g}; "
        f"|m_v| ≤ {f['m_v_max']:.3g} m/s, |m_ω| ≤ {f['m_omega_max']:.3g} rad/s"
    )


@app.command(help=VALIDATE_HELP)
@handles_errors
def validate(
    scenario: Annotated[
        list[Path] | None,
        typer.Argument(
            metavar="SCENARIO", help=SCENARIO_HELP, show_default=False, autocompletion=scenarios
        ),
    ] = None,
    set_: SetOption = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="print one JSON object per file, in a list")
    ] = False,
) -> None:
    reports: list[dict[str, Any]] = []
    given: list[Path | None] = list(scenario or []) or [None]  # none: what `run` would run
    for arg in given:
        name = str(arg if arg is not None else scenario_file(None))
        try:
            path = scenario_file(arg)
            facts = _facts(load_scenario(path, set_ or []))
            reports.append({"file": name, "ok": True, "scenario": facts, "errors": []})
        except FormctlError as exc:
            reports.append({"file": name, "ok": False, "errors": list(exc.problems)})
    if as_json:
        sys.stdout.write(json.dumps(reports, indent=2, allow_nan=False) + "\n")
    else:
        for r in reports:
            if r["ok"]:
                err.print(f"{r['file']}: ok — {_line(r['scenario'])}", markup=False)
            for line in r["errors"]:
                error(f"error: {line}")
        bad = sum(not r["ok"] for r in reports)
        if len(reports) > 1:
            err.print(f"{len(reports) - bad} of {len(reports)} files ok", markup=False)
    if any(not r["ok"] for r in reports):
        raise typer.Exit(2)


SCHEMA_HELP = """Print the JSON Schema of the scenario format, for editors that complete and
check YAML against it.
"""


@app.command(help=SCHEMA_HELP)
def schema() -> None:
    sys.stdout.write(json.dumps(json_schema(), indent=2, allow_nan=False) + "\n")
