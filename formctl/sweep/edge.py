"""Edge finding: where a criterion switches along one parameter, by batched bisection.

``formctl sweep mu --edge`` asks where the fast contour stops diverging as μ grows, without a
grid: per combination of the other swept parameters (a *point*; one when there are none), the
edge parameter is first evaluated at the few **start values** (for μ ``logspace(-4,0,9)``,
ratio √10 between neighbours), every pair of neighbours whose verdicts differ is a
**bracket**, and every bracket is bisected — geometrically when the values are positive,
arithmetically otherwise — until its ends are within ``rtol`` of each other
(``hi/lo − 1 ≤ rtol``). Each **round** evaluates the midpoints of every open bracket of every
point together: one batched simulation per shape group (`formctl.sweep.plan.pack`), not one per
bracket. For μ from 10⁻⁴ to 1 at rtol 1 %: 9 start runs and 7 halvings, 16 runs per edge,
against the 10⁴ points of a grid that places it as finely.

Verdict of a value (over every seed): ``stable`` (the default) — no seed diverged or settled into
a limit cycle (`formctl.regime`: past the root-locus edge a loop with delay often cycles at the
wheel-speed limit instead of tripping the detector; a noise-driven run is stable); ``diverge``
— no seed diverged (the detector alone); ``pass`` — every seed met both criteria (which has two
edges for μ: too fast diverges or fails, too slow lags). The edge is reported at the bracket's
end that meets the criterion, with the bracket; a point whose start values all agree has no
edge (``edges: []``, ``everywhere`` says which verdict).

Only the base scenario's law runs (the adaptive variant, or with ``controller.law: integral`` the
integral one; the baseline has neither). Resumable like any sweep: the rounds are a pure
function of the spec and of the results so far, batches are numbered in the order they are
planned, and the ledger holds each finished batch; ``--resume`` replays the rounds, takes the
batches in the ledger and runs the others (`run_edge_sweep`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

from formctl.errors import InputError
from formctl.regime import unstable
from formctl.sweep.exec import Task, execute
from formctl.sweep.grid import parse_values, resolve_param

#: Verdicts an edge can be found on.
CRITERIA = ("stable", "diverge", "pass")
#: Start values of an edge parameter named without values (``mu --edge``, ``mu=edge``).
DEFAULT_START = {"controller.mu": "logspace(-4,0,9)"}
RTOL_RANGE = (1e-6, 0.5)

Key = tuple[int, int, float]  # point, seed, value of the edge parameter


@dataclass(frozen=True)
class EdgeSearch:
    """The edge parameter, its start values (sorted), the verdict and the relative tolerance."""

    param: str
    start: tuple[float, ...]
    criterion: str = "stable"
    rtol: float = 0.01

    @property
    def geometric(self) -> bool:
        return self.start[0] > 0

    def document(self) -> dict[str, Any]:
        return {
            "param": self.param,
            "start": list(self.start),
            "criterion": self.criterion,
            "rtol": self.rtol,
        }

    @classmethod
    def from_document(cls, doc: Any) -> EdgeSearch:
        """From sweep.yaml's ``edge`` (checked: a resume must not trust a damaged file)."""
        if not isinstance(doc, dict) or not {"param", "start", "criterion", "rtol"} <= set(doc):
            raise InputError("edge: expected param, start, criterion and rtol")
        start = doc["start"]
        if not isinstance(start, list) or not all(_number(v) for v in start):
            raise InputError("edge.start: expected a list of numbers")
        return make_search(
            str(doc["param"]), [float(v) for v in start], doc["criterion"], doc["rtol"]
        )

    def closed(self, lo: float, hi: float) -> bool:
        if self.geometric:
            return hi / lo - 1.0 <= self.rtol
        return hi - lo <= self.rtol * max(abs(lo), abs(hi))

    def middle(self, lo: float, hi: float) -> float:
        mid = math.sqrt(lo * hi) if self.geometric else 0.5 * (lo + hi)
        return float(f"{mid:.12g}")  # 12 significant digits, as the grid's values

    def rounds_per_edge(self) -> int:
        """Halvings that close one start bracket (the widest)."""
        if len(self.start) < 2:
            return 0
        widths = [
            (math.log(b / a) if self.geometric else b - a)
            for a, b in zip(self.start, self.start[1:], strict=False)
        ]
        tol = math.log1p(self.rtol) if self.geometric else self.rtol * max(map(abs, self.start))
        return max(math.ceil(math.log2(max(w / tol, 1.0))) for w in widths)


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def make_search(param: str, values: Sequence[Any], criterion: Any, rtol: Any) -> EdgeSearch:
    """An `EdgeSearch`, its inputs checked (`InputError`, exit 2)."""
    if criterion not in CRITERIA:
        raise InputError(f"--edge {criterion}: one of {', '.join(CRITERIA)}")
    if not _number(rtol) or not RTOL_RANGE[0] <= rtol <= RTOL_RANGE[1]:
        raise InputError(
            f"--rtol {rtol}: expected a number from {RTOL_RANGE[0]:g} to {RTOL_RANGE[1]:g}"
        )
    if not all(_number(v) for v in values):
        raise InputError(f"sweep {param}=edge: the start values must be numbers")
    start = tuple(sorted(float(v) for v in values))
    if len(start) < 2 or len(set(start)) < len(start):
        raise InputError(f"sweep {param}=edge: need two or more distinct start values")
    return EdgeSearch(param, start, str(criterion), float(rtol))


