"""The compiled kernels agree with their numpy twins on seeded random inputs, edge cases included.

Each pair computes one equation twice: once compiled (`formctl.kernels`, used by the simulator
and the per-tick loop) and once in numpy (used by the robot backend, the emulator, the figures).
Where both evaluate the same operations in the same order they agree to the last bit; where the
order differs (saturation in m/s vs steps/s, m(t) by rotation vs by sine) the difference is
float64 round-off, bounded below by a stated multiple of ε = 2.2e-16. A real drift between twins
(a changed formula, a sign, an off-by-one sample) is many orders of magnitude larger.
"""

from __future__ import annotations

import numpy as np
import pytest

from formctl import kernels
from formctl.controller import Controller, ControllerParams
from formctl.differentiator import ORDER, differentiate
from formctl.disturbance import Disturbance
from formctl.kinematics import saturate, saturation_scale
from formctl.planning import References
from formctl.scenario import DisturbanceConfig, TrajectoryConfig
from formctl.trajectory import PathTable

EPS = np.finfo(float).eps
SEEDS = [0, 1, 2]


def _controller(
    b: int, n: int, rng: np.random.Generator, order: int, tau: float, **kw
) -> Controller:
    """A controller whose law reduces to u = sat(Θ): A = 0, no feedforward, limits out of reach."""
    p = ControllerParams(
        A=np.zeros((b, 3, 3)),
        mu=np.full(b, kw.get("mu", 1.0)),
        adaptive=np.full(b, kw.get("adaptive", False)),
        feedforward=np.zeros(b, bool),
        order=order,
        tau=np.full(b, tau),
        theta_limit=np.full((b, 2), 1e300),
        diverge_error=np.full(b, 1e150),
        wheel_radius=kw.get("wheel_radius", np.full((b, n), 0.0205)),
        axle=kw.get("axle", np.full((b, n), 0.053)),
        wheel_limit=kw.get("wheel_limit", np.full((b, n), 1000.0)),
        steps_per_rev=kw.get("steps_per_rev", np.full((b, n), 1000.0)),
    )
    return Controller(p, n)


def _refs_at(poses: np.ndarray) -> References:
    """References that put every robot on its reference (zero tracking error)."""
    ref = np.zeros((7, *poses.shape[:2]))
    ref[kernels.REF_X] = poses[..., 0]
    ref[kernels.REF_Y] = poses[..., 1]
    ref[kernels.REF_HEADING] = poses[..., 2]
    return References(ref)


# --------------------------------------------------------------------------------------------
# Saturation: kernels.saturation (m/s) ↔ kinematics.saturation_scale (steps/s)


