"""The physics backend (MuJoCo): conformance with the kinematic simulator, each physical
disturbance against the number physics predicts for it, batches, determinism, and the one-line
install hint without MuJoCo.

Open-loop checks drive one robot with a fixed (v, ω) through the `Backend` interface; the
robots are e-puck2s (r = 20.5 mm, L = 53 mm, 0.13 kg, torque limit 0.01 N m per wheel). The
distance of a start from rest is v t − v²/(2a) (the wheel commander's ramp at a = 0.5 m/s²) to
within 2 %: the body's pitch while it accelerates (tan θ = a/g) rolls the wheels by up to
r θ ≈ 1 mm.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from formctl.backends.physics import PhysicsBackend, physics_backend
from formctl.errors import InputError
from formctl.experiments.run import variants_of
from formctl.loop.runner import build_batch, simulate
from formctl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
QUIET = ["formation.robots=1", "disturbance.scale=0", "sensing.noise_xy=0", "sensing.noise_psi=0"]
V = 0.05  # [m/s]
G = 9.81


def drive(sets: list[str], u: tuple[float, float] = (V, 0.0), seconds: float = 2.0):
    """One robot driven open loop with u for ``seconds``: (backend, start, end) true poses."""
    s = load_scenario(None, [*QUIET, "robots=[{initial: [0, 0, 0]}]", *sets])
    be = physics_backend(build_batch([s]))
    start = be.reset().true_poses[0, 0].copy()
    cmd = np.full((1, 1, 2), u, float)  # writable, as the loop's commands are
    for _ in range(int(round(seconds / s.time.dt))):
        obs = be.step(cmd)
    assert obs.true_poses is not None
    return be, start, obs.true_poses[0, 0]


# -- conformance ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["column3", "polyline3", "wedge5-spline"])
def test_conformance_with_the_kinematic_simulator(name):
    """No physical disturbance, floor friction 1 (the default): rigid-body e-pucks give the
    kinematic simulator's metrics within a factor 1.5 (a short run: 15 s, settle 6 s), the
    peak formation error within 2: measured on the true poses against places from the true
    leader, it shares none of the sensor noise both backends see, and the rigid body's own
    jitter (contacts, the wheels' acceleration limit) shows in the peak (adaptive: 1.56, 1.42,
    1.40× on column3, polyline3, wedge5-spline; RMS 1.14–1.19×, path deviation 0.99–1.02×);
    a backend that lost the adaptation would be 30× off (the baselines' 35–44 %)."""
    s = load_scenario(
        ROOT / "formctl" / "scenarios" / f"{name}.yaml", ["time.duration=15", "time.settle=6"]
    )
    assert not s.physics.disturbed() and s.physics.friction >= 1.0
    _, variants = variants_of(s)
    sim = simulate(variants, keep=False).summary()
    phy = simulate(variants, keep=False, backend="physics").summary()
    for a, b in zip(sim, phy, strict=True):
        assert not b["diverged"] and a["pass"] == b["pass"]
        for key, f in (
            ("formation_error_max_pct", 2.0),
            ("path_deviation_max_m", 1.5),
            ("formation_error_rms_pct", 1.5),
        ):
            assert 1 / f <= b[key] / a[key] <= f, (key, a[key], b[key])


# -- physical disturbances, open loop ----------------------------------------------------------


def test_wheel_targets_carry_the_model_1_disturbance():
    """m_v = 0.01 m/s subtracted at the wheel targets: the robot moves at v − m_v (less the
    ramp-up of drive.accel_v = 0.5 m/s²: 0.1 s at half speed)."""
    _, a, b = drive(["disturbance.scale=1", "disturbance.robots=[{v: {bias: 0.01}}]"])
    moved = b[0] - a[0]
    expected = (V - 0.01) * 2.0 - (V - 0.01) ** 2 / (2 * 0.5)
    assert moved == pytest.approx(expected, rel=0.02)


def test_wheel_radius_error_turns_the_robot():
    """Real radii r(1 ± 5 %) under nominal wheel targets: ω = v (e_r − e_l) / L = −0.0943 rad/s
    at v = 0.05 m/s, and v itself unchanged (mean error 0)."""
    _, a, b = drive(["physics.robots=[{wheel_radius_error: [0.05, -0.05]}]"], seconds=3.0)
    ramp = V / 0.5  # [s] to reach V at 0.5 m/s²
    omega = V * (-0.05 - 0.05) / 0.053
    assert (b[2] - a[2]) == pytest.approx(omega * (3.0 - ramp / 2), rel=0.02)


def test_a_stepper_climbs_a_slope_at_its_step_rate():
    """5° uphill: the weight's component m g sin 5° = 0.11 N needs τ = 1.1 mN m per wheel, far
    below the 10 mN m limit, so the wheels keep their speed but for the velocity actuator's
    speed error τ / kv · r = 0.47 mm/s (0.9 % of v)."""
    _, a, b = drive(["physics.slope=5", "physics.slope_direction=180"])
    flat = V * 2.0 - V**2 / (2 * 0.5)
    assert (b[0] - a[0]) == pytest.approx(flat * (1 - 0.0094), rel=0.02)
    assert (b[0] - a[0]) < drive([])[2][0]  # but less than on the flat


def test_the_torque_limit_stalls_a_loaded_robot_on_a_steep_slope():
    """20° uphill with a 0.3 kg payload: 0.43 kg × g × sin 20° = 1.44 N of pull needs more than
    the wheels' 2 × 0.01 N m / 0.0205 m = 0.98 N: the robot slides back down instead of
    climbing; without the payload (0.44 N) it climbs."""
    load = "physics.robots=[{payload_mass: 0.3}]"
    _, a, b = drive(["physics.slope=20", "physics.slope_direction=180", load])
    assert b[0] - a[0] < 0
    _, a, b = drive(["physics.slope=20", "physics.slope_direction=180"])
    assert b[0] - a[0] > 0.5 * V * 2.0


@pytest.mark.parametrize(("friction", "slides"), [(0.1, True), (1.0, False)])
def test_a_side_slope_slides_the_robot_when_friction_is_below_tan_alpha(friction, slides):
    """10° slope across the heading: tan 10° = 0.18, so with μ = 0.1 the robot slides sideways
    (motion outside the span of f(x)); with μ = 1 it holds its lane within 2 mm."""
    sets = ["physics.slope=10", "physics.slope_direction=-90", f"physics.friction={friction}"]
    _, a, b = drive(sets)
    assert bool(abs(b[1] - a[1]) > 0.05) is slides
    if not slides:
        assert abs(b[1] - a[1]) < 0.002


def test_wheels_spin_on_a_slippery_patch():
    """A patch with μ = 0.005 under the robot: traction μ m g cannot give the commanded
    0.5 m/s², the wheels spin and the robot accelerates at μ g = 0.049 m/s² only: 6.1 mm in
    0.5 s (22.5 mm off the patch, where it drives normally)."""
    patch = "physics.patches=[{center: [0, 0], size: [0.5, 0.5], friction: 0.005}]"
    _, a, b = drive([patch], seconds=0.5)
    assert (b[0] - a[0]) == pytest.approx(0.5 * 0.005 * G * 0.5**2, rel=0.2)
    _, a, b = drive(["physics.patches=[{center: [3, 3], size: [0.5, 0.5], friction: 0.005}]"])
    assert (b[0] - a[0]) == pytest.approx(V * 2.0 - V**2 / (2 * 0.5), rel=0.02)


def test_a_tethered_cargo_follows_on_a_taut_rope():
    """Cargo dragged 3 s: the box keeps the rope taut, so it moves as far as the robot, at the
    distance chassis radius + rope + half box (0.036 + 0.08 + 0.03 m)."""
    cargo = "physics.cargo={mass: 0.1, friction: 0.3, length: 0.08, robot: 0}"
    be, a, b = drive([cargo], seconds=3.0)
    box = be.cargo_pose()
    assert box is not None
    assert math.dist(b[:2], box[0, :2]) == pytest.approx(0.036 + 0.08 + 0.03, abs=0.004)
    assert b[0] - a[0] > 0.9 * V * 2.9


def test_payload_adds_its_mass_to_the_body():
    s = load_scenario(None, [*QUIET, "physics.robots=[{payload_mass: 0.05, mass: 0.13}]"])
    be = physics_backend(build_batch([s]))
    m = be.models[0]
    assert m.body_subtreemass[1] == pytest.approx(0.18)


# -- batches, determinism ----------------------------------------------------------------------


def test_variants_share_a_model_where_they_can_and_run_independently():
    sets = ["time.duration=3", "time.settle=1"]
    s = load_scenario(ROOT / "formctl" / "scenarios" / "column3.yaml", sets)
    mu = s.model_copy(update={"controller": s.controller.model_copy(update={"mu": 0.1})})
    slope = load_scenario(
        ROOT / "formctl" / "scenarios" / "column3.yaml", [*sets, "physics.slope=4"]
    )
    be = physics_backend(build_batch([s, mu, slope]))
    assert be.models[0] is be.models[1] and be.models[2] is not be.models[0]
    assert be.data[0] is not be.data[1]
    together = simulate([s, mu, slope], backend="physics").timeseries(["a", "b", "c"])
    alone = simulate([slope], backend="physics").timeseries(["c"])
    c = together[together.variant == "c"].reset_index(drop=True)
    assert np.array_equal(c[["x", "y", "psi"]].to_numpy(), alone[["x", "y", "psi"]].to_numpy())


def test_same_scenario_same_numbers():
    s = load_scenario(
        ROOT / "formctl" / "scenarios" / "column3.yaml", ["time.duration=2", "time.settle=1"]
    )
    one = simulate([s], backend="physics").timeseries(["a"])
    two = simulate([s], backend="physics").timeseries(["a"])
    assert one.equals(two)


# -- without MuJoCo ------------------------------------------------------------------------------


def test_without_mujoco_one_line_and_exit_2(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco → ImportError
    s = load_scenario(None, QUIET)
    with pytest.raises(InputError, match=r"pip install 'formctl\[physics\]'"):
        PhysicsBackend([s], np.zeros((1, 1, 3)), build_batch([s]).disturbance, np.zeros(1))
    (tmp_path / "mujoco.py").write_text("raise ImportError('not installed')\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}"}
    formctl = str(Path(sys.executable).parent / "formctl")
    out = str(tmp_path / "results")
    cmd = [formctl, "run", "--backend", "physics", "--out", out, "--set", "time.duration=1"]
    cmd += ["--set", "time.settle=0.5"]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: the physics backend needs MuJoCo: pip install 'formctl[physics]'"
    ]
    assert not (tmp_path / "results").exists()


def test_nothing_else_imports_mujoco():
    code = (
        "import sys, pkgutil, importlib, formctl\n"
        "for m in pkgutil.walk_packages(formctl.__path__, 'formctl.'):\n"
        "    if m.name != 'formctl.backends.physics': importlib.import_module(m.name)\n"
        "print('mujoco' in sys.modules)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.stdout.strip() == "False", done.stderr


@pytest.mark.parametrize(("preset", "expected"), [(None, "disable"), ("osmesa", "osmesa")])
def test_mujoco_is_imported_without_opengl_unless_asked(preset, expected):
    """The backend never renders: MuJoCo comes without its OpenGL context (no ``GLContext``),
    unless ``MUJOCO_GL`` names a backend, which is kept."""
    code = (
        "import os\nfrom formctl.backends.physics import require_mujoco\n"
        "mj = require_mujoco()\nprint(os.environ['MUJOCO_GL'], hasattr(mj, 'GLContext'))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"} | {"PYTHONPATH": str(ROOT)}
    if preset is not None:
        env["MUJOCO_GL"] = preset
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    gl, has_context = done.stdout.split()
    assert gl == expected
    assert has_context == ("False" if preset is None else "True")