def split_edge(
    tokens: Sequence[str], edge: bool, rtol: float = 0.01
) -> tuple[list[str], EdgeSearch | None]:
    """The grid tokens without the edge parameter, and the `EdgeSearch` they ask for.

    The edge parameter is the one given as ``param=edge`` (``mu=edge``), else, with ``edge``
    (``--edge``), ``controller.mu``; its values, when given (``mu=logspace(-4,0,9) --edge``),
    are the start values, else `DEFAULT_START`. With ``--edge`` a token ``pass`` or
    ``diverge`` or ``stable`` names the verdict (``--edge pass``)."""
    criterion = "stable"
    rest: list[str] = []
    for t in tokens:
        if edge and t.strip() in CRITERIA:
            criterion = t.strip()
        else:
            rest.append(t)
    marked = [t for t in rest if t.partition("=")[2].strip() == "edge"]
    if len(marked) > 1:
        raise InputError("sweep: one edge parameter at a time (one 'name=edge')")
    if not marked and not edge:
        return rest, None
    if marked:
        token = marked[0]
        param, text = resolve_param(token.partition("=")[0]), None
    else:
        found = [t for t in rest if resolve_param(t.partition("=")[0]) == "controller.mu"]
        if not found:
            raise InputError("--edge: name the edge parameter, e.g. 'mu --edge' or 'mu=edge'")
        token = found[0]
        param = "controller.mu"
        text = token.partition("=")[2] or None
    if text is None:
        if param not in DEFAULT_START:
            raise InputError(
                f"sweep {param}=edge: give its start values, e.g. '{param}=0.1:1:9 --edge'"
            )
        text = DEFAULT_START[param]
    values = parse_values(text, f"sweep {param}")
    rest.remove(token)
    return rest, make_search(param, values, criterion, rtol)


# --------------------------------------------------------------------------------------------
# The search


@dataclass
class PointEdges:
    """One point's search: verdicts by value, and its brackets (open or closed)."""

    verdicts: dict[float, bool]
    brackets: list[tuple[float, float]]


def verdict(rows: Sequence[dict[str, Any]], criterion: str) -> bool:
    """Whether a value meets ``criterion`` over its rows (one per seed)."""
    if criterion == "stable":
        return not any(unstable(r) for r in rows)
    if criterion == "diverge":
        return not any(bool(r["diverged"]) for r in rows)
    return all(bool(r["pass"]) for r in rows)


RoundRunner = Callable[[int, list[tuple[int, float]]], dict[tuple[int, float], bool]]


