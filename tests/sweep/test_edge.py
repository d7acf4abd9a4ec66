"""formctl.sweep.edge: the stability edge of μ by batched bisection, against a grid and against
the discrete theory; resumable; its inputs checked."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from formctl.errors import InputError
from formctl.plant import mu_bound
from formctl.scenario import load_scenario
from formctl.stability import stability_bound
from formctl.sweep.edge import split_edge
from formctl.sweep.edge_run import run_edge_sweep
from formctl.sweep.resume import resume_spec
from formctl.sweep.run import LEDGER, run_sweep

from .conftest import ROOT


def edge_spec(spec_of, base, *tokens, **kw):
    rest, search = split_edge(list(tokens), kw.pop("edge", True), kw.pop("rtol", 0.01))
    return spec_of(base, *rest, edge=search, **kw)


def test_edge_agrees_with_a_grid_in_a_few_percent_of_its_runs(base, tmp_path, spec_of):
    """The short column3 (noise on): a 400-point grid over 10⁻⁴…1 (neighbours 2.3 % apart)
    against the search: 9 start values √10 apart, then ⌈log2(ln √10 / ln 1.01)⌉ = 7 halvings."""
    grid = run_sweep(
        spec_of(base, "mu=logspace(-4,0,400)", baseline=False), tmp_path / "g", plots=False
    )
    df = pd.read_csv(grid.folder / "points.csv").sort_values("controller.mu")
    low = grid.summary["stable_interval"]["low"]
    below = df[df["controller.mu"] < low]["controller.mu"].max()  # the grid's diverged side
    outcome = run_edge_sweep(edge_spec(spec_of, base, "mu"), tmp_path / "e", plots=True)
    assert outcome.status == "complete"
    (point,) = outcome.summary["edges"]
    (e,) = point["edges"]
    assert point["runs"] == 16 == outcome.summary["runs_done"] and 16 / 400 <= 0.05
    lo, hi = e["bracket"]["low"], e["bracket"]["high"]
    assert hi / lo - 1 <= 0.01 and e["value"] == hi and e["meets_above"]
    assert lo < low and hi > below  # the two brackets of the edge overlap
    assert abs(hi / low - 1) <= 0.023 + 0.01
    assert (outcome.folder / "edge.png").stat().st_size > 0
    # The prediction is the noise edge (`formctl.stability.noise_bound`), far above the
    # root-locus one, and the measured edge lies within 25 % of it.
    assert point["predicted"] == pytest.approx(mu_bound(base))
    assert point["predicted"] > 2 * stability_bound(0.01, "lowpass", 0.03)
    assert abs(e["value"] / point["predicted"] - 1) <= 0.25


def test_without_noise_the_edge_is_the_discrete_bound(base, tmp_path, spec_of):
    """Noise off, the simulated fast contour diverges where its discrete poles leave the unit
    circle (`stability_bound`): the edge is the bound within the bracket's 1 % (plus 1 % for
    the lag the model's exact arcs add to the Euler picture)."""
    quiet = base.model_copy(
        update={"sensing": base.sensing.model_copy(update={"noise_xy": 0.0, "noise_psi": 0.0})}
    )
    spec = edge_spec(spec_of, quiet, "mu=edge", "controller.differentiator.tau=0.01,0.03")
    out = run_edge_sweep(spec, tmp_path, plots=False)
    for point in out.summary["edges"]:
        bound = stability_bound(0.01, "lowpass", point["controller.differentiator.tau"])
        (e,) = point["edges"]
        assert e["bracket"]["low"] <= bound * 1.01 and e["bracket"]["high"] >= bound / 1.01
        assert point["predicted"] == pytest.approx(bound)
    assert out.summary["runs_done"] == 32  # both points' brackets advanced in the same rounds
    rounds = [json.loads(line)["round"] for line in (out.folder / LEDGER).read_text().splitlines()]
    assert sorted(set(rounds)) == list(range(8)) and len(rounds) == 8  # one batch per round


def test_with_delay_the_edge_is_the_bound_with_the_outer_loop(base, tmp_path, spec_of):
    """Noise off, 10 ticks of command delay (`formctl.stability` (22)): the change of F over
    the delay enters the error, and the heading loop (c = (A_ψψ + A_yy)·dt: its gain and the
    feed-forward's feedback of the measured heading) raises the edge by 8 % at A_ψψ = 0.15
    and by 58 % at A_ψψ = 3 over the contour alone (23); the search finds the
    edge of (22) within 10 % in these 6 s runs (within 2 % in 60 s ones:
    docs/explanation/stability.md), and
    at A_ψψ = 3 not that of (23)."""
    quiet = base.model_copy(
        update={"sensing": base.sensing.model_copy(update={"noise_xy": 0.0, "noise_psi": 0.0})}
    )
    spec = edge_spec(
        spec_of,
        quiet,
        "mu=edge",
        "plant.command_delay=0.1",
        "controller.A=[0.5, 0.5, 0.15],[0.5, 0.5, 3]",
    )
    out = run_edge_sweep(spec, tmp_path, plots=False)
    alone = stability_bound(0.01, "lowpass", 0.03, delay=10)
    for point in out.summary["edges"]:
        a_psi = point["controller.A"][2]
        bound = stability_bound(0.01, "lowpass", 0.03, delay=10, outer=(0.5, a_psi + 0.5))
        assert point["predicted"] == pytest.approx(bound)
        (e,) = point["edges"]
        assert e["value"] / bound == pytest.approx(1.0, abs=0.1)
    strong = out.summary["edges"][1]["edges"][0]["value"]
    assert strong / alone > 1.5  # far outside the 10 % of the contour alone


