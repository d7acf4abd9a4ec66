"""The property tests of `test_inputs`, run in a child process under RLIMIT_AS.

Each property feeds generated input to a library entry point (the scenario loader, ``--set``,
sweep grids, ledger lines) and records how it ended: a value, a `FormctlError` (exit 2 with one
line through the CLI), or anything else (a traceback: a failure). Prints one JSON line of
figures: inputs tried per property, the failures, the peak resident memory.
"""

from __future__ import annotations

import copy
import json
import re
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formctl.errors import FormctlError
from formctl.results.store import ResultFolder
from formctl.scenario import Scenario, ScenarioSource, load_scenario
from formctl.sweep.run import LEDGER, read_ledger
from formctl.sweep.spec import build_spec

ROOT = Path(__file__).resolve().parents[2]
COLUMN3 = ROOT / "formctl" / "scenarios" / "column3.yaml"
COLUMN3_DATA = yaml.safe_load(COLUMN3.read_text())
BASE = load_scenario(COLUMN3, ["time.duration=2", "time.settle=1"])
EXAMPLES = int(sys.argv[1]) if len(sys.argv) > 1 else 200

tried: dict[str, int] = {}
failures: list[str] = []


def attempt(name: str, fn: Any, *args: Any) -> None:
    tried[name] = tried.get(name, 0) + 1
    try:
        fn(*args)
    except FormctlError as exc:
        if not exc.problems or any("\n" in p or not p.strip() for p in exc.problems):
            failures.append(f"{name}: {args!r:.300}: not one line per problem: {exc.problems}")
    except Exception:  # noqa: BLE001 - the point: anything else is a failure
        if len(failures) < 20:
            failures.append(f"{name}: {args!r:.300}\n{traceback.format_exc(limit=-3)}")


SETTINGS = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)

FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e-320, 5e-324, 1e308, -0.0, 1e9, 1e-9]),
)
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), FLOATS, st.text(max_size=8)
)
TREES = st.recursive(
    SCALARS,
    lambda kids: (
        st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4)
    ),
    max_leaves=20,
)
FIELDS = [
    "name", "seed", "time.duration", "time.dt", "time.settle", "time.substeps",
    "trajectory.kind", "trajectory.amplitude", "trajectory.length", "trajectory.points",
    "formation.kind", "formation.robots", "formation.spacing", "formation.offsets",
    "robots.0.initial", "robots.2.axle", "disturbance.robots", "disturbance.scale",
    "controller.A", "controller.mu", "controller.differentiator.tau", "sensing.rate",
    "criteria.path_deviation_m", "robots", "controller",
]  # fmt: skip
YAML_BITS = st.sampled_from(
    ["[", "]", "{", "}", ",", ":", " ", "\n", "- ", "&a ", "*a", "&b ", "*b", "'", '"', "#",
     "!!float ", "!!python/object ", "? ", "<<: ", ".nan", ".inf", "1e-320", "true", "~",
     "time", "dt", "mu", "\t", "\x00", "\ufeff", "---\n", "..."]
)  # fmt: skip
YAML_TEXT = st.one_of(
    st.text(max_size=200),
    st.lists(YAML_BITS, max_size=60).map("".join),
    TREES.map(lambda t: yaml.safe_dump(t, default_flow_style=None, allow_unicode=True)),
)


@SETTINGS
@given(YAML_TEXT)
def loader_text(text: str) -> None:
    attempt("scenario text", lambda: ScenarioSource.from_text(text, "x.yaml").validate(Scenario))


@SETTINGS
@given(st.sampled_from(FIELDS), TREES)
def loader_structure(field: str, value: Any) -> None:
    def run() -> None:
        data = copy.deepcopy(COLUMN3_DATA)
        section, _, key = field.partition(".")
        if key and isinstance(data.get(section), dict) and "." not in key:
            data[section][key] = value
        else:
            data[section] = value
        text = yaml.safe_dump(data)
        ScenarioSource.from_text(text, "x.yaml").validate(Scenario)

    attempt("scenario structure", run)


@SETTINGS
@given(
    st.one_of(st.sampled_from(FIELDS), st.text(max_size=30)),
    st.one_of(YAML_TEXT, TREES.map(json.dumps)),
)
def set_assignment(key: str, raw: str) -> None:
    attempt("--set", load_scenario, COLUMN3, [f"{key}={raw}"])


COUNTS = st.one_of(st.integers(1, 4), st.integers(10**6, 10**12), st.sampled_from(["0", "-1", "x"]))
NUMBER = st.one_of(FLOATS.map(repr), st.sampled_from(["1e-320", ".nan", "inf", "x", ""]))
VALUES = st.one_of(
    st.tuples(NUMBER, NUMBER, COUNTS).map(lambda t: f"{t[0]}:{t[1]}:{t[2]}"),
    st.tuples(NUMBER, NUMBER, COUNTS).map(lambda t: f"logspace({t[0]},{t[1]},{t[2]})"),
    st.lists(st.one_of(NUMBER, YAML_TEXT.map(lambda s: s[:20])), min_size=0, max_size=4).map(
        ",".join
    ),
)
PARAMS = st.one_of(
    st.sampled_from(["mu", "dt", "spacing", "speed", "noise", "scale", "seed", *FIELDS]),
    st.text(max_size=20),
)


@SETTINGS
@given(st.lists(st.tuples(PARAMS, st.one_of(st.none(), VALUES)), min_size=1, max_size=2))
def sweep_grid(axes: list[tuple[str, str | None]]) -> None:
    tokens = [p if v is None else f"{p}={v}" for p, v in axes]
    attempt("sweep grid", build_spec, BASE, tokens)


LINES = st.one_of(
    TREES.map(json.dumps),
    st.fixed_dictionaries(
        {"batch": SCALARS, "units": TREES, "rows": TREES},
        optional={"points": TREES, "seeds": TREES},
    ).map(json.dumps),
    st.binary(max_size=40).map(lambda b: b.decode("latin-1")),
)


#: Ledger lines: half the budget, which reaches the lines and branches of the ledger reader that
#: the whole one reaches (coverage.py, measured); Hypothesis's drawing of their JSON trees is
#: most of what a line costs.
LEDGER_EXAMPLES = max(1, EXAMPLES // 2)


@settings(SETTINGS, max_examples=LEDGER_EXAMPLES)
@given(st.lists(LINES, max_size=4))
def ledger_lines(lines: list[str]) -> None:
    with tempfile.TemporaryDirectory() as d:
        folder = ResultFolder(Path(d))
        (Path(d) / LEDGER).write_text("".join(line.replace("\n", " ") + "\n" for line in lines))

        def run() -> None:
            for entry in read_ledger(folder).values():
                assert isinstance(entry["rows"], list) and isinstance(entry["units"], list)

        attempt("ledger lines", run)


if __name__ == "__main__":
    for prop in (loader_text, loader_structure, set_assignment, sweep_grid, ledger_lines):
        prop()
    # VmHWM starts afresh at exec; getrusage's ru_maxrss keeps the forking parent's peak.
    status = Path("/proc/self/status").read_text()
    rss = int(re.search(r"VmHWM:\s*(\d+)", status).group(1)) * 1024  # type: ignore[union-attr]
    print(json.dumps({"tried": tried, "failures": failures, "max_rss_bytes": rss}))