def _robots(rng: np.random.Generator, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    return {
        "wheel_radius": rng.uniform(0.01, 0.04, shape),
        "axle": rng.uniform(0.03, 0.12, shape),
        "wheel_limit": rng.uniform(50.0, 1500.0, shape),
        "steps_per_rev": rng.choice([200.0, 1000.0, 4096.0], shape),
    }


def _commands(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(v, ω): from well inside the limits to far beyond them, signs mixed, zeros included."""
    v = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(-4, 1, n)
    om = rng.choice([-1.0, 1.0], n) * 10 ** rng.uniform(-3, 2, n)
    v[:5], om[:5] = 0.0, 0.0
    v[5:10] = 0.0  # turning on the spot
    om[10:15] = 0.0  # straight ahead
    return v, om


@pytest.mark.parametrize("seed", SEEDS)
def test_saturation_kernel_matches_saturation_scale(seed):
    rng = np.random.default_rng(seed)
    n = 4000
    r = _robots(rng, (n,))
    v, om = _commands(rng, n)
    # The exact limit, approached from both sides: the factor is 1 on either branch.
    d = 2 * np.pi * r["wheel_radius"] / r["steps_per_rev"]
    v[20:30] = r["wheel_limit"][20:30] * d[20:30] * (1 + np.linspace(-4, 4, 10) * EPS)
    om[20:30] = 0.0
    lim_ms = r["wheel_limit"] * d
    k_numpy = saturation_scale(v, om, **r)
    k_kernel = np.array(
        [kernels.saturation(v[i], om[i], r["axle"][i] / 2, lim_ms[i]) for i in range(n)]
    )
    assert (k_numpy < 1).sum() > n // 4 and (k_numpy == 1).sum() > n // 10  # both branches
    # Same quantity in two unit systems: a handful of roundings apart (≤ 8 ε relative).
    np.testing.assert_allclose(k_kernel, k_numpy, rtol=8 * EPS, atol=0)


@pytest.mark.parametrize("seed", SEEDS)
def test_control_tick_saturates_like_kinematics_saturate(seed):
    rng = np.random.default_rng(seed)
    b, n = 50, 8
    r = _robots(rng, (b, n))
    v, om = _commands(rng, b * n)
    v, om = v.reshape(b, n), om.reshape(b, n)
    c = _controller(b, n, rng, 1, 0.03, **r)
    c.theta[..., 0], c.theta[..., 1] = v, om  # A = 0 and no feedforward: u = sat(Θ)
    poses = np.stack(
        [rng.normal(size=(b, n)), rng.normal(size=(b, n)), rng.uniform(-4, 4, (b, n))], -1
    )
    out = c.step(poses, _refs_at(poses), 0.01, 0.0)
    v_s, om_s, saturated = saturate(v, om, **r)
    assert saturated.any() and not saturated.all()
    np.testing.assert_allclose(out.u[..., 0], v_s, rtol=8 * EPS, atol=0)
    np.testing.assert_allclose(out.u[..., 1], om_s, rtol=8 * EPS, atol=0)


# --------------------------------------------------------------------------------------------
# Path lookup: kernels.lookup ↔ PathTable.lookup


def test_path_lookup_kernel_matches_path_table():
    rng = np.random.default_rng(7)
    configs = [
        TrajectoryConfig(),
        TrajectoryConfig(kind="polyline", points=[(0, 0), (1, 0), (1, 1), (2.5, 0.5)]),
        TrajectoryConfig(kind="spline", points=[(0, 0), (1, 0.5), (2, -0.3), (3, 0)]),
    ]
    paths = PathTable.build(configs, before=0.8, after=0.5)
    table, delta, before, inv_ds, m = paths.kernel_args()[:5]
    for p, length in enumerate(paths.length):
        # Inside, on the straight extensions, at both ends and far beyond (clamped).
        s = np.concatenate(
            [
                rng.uniform(-before - 1.0, length + 1.5, 1500),
                [-before - 1e-9, -before, -before + 1e-9, 0.0, length, length + 0.5],
                [(m - 2) / inv_ds - before, (m - 2) / inv_ds - before + 1e-9, 1e6, -1e6],
            ]
        )
        rows = paths.rows(np.full(len(s), p))
        want = paths.lookup(s, rows)
        got = np.array([kernels.lookup(table, delta, before, inv_ds, m, rows[0], x) for x in s])
        # The same arithmetic in the same order: equal to the last bit; 1e-12 would still
        # catch a wrong sample (1 mm apart) by nine orders of magnitude.
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------------------------
# m(t): kernels.harmonics (phasors rotated tick by tick) ↔ Disturbance.__call__ (sines)


def _disturbances(rng: np.random.Generator, variants: int, robots: int) -> list[DisturbanceConfig]:
    def channel() -> dict:
        k = int(rng.integers(0, 4))
        return {
            "bias": float(rng.normal(0, 0.02)),
            "harmonics": [
                {
                    "amplitude": float(rng.normal(0, 0.05)),
                    "frequency": float(rng.choice([0.0, rng.uniform(0.01, 3.0)])),
                    "phase": float(rng.uniform(-np.pi, np.pi)),
                }
                for _ in range(k)
            ],
        }

    configs = []
    for _ in range(variants):
        per = 1 if rng.random() < 0.3 else robots
        configs.append(
            DisturbanceConfig(
                scale=float(rng.choice([0.0, 1.0, rng.uniform(0.1, 4.0)])),
                robots=[{"v": channel(), "omega": channel()} for _ in range(per)],
            )
        )
    return configs + configs[:2]  # repeated variants share a row (U < B)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("t0", [0.0, 37.25, 1800.0])
def test_harmonics_kernel_matches_disturbance_call(seed, t0):
    rng = np.random.default_rng(seed)
    d = Disturbance.build(_disturbances(rng, 6, 4), 4)
    assert len(d.bias) < len(d.index)
    dt, substeps, ticks = 0.01, 3, 256
    offsets = (np.arange(substeps) + 0.5) * dt / substeps
    mv, mw = d.block(t0, dt, offsets, ticks)  # (T, S, U, N)
    t = t0 + np.arange(ticks)[:, None] * dt + offsets[None, :]
    want = d(t)  # (T, S, B, N, 2)
    got = np.stack([mv[:, :, d.index], mw[:, :, d.index]], axis=-1)
    # Round-off budget per term of amplitude a: the phase ωt + φ is known to a few ε·|ωt + φ|
    # either way, and each tick's rotation of the phasor adds ≤ 2ε to its angle and length.
    amp = np.abs(d.amplitude)[d.index]  # (B, N, 2, K)
    phase = np.abs(d.omega[d.index]) * (t0 + ticks * dt) + np.abs(d.phase[d.index])
    budget = (amp * (4 * EPS * phase + 4 * EPS * ticks)).sum(-1) + 4 * EPS * np.abs(d.bias)[d.index]
    assert np.all(np.abs(got - want) <= budget + 1e-300)
    assert np.abs(want).max() > 0  # not all zero


# --------------------------------------------------------------------------------------------
# Filter stages: control_tick's stages of (12) ↔ filtered_body_rates (differentiator)


def _pose_series(rng: np.random.Generator, ticks: int, b: int, n: int, dt: float) -> np.ndarray:
    """Noisy unicycle-like motion whose headings start near ±π and cross it (wrapped to
    (−π, π], so the raw series jumps by 2π), with some robots standing still."""
    v = rng.uniform(-0.1, 0.3, (b, n))
    w = rng.uniform(-3.0, 3.0, (b, n))
    v[0], w[0] = 0.0, 0.0
    psi0 = np.pi - rng.uniform(0, 0.05, (b, n)) * rng.choice([1, -1], (b, n))
    k = np.arange(ticks)[:, None, None]
    psi = psi0 + w * dt * k + rng.normal(0, 0.003, (ticks, b, n))
    x = np.cumsum(v * dt * np.cos(psi), axis=0) + rng.normal(0, 5e-4, (ticks, b, n))
    y = np.cumsum(v * dt * np.sin(psi), axis=0) + rng.normal(0, 5e-4, (ticks, b, n))
    return np.stack([x, y, np.angle(np.exp(1j * psi))], axis=-1)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("kind", sorted(ORDER))
def test_control_tick_filter_stages_match_filtered_body_rates(seed, kind):
    rng = np.random.default_rng(seed)
    ticks, b, n, tau = 300, 4, 5, float(rng.uniform(0.01, 0.2))
    # dt = μ = 2⁻⁴ s makes the gain of (12) exactly 1, so Θ after a tick (reset to zero before
    # it, with expd = 0) is the filtered −(measured forward speed) itself, unscaled.
    dt = 0.0625
    poses = _pose_series(rng, ticks, b, n, dt)
    assert np.abs(np.diff(poses[..., 2], axis=0)).max() > np.pi  # headings wrap
    want = differentiate(poses, dt, kind, tau)  # (T, B, N, 2)
    c = _controller(b, n, rng, ORDER[kind], tau, mu=dt, adaptive=True)
    speed = np.zeros((ticks, b, n))
    rate = np.zeros((ticks, b, n))
    for k in range(ticks):
        c.theta[...] = 0.0
        c.expected[...] = 0.0
        out = c.step(poses[k], _refs_at(poses[k]), dt, k * dt)
        speed[k] = -out.theta[..., 0]
        rate[k] = out.psi_rate
    assert not c.diverged.any()
    scale = np.abs(want).max(axis=(0, 1, 2))
    # The same stage recursion on the same body rates: bit-equal in practice; the tolerance
    # (1e-12 of the signal's size) is round-off room that no real drift would fit in.
    np.testing.assert_allclose(speed, want[..., 0], rtol=0, atol=1e-12 * scale[0])
    np.testing.assert_allclose(rate, want[..., 1], rtol=0, atol=1e-12 * scale[1])


#: The simulation of the fresh process of `fresh` (and of this one, to compare).
OVERRIDES = ["time.duration=1.0", "time.settle=0.5"]

#: A fresh process loads from numba's cache what commands load at their start (`kernels.wrap`
#: called from Python, then a simulation and a table), noting after each step which of numba's
#: and scipy's modules it imported, then compiles new code (numba's refresh: its array maths, its
#: linear algebra through scipy's BLAS, its random generators); one JSON line of what it found.
FRESH = f"""
import json, sys
import numpy as np
WATCHED = ("numba.np.arraymath", "scipy.linalg", "numba.np.arrayobj", "numba.np.npyimpl",
           "numba.np.random.generator_core")
def loaded():
    return [m for m in WATCHED if m in sys.modules]
found = {{}}
from formctl import kernels
found["wrap"] = kernels.wrap(7.0) == 7.0 - 2 * np.pi
found["after wrap"] = loaded()
from formctl.loop.runner import simulate
from formctl.results.table import csv_bytes
from formctl.scenario import load_scenario
s = load_scenario("formctl/scenarios/column3.yaml", {OVERRIDES!r})
found["summary"] = simulate([s], keep=False).summary()
found["table"] = csv_bytes({{"x": np.array([0.5, np.nan])}}) == b'x\\n0.5\\n""\\n'
found["after simulation"] = loaded()
hooks = list(sys.meta_path)
from numba import njit
found["add"] = njit(lambda x: x + 1.5)(1.0) == 2.5
found["after compile"] = loaded()
found["same hooks"] = sys.meta_path == hooks
m = np.arange(9.0).reshape(3, 3)
found["dot"] = bool(np.array_equal(njit(lambda x: np.dot(x, x))(m), m @ m))
draw = njit(lambda rng, n: rng.standard_normal(n))
rng = np.random.default_rng
found["draw"] = draw(rng(0), 3).tolist() == rng(0).standard_normal(3).tolist()
print(json.dumps(found))
"""


@pytest.fixture(scope="module")
def fresh() -> dict:
    """What `FRESH` found in a process of its own."""
    import json
    import subprocess
    import sys

    if not kernels._CACHE:
        pytest.skip("no writable numba cache here: every kernel compiles")
    # `wrap` called here first compiles it and writes its cache if the cache is stale (another
    # numba version), so the child loads it.
    assert kernels.wrap(7.0) == 7.0 - 2 * np.pi
    done = subprocess.run(
        [sys.executable, "-c", FRESH], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_loading_the_kernels_leaves_scipy_linalg_out_and_linear_algebra_intact(fresh):
    """A cached kernel runs with neither numba's array maths nor scipy.linalg imported (40–70 ms
    and 0.2 s of every command's start); a compile then imports numba's array maths, formctl
    adds no import hook of its own, and a compiled np.dot (numba's linear algebra, through
    scipy's BLAS) gives numpy's numbers."""
    assert fresh["wrap"]
    assert "numba.np.arraymath" not in fresh["after wrap"], "a cached load imported the array maths"
    assert "scipy.linalg" not in fresh["after wrap"], "a cached load imported scipy.linalg"
    assert "numba.np.arraymath" not in fresh["after simulation"], fresh["after simulation"]
    assert fresh["add"]  # compiled there: the refresh imports them
    assert "numba.np.arraymath" in fresh["after compile"]
    assert fresh["same hooks"], "an import hook was installed"
    assert fresh["dot"]


@pytest.mark.skipif(not kernels._CACHE, reason="no writable numba cache: every kernel compiles")
def test_cached_kernels_load_without_refreshing_numba_and_give_the_same_numbers(fresh):
    """`light_cache_loads`: a fresh process runs a simulation and writes a table from the cache
    without numba's refresh (which imports its random generators, among much else), gets the
    numbers this process gets, and can still compile new code (which refreshes). The kernels a
    simulation loads allocate nothing and use no array expressions, so loading them imports
    none of numba's array and ufunc implementations."""
    import json

    from formctl.loop.runner import simulate
    from formctl.scenario import load_scenario

    for module in ("numba.np.arrayobj", "numba.np.npyimpl"):  # 40-60 ms of imports to load them
        assert module not in fresh["after simulation"], f"a kernel's cached code needed {module}"
    assert fresh["table"]
    assert "numba.np.random.generator_core" not in fresh["after simulation"], "numba refreshed"
    assert fresh["draw"]
    here = simulate([load_scenario("formctl/scenarios/column3.yaml", OVERRIDES)], keep=False)
    assert fresh["summary"] == json.loads(json.dumps(here.summary()))


def test_the_kernels_neither_correlate_nor_convolve():
    """Whether numba's np.correlate and np.convolve call BLAS depends on whether scipy.linalg
    was importable when numba compiled them; no kernel may rely on either."""
    from pathlib import Path

    from formctl.results import cells

    for module in (kernels, cells):
        source = Path(module.__file__).read_text()
        assert "correlate(" not in source and "convolve(" not in source, module.__name__