def test_a_noisy_stable_loop_keeps_the_edge_near_the_linear_one(base, tmp_path, spec_of):
    """|Θ| allowed to 2 m/s and 40 rad/s, heading noise 1, 3 and 6 mrad: Θ_ω − m_ω's RMS grows
    with the noise (up to 6 rad/s at the edge) but a noise-driven run is stable
    (`formctl.regime`), so the edge stays within 20 % of the noise-free root locus at every
    noise level (above it by what the pose noise's extremes take from the forward limit)."""
    bounded = base.model_copy(
        update={"controller": base.controller.model_copy(update={"theta_limit": (2.0, 40.0)})}
    )
    spec = edge_spec(spec_of, bounded, "mu=edge", "sensing.noise_psi=0.001,0.003,0.006")
    out = run_edge_sweep(spec, tmp_path, plots=False)
    linear = stability_bound(0.01, "lowpass", 0.03)
    for point in out.summary["edges"]:
        (e,) = point["edges"]
        assert linear <= e["value"] <= 1.2 * linear


def test_the_real_e_pucks_edge_is_the_bound_with_the_outer_loop(tmp_path, spec_of):
    """epuck3-real (20 Hz, one tick of link, 0.2 s of camera: 5 ticks; noise off): the search
    finds the edge `mu_bound` predicts within 10 %, twice the edge of the contour alone."""
    real = ROOT / "formctl" / "scenarios" / "epuck3-real.yaml"
    sets = ["plant.pose_delay=0.2", "sensing.noise_xy=0", "sensing.noise_psi=0"]
    s = load_scenario(real, sets)
    spec = edge_spec(spec_of, s, "mu=edge", source={"file": str(real), "set": sets})
    out = run_edge_sweep(spec, tmp_path, plots=False)
    ((e,),) = (p["edges"] for p in out.summary["edges"])
    assert out.summary["edges"][0]["predicted"] == pytest.approx(mu_bound(s))
    assert e["value"] / mu_bound(s) == pytest.approx(1.0, abs=0.1)
    alone = stability_bound(0.05, "lowpass", s.controller.differentiator.tau, delay=5, lag=0.005)
    assert e["value"] / alone > 1.9


class _StopAfter:
    def __init__(self, n: int):
        self.n = n

    def __call__(self, done: float, total: int) -> None:
        if done >= self.n and done == int(done):
            raise KeyboardInterrupt


def test_an_interrupted_search_resumes_to_identical_results(base, tmp_path, spec_of):
    tokens = ("mu", "scale=0.5,1")
    ref = run_edge_sweep(edge_spec(spec_of, base, *tokens), tmp_path / "ref", plots=False)
    cut = run_edge_sweep(
        edge_spec(spec_of, base, *tokens), tmp_path / "cut", progress=_StopAfter(20), plots=False
    )
    assert cut.status == "interrupted" and 18 <= cut.summary["runs_done"] < 32
    spec, folder, doc = resume_spec(cut.folder)
    assert spec.edge == ref_edge(spec_of, base, tokens) and spec.fingerprint == doc["fingerprint"]
    done = run_edge_sweep(spec, resume=(folder, doc), plots=False)
    assert done.status == "complete"
    assert (done.folder / "points.csv").read_bytes() == (ref.folder / "points.csv").read_bytes()
    assert done.summary["edges"] == ref.summary["edges"]
    lines = (done.folder / LEDGER).read_text().splitlines()
    assert len(lines) == len((ref.folder / LEDGER).read_text().splitlines())


def ref_edge(spec_of, base, tokens):
    return edge_spec(spec_of, base, *tokens).edge


@pytest.mark.parametrize(
    ("tokens", "edge", "rtol", "message"),
    [
        (["dt=0.01,0.02"], True, 0.01, "name the edge parameter"),
        (["mu"], True, 0.0, "--rtol 0.0"),
        (["mu=edge", "dt=edge"], False, 0.01, "one edge parameter"),
        (["controller.differentiator.tau=edge"], False, 0.01, "give its start values"),
        (["mu=0.01", "pass"], True, 0.01, "two or more distinct start values"),
    ],
)
def test_bad_edge_requests_are_input_errors(tokens, edge, rtol, message):
    with pytest.raises(InputError, match=message):
        split_edge(tokens, edge, rtol)


def test_the_pass_criterion_has_two_edges(base, tmp_path, spec_of):
    out = run_edge_sweep(edge_spec(spec_of, base, "mu", "pass"), tmp_path, plots=False)
    (point,) = out.summary["edges"]
    low, high = point["edges"]
    assert low["meets_above"] and not high["meets_above"]
    assert math.isclose(low["value"], 0.0077, rel_tol=0.5)  # docs/how-to/sweep.md: 0.0077 on 60 s
    assert low["value"] < 0.05 < high["value"]  # the paper's μ meets the criteria
