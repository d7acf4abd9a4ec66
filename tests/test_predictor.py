"""The latency compensation's assumed delays (``controller.predict_delay``) against the plant's."""

import pandas as pd
import pytest

from formctl.errors import InputError
from formctl.loop.runner import simulate
from formctl.regime import UNSTABLE, classify
from formctl.scenario import load_scenario

# column3 with six ticks of camera delay and μ far below the delayed bound (tests/test_plant.py:
# without compensation the fast contour oscillates, with it it does not).
BASE = [
    "time.duration=20",
    "time.settle=10",
    "plant.pose_delay=0.06",
    "controller.mu=0.02",
    "controller.predict=true",
]


def _run(*sets):
    s = load_scenario("formctl/scenarios/column3.yaml", [*BASE, *sets])
    r = simulate([s], keep=True)
    return r.summary()[0], r.timeseries(["adaptive"])


def _unstable(sets: tuple[str, ...], summary) -> bool:
    """Diverged or in a limit cycle (`formctl.regime.classify`)."""
    return (
        classify(load_scenario("formctl/scenarios/column3.yaml", [*BASE, *sets]), summary)
        in UNSTABLE
    )


def test_the_default_assumes_the_plants_delays():
    _, default = _run()
    _, told = _run("controller.predict_delay=[0.0, 0.06]")
    pd.testing.assert_frame_equal(default, told, check_exact=True)


def test_a_predictor_that_assumes_no_delay_loses_the_range_it_recovers():
    told = ("controller.predict_delay=[0.0, 0.0]",)
    right, _ = _run()
    wrong, _ = _run(*told)
    assert not _unstable((), right)
    assert _unstable(told, wrong)


def test_an_assumed_delay_past_the_plants_bound_is_refused():
    with pytest.raises(InputError, match="predict_delay"):
        load_scenario("formctl/scenarios/column3.yaml", ["controller.predict_delay=[0.0, 11]"])