def search(edge: EdgeSearch, points: int, evaluate: RoundRunner) -> list[PointEdges]:
    """The rounds: ``evaluate(round, [(point, value), …])`` → verdicts; brackets bisected
    together until every one is closed. Returns each point's verdicts and brackets."""
    state = [PointEdges({}, []) for _ in range(points)]
    got = evaluate(0, [(p, v) for p in range(points) for v in edge.start])
    for p, st in enumerate(state):
        st.verdicts = {v: got[(p, v)] for v in edge.start}
        vals = list(edge.start)
        st.brackets = [
            (a, b) for a, b in zip(vals, vals[1:], strict=False) if got[(p, a)] != got[(p, b)]
        ]
    r = 1
    while True:
        asks = [
            (p, edge.middle(lo, hi))
            for p, st in enumerate(state)
            for lo, hi in st.brackets
            if not edge.closed(lo, hi)
        ]
        asks = [(p, m) for p, m in asks if m not in state[p].verdicts]
        if not asks:
            return state
        got = evaluate(r, asks)
        for p, st in enumerate(state):
            new = []
            for lo, hi in st.brackets:
                m = edge.middle(lo, hi)
                if edge.closed(lo, hi) or (p, m) not in got:
                    new.append((lo, hi))
                    continue
                st.verdicts[m] = got[(p, m)]
                new.append((lo, m) if got[(p, m)] != st.verdicts[lo] else (m, hi))
            st.brackets = new
        r += 1


def edges_of(edge: EdgeSearch, st: PointEdges) -> dict[str, Any]:
    """A point's result for summary.json: its edges (the end meeting the criterion, and the
    bracket), how many values it evaluated, and for a point without edges its common verdict."""
    found = []
    for lo, hi in st.brackets:
        good_high = st.verdicts[hi]
        found.append(
            {
                "value": hi if good_high else lo,
                "bracket": {"low": lo, "high": hi},
                "meets_above": bool(good_high),
                "closed": edge.closed(lo, hi),
            }
        )
    out: dict[str, Any] = {"edges": found, "values": len(st.verdicts)}
    if not found and st.verdicts:
        out["everywhere"] = "meets" if next(iter(st.verdicts.values())) else "fails"
    return out


def run_rounds(
    edge: EdgeSearch,
    points: list[dict[str, Any]],
    seeds: Sequence[int],
    pack: Callable[[list[tuple[int, int, dict[str, Any], list[str]]], int], list[Task]],
    done: dict[int, dict[str, Any]],
    on_done: Callable[[Task, list[dict[str, Any]]], None],
    executor: Executor | None,
    progress: Callable[[float], None] | None,
    stop: Callable[[], object] | None = None,
    variant: str = "adaptive",
) -> list[PointEdges]:
    """`search` with rounds run as batches: ``pack(units, first_index)`` plans a round,
    batches in ``done`` (the ledger) are taken from it, the others run (`execute`, which reads
    ``stop``); each run is the base's law's ``variant`` (`formctl.experiments.run.variant_name`)."""
    rows: dict[Key, dict[str, Any]] = {}
    for entry in done.values():
        for r in entry["rows"]:
            rows[(int(r["point"]), int(r["seed"]), float(r[edge.param]))] = r
    next_index = 0

    def evaluate(_round: int, asks: list[tuple[int, float]]) -> dict[tuple[int, float], bool]:
        nonlocal next_index
        units = [(p, s, {**points[p], edge.param: v}, [variant]) for p, v in asks for s in seeds]
        tasks = pack(units, next_index)
        next_index += len(tasks)
        for t in tasks:
            entry = done.get(t.index)
            if entry is not None and [list(u[:2]) for u in t.units] != entry["units"]:
                raise InputError("the ledger does not match the edge search's rounds")
        todo = [t for t in tasks if t.index not in done]

        def finished(task: Task, batch_rows: list[dict[str, Any]]) -> None:
            for r in batch_rows:
                rows[(int(r["point"]), int(r["seed"]), float(r[edge.param]))] = r
            on_done(task, batch_rows)

        execute(todo, finished, executor, progress, stop)
        return {(p, v): verdict([rows[(p, s, v)] for s in seeds], edge.criterion) for p, v in asks}

    return search(edge, len(points), evaluate)
