"""Compiled per-robot equations, one section per node of the paper's loop: path lookup,
planning, disturbance m(t), differentiator, controller (6)+(12), kinematics (1) and
saturation, metrics, and the fused simulator block.

**Why one file.** Every function here is compiled by numba with ``cache=True`` (where a cache
can be written: `_cache_writable`). Numba's cache decides whether a cached machine-code entry
is stale from the *source file of the function itself* (its modification time and size), not
from the files of the jitted functions it calls and inlines. If `control_tick` lived in one
file and `saturation` in another, an edit to `saturation` would leave `control_tick`'s cached
code — with the old `saturation` compiled into it — looking fresh: stale machine code,
silently. Kept in one file, any edit invalidates every
kernel at once and the next run recompiles them all (``formctl compile`` does it ahead of time).
So this file is exempt from the ~400-line rule, and new compiled code goes into its node's
section here, not into a module of its own.

**Why compiled.** A tick of the closed loop is some forty arithmetic and trigonometric steps
per robot. Written as vectorised numpy over (B, N) arrays, each step is a separate pass with its
own temporary and a fixed call overhead of about half a microsecond, so a 3-robot run is bound
by overhead (≈ 50k robot-steps/s) and a 1000-variant sweep by memory traffic (≈ 6 % of a bare
unicycle loop). Compiled, each robot's tick is one pass over registers. The same functions
serve every caller — the fused simulator loop (`sim_block`, `formctl.loop.fused`) and the
per-tick loop (`plan_tick`, `control_tick` called from `formctl.planning` and
`formctl.controller`) — so there is one implementation of each equation. The modules of the
nodes explain the choices; this one only computes.

**Numpy twins.** Where a numpy function computes the same equation for callers outside the
compiled loops, tests/test_kernels.py holds the two equal on seeded random inputs (edge cases
included): `saturation` ↔ `formctl.kinematics.saturation_scale` (the robot backend),
`lookup` ↔ `formctl.trajectory.PathTable.lookup`, `harmonics` ↔
`formctl.disturbance.Disturbance.__call__` (the robot emulator), and the filter stages of
`control_tick` ↔ `filtered_body_rates` (`formctl.differentiator.differentiate`). The other
numpy entry points call their kernel (`kinematics.arc_step` → `arc_steps`).

Conventions: B variants × N robots; poses (B, N, 3) [m, m, rad]; commands (B, N, 2) [m/s, rad/s];
path tables (R, 6) rows [x, y, heading, kappa, cos heading, sin heading] on a uniform
arc-length grid (`formctl.trajectory.PathTable`); recorder blocks (C, T, B, N) indexed by the
channel constants ``C_*`` below, references (7, B, N) by ``REF_*``.
"""

from __future__ import annotations

import math
import os
from collections import namedtuple
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit


def light_cache_loads(namespace: dict[str, Any]) -> None:
    """Load the cached machine code of the compiled functions in ``namespace`` (a module's
    globals) without refreshing numba's compiler first.

    Before it loads a function from its cache, numba refreshes its target context: it imports
    and registers the implementations of everything it can compile (random generators,
    polynomials, typed containers, jitclasses, …), which takes longer than loading all of
    formctl's kernels (0.11 of 0.27 s on this machine). Loading machine code needs none of it,
    only numba's runtime, which is started here instead. A function that must be compiled
    (no cache, or a new type signature) still goes through numba's compiler, which refreshes
    itself first. Functions whose cache lacks the internals this relies on load as before.
    tests/test_kernels.py checks that a kernel loads this way and gives the same numbers.

    A trick with numba's internals, kept because it pays: a warm ``formctl run column3`` spends
    0.09 s of CPU in its first simulate with it and 0.41 s without (numba's refresh also imports
    ``numba.np.arraymath`` and ``scipy.linalg``). It relies on the private
    ``_CacheImpl``-level methods named in ``needed`` and on ``rtsys.initialize``; a numba release
    that renames or reshapes them makes this a no-op (numba's own loading, refresh included),
    never a wrong result, and the kernel tests then fail on the load path they check."""
    from numba.core.dispatcher import Dispatcher
    from numba.core.runtime import rtsys

    needed = ("_load_overload", "_guard_against_spurious_io_errors", "load_overload")
    if not hasattr(rtsys, "initialize"):
        return

    def light(cache: Any) -> Any:
        full = cache.load_overload

        def load_overload(sig: Any, target_context: Any) -> Any:
            try:
                rtsys.initialize(target_context)
                with cache._guard_against_spurious_io_errors():
                    return cache._load_overload(sig, target_context)
            except Exception:  # numba's own path, refresh included, decides
                return full(sig, target_context)

        return load_overload

    for value in list(namespace.values()):
        cache = getattr(value, "_cache", None) if isinstance(value, Dispatcher) else None
        if cache is not None and all(hasattr(cache, a) for a in needed):
            cache.load_overload = light(cache)


_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI

# No fast-math licence: with it the compiler may fuse operations differently where a function is
# inlined into the fused loop than where it is called on its own, and the per-tick loop
# (`formctl.loop.runner`) and the fused one (`formctl.loop.fused`) would no longer give
# bit-identical results. Divergence detection also relies on NaN and inf behaving as IEEE says.
_FAST = False

#: numba's private option that compiles a function without reference counting (`sweep_block`
#: says why); passed as a mapping because numba's type stubs do not list it.
_NO_REFCOUNTS: dict[str, Any] = {"_nrt": False}


def _cache_writable() -> bool:
    """Whether numba can keep its cache: beside this file (``__pycache__``), in NUMBA_CACHE_DIR
    or in the user's cache folder. A read-only install run by a user with no writable home
    (a lab's shared machine, a service account) compiles without caching instead of failing at
    import with numba's "no locator available"."""
    from numba.misc.appdirs import user_cache_dir

    places = [Path(__file__).parent / "__pycache__", Path(user_cache_dir("numba"))]
    if os.environ.get("NUMBA_CACHE_DIR"):
        places.insert(0, Path(os.environ["NUMBA_CACHE_DIR"]))
    for place in places:
        existing = next((d for d in (place, *place.parents) if os.path.exists(d)), None)
        if existing is not None and os.access(existing, os.W_OK | os.X_OK):
            return True
    return False


_CACHE = _cache_writable()

# References: rows of the (7, B, N) array written by plan_tick.
REF_X, REF_Y, REF_VX, REF_VY, REF_HEADING, REF_RATE, REF_S = range(7)

# Recorder channels, rows of a (C, T, B, N) block (`formctl.loop.recorder.CHANNELS` names them).
(
    C_X,
    C_Y,
    C_PSI,
    C_XREF,
    C_YREF,
    C_PSIREF,
    C_V,
    C_OMEGA,
    C_THV,
    C_THW,
    C_MV,
    C_MW,
    C_FPSI,
    C_PSIRATE,
    C_SREF,
    C_FORM,
    C_PATH,
) = range(17)
CHANNELS = 17

#: A stacked path table (`formctl.trajectory.PathTable`): rows (R, 6), their differences,
#: padding ahead of s = 0 [m], 1/ds [1/m], samples per path; knots (K,) rows where a sharp
#: polyline's lane bends, path p's in knots[knot_ptr[p]:knot_ptr[p + 1]] (none: a smooth path).
PathArrays = namedtuple("PathArrays", "table delta before inv_ds m knots knot_ptr")
#: The planner's batched inputs (`formctl.planning.Planner`), s_leader updated in place.
PlanArrays = namedtuple("PlanArrays", "rows speed length forward left s_leader")
#: The controller's parameters (`control_tick` documents each).
Gains = namedtuple(
    "Gains", "A gain ff order alpha theta_lim err2 half_axle lim_ms predict lead ahead law ki"
)
#: Codes of ``controller.law`` in `Gains.law`: the baseline, the paper's Θ (12), integral action.
LAW_NONE, LAW_ADAPTIVE, LAW_INTEGRAL = range(3)
#: The controller's state and per-tick outputs, updated in place.
ControlState = namedtuple(
    "ControlState",
    "theta prev prev_ok stages expd psi_rate diverged diverged_at u fpsi psiref fresh hist tick "
    "held",
)
#: The plant beyond model (1) (`formctl.plant`): parameters, state and this block's signals.
PlantArrays = namedtuple(
    "PlantArrays",
    "active cmd_delay pose_delay decay beta quantum wheel_noise mps half_axle "
    "ring frames wheel ev ew el er eidx slip sidx wnoise",
)
#: Metric accumulators filled inside the fused loop when no time series is kept
#: (`formctl.loop.recorder.Recorder.accumulators`; `tick_metrics` documents the arrays).
MetricArrays = namedtuple(
    "MetricArrays",
    "settle spacing crit places place peak sumsq count last_violation mv mw live form path",
)


# ==============================================================================================
# Angles
#
# wrap and half_turn serve the differentiator, the controller and the kinematics.
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def wrap(a: float) -> float:
    """Angle wrapped to [−π, π] [rad] (times 1/2π rather than divided by 2π: a division is on the
    tick's critical path twice a robot)."""
    return a - _TWO_PI * np.rint(a * _INV_TWO_PI)


@njit(cache=_CACHE, fastmath=_FAST)
def half_turn(z):
    """(cos z, sin z) for the small angles of one tick; series exact to 1e-12 for |z| ≤ 0.05."""
    if abs(z) > 0.05:
        return math.cos(z), math.sin(z)
    z2 = z * z
    return 1.0 - z2 * (0.5 - z2 / 24.0), z * (1.0 - z2 * (1.0 / 6.0 - z2 / 120.0))


# ==============================================================================================
# Trajectory: path lookup (`formctl.trajectory`)
#
# Numpy twin: `PathTable.lookup` (tests/test_kernels.py holds them equal).
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def lookup(table, delta, before, inv_ds, m, row, s):
    """(x, y, heading, kappa, cos heading, sin heading) at arc length s [m] on the path whose
    sample 0 is row ``row`` of the table (the fields of `PathArrays`, passed one by one: arrays
    taken out of a tuple inside a hot loop cost a reference count each time). Interpolating cos
    and sin between samples 1 mm apart errs by (κ·1 mm)²/8 at most: below 2e-5 even on a 0.1 m
    fillet."""
    u = (s + before) * inv_ds
    if u < 0.0:
        u = 0.0
    elif u > m - 2.0:
        u = m - 2.0
    i = int(u)
    w = u - i
    j = row + i
    return (
        table[j, 0] + w * delta[j, 0],
        table[j, 1] + w * delta[j, 1],
        table[j, 2] + w * delta[j, 2],
        table[j, 3] + w * delta[j, 3],
        table[j, 4] + w * delta[j, 4],
        table[j, 5] + w * delta[j, 5],
    )


# ==============================================================================================
# Planning (`formctl.planning`): the leader's progress and every robot's reference
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def project_leader(path, rows, lx, ly, s_leader):
    """One Newton step of the leader's projection on its path: s_leader (B,) updated in place."""
    table, delta, before, inv_ds, m = path.table, path.delta, path.before, path.inv_ds, path.m
    for b in range(s_leader.shape[0]):
        x, y, _, _, c, sn = lookup(table, delta, before, inv_ds, m, rows[b], s_leader[b])
        s_leader[b] += (lx[b] - x) * c + (ly[b] - y) * sn


@njit(cache=_CACHE, fastmath=_FAST)
def plan_tick(path, plan, t, lx, ly, ref):
    """The leader's progress from its measured position (lx, ly) (B,), then every robot's
    reference into ref (7, B, N): x, y, vx, vy, heading, heading rate, arc length.
    path: `PathArrays`; plan: `PlanArrays` (its s_leader is updated)."""
    for b in range(plan.forward.shape[0]):
        plan_variant(path, plan, b, t, lx[b], ly[b], ref)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def plan_variant(path, plan, b, t, lx, ly, ref):
    """`plan_tick` for variant b alone, its leader measured at (lx, ly) [m]: one Newton step of
    the leader's projection (as `project_leader`), then its robots' references into ref[:, b]."""
    rows, speed, length, forward, left, s_leader = plan
    table, delta, before, inv_ds, m = path.table, path.delta, path.before, path.inv_ds, path.m
    x, y, _, _, c, sn = lookup(table, delta, before, inv_ds, m, rows[b], s_leader[b])
    s_leader[b] += (lx - x) * c + (ly - y) * sn
    N = forward.shape[1]
    st = speed[b] * t
    rate = speed[b]
    if st >= length[b]:
        st = length[b]
        rate = 0.0
    for n in range(N):
        s = (st if n == 0 else s_leader[b]) + forward[b, n]
        x, y, h, k, c, sn = lookup(table, delta, before, inv_ds, m, rows[b], s)
        lf = left[b, n]
        lane = rate * (1.0 - k * lf)
        ref[REF_X, b, n] = x - lf * sn
        ref[REF_Y, b, n] = y + lf * c
        ref[REF_VX, b, n] = lane * c
        ref[REF_VY, b, n] = lane * sn
        ref[REF_HEADING, b, n] = h
        ref[REF_RATE, b, n] = k * rate
        ref[REF_S, b, n] = s


# ==============================================================================================
# Disturbance m(t) (`formctl.disturbance`)
#
# Numpy twin: `Disturbance.__call__`, which the robot emulator uses (tests/test_kernels.py).
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def harmonics(bias, amp, omega, phase, t0, dt, offsets, mv, mw, work):
    """m at the substep midpoints of T ticks from t0 [s]: mv, mw (T, S, B, N) filled.

    bias (B, N, 2), amp/omega/phase (B, N, 2, K); work (2, S + 1, B, N, 2, K) scratch. Each
    term's phasor (sine work[0, i], cosine work[1, i] at substep i) is evaluated exactly at the
    block start and advanced by a rotation per tick (work[:, S]: the rotation's sine and cosine;
    error ~1e-15 per step, a block is at most 256 ticks), so a sine costs a few
    multiplications. Scalar maths on the caller's arrays only: the cached copy of a kernel
    that allocates or uses array expressions makes numba import its array and ufunc machinery
    to load it (60–85 ms of each command that simulates)."""
    T, S = mv.shape[0], mv.shape[1]
    B, N, K = amp.shape[0], amp.shape[1], amp.shape[3]
    sn, cs = work[0], work[1]
    for b in range(B):
        for n in range(N):
            for ch in range(2):
                for k in range(K):
                    w = omega[b, n, ch, k]
                    sn[S, b, n, ch, k] = math.sin(w * dt)
                    cs[S, b, n, ch, k] = math.cos(w * dt)
                    for i in range(S):
                        arg = w * (t0 + offsets[i]) + phase[b, n, ch, k]
                        sn[i, b, n, ch, k] = math.sin(arg)
                        cs[i, b, n, ch, k] = math.cos(arg)
    for t in range(T):
        for i in range(S):
            for b in range(B):
                for n in range(N):
                    for ch in range(2):
                        acc = bias[b, n, ch]
                        for k in range(K):
                            s0 = sn[i, b, n, ch, k]
                            c0 = cs[i, b, n, ch, k]
                            rs = sn[S, b, n, ch, k]
                            rc = cs[S, b, n, ch, k]
                            acc += amp[b, n, ch, k] * s0
                            sn[i, b, n, ch, k] = s0 * rc + c0 * rs
                            cs[i, b, n, ch, k] = c0 * rc - s0 * rs
                        if ch == 0:
                            mv[t, i, b, n] = acc
                        else:
                            mw[t, i, b, n] = acc


@njit(cache=_CACHE, fastmath=_FAST)
def events(st, sa, rs, rd, ra, t0, dt, offsets, mv, mw):
    """Step and ramp terms added in place to mv, mw (T, S, U, N), at the same times as
    `harmonics`. st, sa (U, N, 2, Ks): step times [s] and heights; rs, rd, ra (U, N, 2, Kr):
    ramp starts, durations [s] and final heights (a ramp rises linearly, then holds)."""
    T, S = mv.shape[0], mv.shape[1]
    U, N, Ks, Kr = st.shape[0], st.shape[1], st.shape[3], rs.shape[3]
    for t in range(T):
        for i in range(S):
            tt = t0 + t * dt + offsets[i]
            for u in range(U):
                for n in range(N):
                    for ch in range(2):
                        acc = 0.0
                        for k in range(Ks):
                            if tt >= st[u, n, ch, k]:
                                acc += sa[u, n, ch, k]
                        for k in range(Kr):
                            f = (tt - rs[u, n, ch, k]) / rd[u, n, ch, k]
                            f = min(max(f, 0.0), 1.0)
                            acc += ra[u, n, ch, k] * f
                        if ch == 0:
                            mv[t, i, u, n] += acc
                        else:
                            mw[t, i, u, n] += acc


# ==============================================================================================
# Differentiator (`formctl.differentiator`): body rates of two poses, filter stages
#
# `filtered_body_rates` repeats the stage loop of `control_tick` over a recorded series;
# tests/test_kernels.py holds the two equal.
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def body_rate(px, py, ppsi, x, y, psi, c, s, dt):
    """Backward difference of two poses in the robot's frame: (forward speed [m/s], heading
    rate [rad/s]) = fᵀ(ψ_mid)·Δx/dt, ψ_mid the mean heading of the step (an arc's chord).
    c, s: cos ψ and sin ψ of the newer pose (the direction of ψ_mid is rotated from them)."""
    dpsi = wrap(psi - ppsi)
    ch, sh = half_turn(0.5 * dpsi)
    cm = c * ch + s * sh  # cos(ψ − Δψ/2)
    sm = s * ch - c * sh  # sin(ψ − Δψ/2)
    return ((x - px) * cm + (y - py) * sm) / dt, dpsi / dt


@njit(cache=_CACHE, fastmath=_FAST)
def filtered_body_rates(poses, dt, order, alpha, out):
    """The differentiator of `control_tick` over a recorded series: poses (T, B, N, 3) →
    out (T, B, N, 2) filtered body rates (row 0 is zero: no previous pose)."""
    T, B, N = poses.shape[0], poses.shape[1], poses.shape[2]
    stages = np.zeros((2, max(order, 1)))
    for b in range(B):
        for n in range(N):
            stages[:] = 0.0
            out[0, b, n, 0] = 0.0
            out[0, b, n, 1] = 0.0
            for t in range(1, T):
                p, q = poses[t - 1, b, n], poses[t, b, n]
                rv, rw = body_rate(
                    p[0], p[1], p[2], q[0], q[1], q[2], math.cos(q[2]), math.sin(q[2]), dt
                )
                for i in range(order):
                    stages[0, i] += alpha * (rv - stages[0, i])
                    stages[1, i] += alpha * (rw - stages[1, i])
                    rv = stages[0, i]
                    rw = stages[1, i]
                out[t, b, n, 0] = rv
                out[t, b, n, 1] = rw


# ==============================================================================================
# Controller (`formctl.controller`): the law (6) with the tuning law (12)
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def control_tick(poses, ref, dt, t, gains, state):
    """One tick of the law (6) with the tuning law (12) for every robot.

    poses (B, N, 3) measured; ref (7, B, N); dt [s]. `Gains`: A (B, 3, 3); gain (B,) = μ⁻¹ or 0;
    ff (B,) 1/0 feedforward; order: filter stages; alpha (B,) stage gain 1 − e^{−dt/τ};
    theta_lim (B, 2); err2 (B,) squared divergence error [m²]; half_axle, lim_ms (B, N) [m, m/s];
    predict (B,) 1/0 latency compensation over lead (B,) known delay ticks (command + pose),
    the law's reference carried ahead ahead (B,) ticks (the command delay) along its velocity;
    law (B,) the law's code (``LAW_*``), ki (B,) the integral gain [1/s²] (law integral).
    `ControlState`, updated in place: theta (B, N, 2), prev (B, N, 3) the previous pose and
    prev_ok (B, N) whether it was fresh, stages (zero at the start) (3, max(order, 1), B, N),
    expd (B, N, 2) = fᵀF realised by the last command, psi_rate (B, N), diverged (B,),
    diverged_at (B,); fresh (B, N), input: whether this tick's pose is fresh. Where it is not
    (a lost pose on real robots), or the previous one was not, the tuning law (12) and the
    differentiator pause: a difference involving a stale pose measures nothing.
    hist (R, B, N, 2): the commands sent, tick k in row k mod R (R > max lead); tick (1,): k;
    held (B, N): 1 where the last command was not applied as computed (saturated, or held by
    the backend: `formctl.controller.Controller.applied`).
    Outputs: u (B, N, 2), fpsi (B, N) desired heading rate, psiref (B, N).

    **Latency compensation** (``predict``, `formctl.controller` explains it): the velocity
    measured now was produced by the command sent lead + 1 ticks ago, so (12) compares it with
    that command less the current Θ (a Smith predictor of the fast contour: the delay leaves its
    loop); and the law (6) acts on the measured pose carried forward by model (1) over the
    lead commands already sent and not yet seen, with m estimated by Θ, against the reference
    of the time that state is reached (ahead ticks from now, first order along the reference's
    velocity and heading rate).

    **Integral action** (law integral, `formctl.controller`): Θ holds k_i·∫fᵀ(x)(x_r − x) dt
    per body channel, Θ_k = Θ_{k−1} + k_i·dt·(e_along, e_ψ) with this tick's errors (those F's
    feedback part is made of), before the law (6) uses it; the tuning law (12) is off
    (gain 0). Anti-windup: a robot whose last command was not applied as computed (``held``)
    does not integrate.
    """
    B = poses.shape[0]
    k_now = state.tick[0]
    for b in range(B):
        control_variant(poses, ref, dt, t, gains, state, b, k_now)
    state.tick[0] = k_now + 1


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def control_variant(poses, ref, dt, t, gains, state, b, k_now):
    """`control_tick` for variant b alone at tick k_now (``state.tick`` is left as it is)."""
    A, gain, ff, order, alpha, theta_lim, err2, half_axle, lim_ms, predict, lead, ahead = gains[:12]
    law, ki = gains[12:]
    theta, prev, prev_ok, stages, expd, psi_rate, diverged, diverged_at = state[:8]
    u, fpsi_out, psiref_out, fresh, hist, _, held = state[8:]
    integral = law[b] == LAW_INTEGRAL
    gi = ki[b] * dt  # [1/s]: the integral's step per unit of error
    N = poses.shape[1]
    R = hist.shape[0]
    bad = False
    g = gain[b] * dt
    pred = predict[b] > 0.0
    D = lead[b]
    tau = ahead[b] * dt if pred else 0.0  # [s] how far ahead of now the predicted state is
    for n in range(N):
        x = poses[b, n, 0]
        y = poses[b, n, 1]
        psi = poses[b, n, 2]
        cp = math.cos(psi)
        sp = math.sin(psi)
        if prev_ok[b, n] and fresh[b, n]:
            # Measured body velocity over the last tick: fᵀ(ψ_mid)·Δx/dt.
            wv, ww = body_rate(prev[b, n, 0], prev[b, n, 1], prev[b, n, 2], x, y, psi, cp, sp, dt)
            if pred:
                j = k_now - 1 - D
                sv = hist[j % R, b, n, 0] if j >= 0 else 0.0
                sw = hist[j % R, b, n, 1] if j >= 0 else 0.0
                dv = sv - theta[b, n, 0] - wv
                dw = sw - theta[b, n, 1] - ww
            else:
                dv = expd[b, n, 0] - wv  # fᵀ(F − ẋ̂) = m − Θ, before filtering
                dw = expd[b, n, 1] - ww
            rw = ww
            a = alpha[b]
            for i in range(order):  # stages start at zero: no first-sample kick
                stages[0, i, b, n] += a * (dv - stages[0, i, b, n])
                stages[1, i, b, n] += a * (dw - stages[1, i, b, n])
                stages[2, i, b, n] += a * (rw - stages[2, i, b, n])
                dv = stages[0, i, b, n]
                dw = stages[1, i, b, n]
                rw = stages[2, i, b, n]
            psi_rate[b, n] = rw
            theta[b, n, 0] += g * dv
            theta[b, n, 1] += g * dw
        prev[b, n, 0] = x
        prev[b, n, 1] = y
        prev[b, n, 2] = psi
        prev_ok[b, n] = fresh[b, n]
        if pred and D > 0:
            for i in range(D):
                j = k_now - D + i
                if j >= 0:
                    x, y, psi, cp, sp = arc(
                        x,
                        y,
                        psi,
                        cp,
                        sp,
                        hist[j % R, b, n, 0] - theta[b, n, 0],
                        hist[j % R, b, n, 1] - theta[b, n, 1],
                        dt,
                    )

        ex = ref[REF_X, b, n] - x
        ey = ref[REF_Y, b, n] - y
        if tau > 0.0:  # the reference where the predicted state is: tau later along the path
            ex += tau * ref[REF_VX, b, n]
            ey += tau * ref[REF_VY, b, n]
        vx = ref[REF_VX, b, n]
        vy = ref[REF_VY, b, n]
        kappa_rate = ref[REF_RATE, b, n]
        Fx = vx * ff[b] + A[b, 0, 0] * ex + A[b, 0, 1] * ey
        Fy = vy * ff[b] + A[b, 1, 0] * ex + A[b, 1, 1] * ey
        F2 = Fx * Fx + Fy * Fy
        steer = ff[b] > 0.0 and F2 > 1e-6  # ψ_r = atan2(F_y, F_x): the direction of F
        if steer:
            psi_ref = math.atan2(Fy, Fx)
        elif tau > 0.0:
            psi_ref = ref[REF_HEADING, b, n] + tau * kappa_rate
        else:
            psi_ref = ref[REF_HEADING, b, n]
        epsi = wrap(psi_ref - psi)
        Gx = Fx + A[b, 0, 2] * epsi
        Gy = Fy + A[b, 1, 2] * epsi
        rate_ff = kappa_rate * ff[b]
        if steer:
            # ψ̇_r = (F_x Ḟ_y − F_y Ḟ_x)/|F|², Ḟ = ẍ_r + A(ẋ_r − ẋ), with the lane's
            # acceleration ẍ_r = κṡ·(−ẋ_r,y, ẋ_r,x) and the motion the law commands, ẋ = f fᵀG
            # (model (1) with Θ = m): no measured rate is differentiated.
            fg = cp * Gx + sp * Gy
            evx = vx - fg * cp
            evy = vy - fg * sp
            dFx = -kappa_rate * vy + A[b, 0, 0] * evx + A[b, 0, 1] * evy
            dFy = kappa_rate * vx + A[b, 1, 0] * evx + A[b, 1, 1] * evy
            rate_ff = (Fx * dFy - Fy * dFx) / F2
        Fx = Gx
        Fy = Gy
        Fpsi = rate_ff + A[b, 2, 0] * ex + A[b, 2, 1] * ey + A[b, 2, 2] * epsi
        if integral and fresh[b, n] and held[b, n] == 0.0:
            theta[b, n, 0] += gi * (cp * ex + sp * ey)  # the along-track error [m]
            theta[b, n, 1] += gi * epsi

        th_v = theta[b, n, 0]
        th_w = theta[b, n, 1]
        v = cp * Fx + sp * Fy + th_v
        om = Fpsi + th_w
        k = saturation(v, om, half_axle[b, n], lim_ms[b, n])
        held[b, n] = 1.0 if k < 1.0 else 0.0
        u[b, n, 0] = v * k
        u[b, n, 1] = om * k
        fpsi_out[b, n] = Fpsi
        psiref_out[b, n] = psi_ref
        if not (
            abs(th_v) <= theta_lim[b, 0]
            and abs(th_w) <= theta_lim[b, 1]
            and ex * ex + ey * ey <= err2[b]
            and math.isfinite(v)
            and math.isfinite(om)
        ):
            bad = True
    if bad and not diverged[b]:
        diverged[b] = True
        diverged_at[b] = t
    for n in range(N):
        if diverged[b]:
            u[b, n, 0] = 0.0
            u[b, n, 1] = 0.0
        expd[b, n, 0] = u[b, n, 0] - theta[b, n, 0]
        expd[b, n, 1] = u[b, n, 1] - theta[b, n, 1]
        hist[k_now % R, b, n, 0] = u[b, n, 0]
        hist[k_now % R, b, n, 1] = u[b, n, 1]


# ==============================================================================================
# Kinematics (`formctl.kinematics`): model (1) as exact arcs, wheel-speed saturation
#
# Numpy twin of `saturation`: `kinematics.saturation_scale`, which the robot backend uses
# (tests/test_kernels.py).
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def saturation(v, om, half_axle, lim):
    """Curvature-preserving saturation: the factor k in (0, 1] by which (v [m/s], ω [rad/s])
    are scaled so that the faster wheel, at body speed |v| + |ω|·half_axle [m/s], runs at most
    at lim [m/s]. Twin of `formctl.kinematics.saturation_scale` (wheel steps/s)."""
    peak = abs(v) + abs(om) * half_axle
    if peak > lim:
        return lim / peak
    return 1.0


@njit(cache=_CACHE, fastmath=_FAST)
def arc(x, y, psi, c, s, v, w, h):
    """Model (1) over h [s] with the effective velocities v [m/s], ω = w [rad/s] held: the exact
    arc, its chord v·h·sin(ωh/2)/(ωh/2) in the direction ψ + ωh/2. The heading's (cos, sin) =
    (c, s) is carried along and rotated, so consecutive arcs cost no trigonometry.
    Returns (x, y, psi, c, s) after the arc."""
    half = 0.5 * h * w
    ch, sh = half_turn(half)
    ratio = sh / half if half != 0.0 else 1.0
    chord = v * h * ratio
    cm = c * ch - s * sh  # cos(ψ + ωh/2)
    sm = s * ch + c * sh
    return (
        x + chord * cm,
        y + chord * sm,
        psi + 2.0 * half,
        cm * ch - sm * sh,  # cos(ψ + ωh)
        sm * ch + cm * sh,
    )


@njit(cache=_CACHE, fastmath=_FAST)
def arc_steps(x, y, psi, v, w, h, out):
    """`arc` over flat arrays x, y, psi, v, w (n,); new poses into out (3, n)."""
    for i in range(x.shape[0]):
        p = psi[i]
        nx, ny, np_, _, _ = arc(x[i], y[i], p, math.cos(p), math.sin(p), v[i], w[i], h)
        out[0, i] = nx
        out[1, i] = ny
        out[2, i] = np_


@njit(cache=_CACHE, fastmath=_FAST)
def integrate_tick(true, u, mv, mw, didx, h):
    """Model (1) over one period: true poses (B, N, 3) advanced in place, u (B, N, 2) held,
    m held on each of S sub-intervals of h [s]: mv, mw (S, U, N), variant b seeing row didx[b].
    Each sub-interval is one exact `arc`; only the first costs trigonometry."""
    for b in range(true.shape[0]):
        integrate_variant(true, u, mv, mw, didx[b], h, b)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def integrate_variant(true, u, mv, mw, d, h, b):
    """`integrate_tick` for variant b alone, seeing disturbance row d."""
    S = mv.shape[0]
    N = true.shape[1]
    for n in range(N):
        x = true[b, n, 0]
        y = true[b, n, 1]
        psi = true[b, n, 2]
        c = math.cos(psi)
        s = math.sin(psi)
        for i in range(S):
            x, y, psi, c, s = arc(
                x, y, psi, c, s, u[b, n, 0] - mv[i, d, n], u[b, n, 1] - mw[i, d, n], h
            )
        true[b, n, 0] = x
        true[b, n, 1] = y
        true[b, n, 2] = psi


# ==============================================================================================
# Plant (`formctl.plant`): what the robot does beyond model (1)
#
# Link delay, wheel-speed quantisation and noise, motor lag, loss of control efficiency, lateral
# slip, camera delay. The ideal plant never enters here: `sim_block` and `SimBackend.step` take
# the model-(1) path (`integrate_variant`, `integrate_tick`) when ``PlantArrays.active`` is false.
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST)
def plant_tick(k, u, true, meas, mv, mw, didx, h, sense, noise, seed_index, noise_std, P, j):
    """One control period of the plant for every robot, then the measurement.

    k: this tick; u (B, N, 2) the controller's command [m/s, rad/s]; mv, mw (S, U, N) this
    tick's disturbances (variant b: row didx[b]), held on S substeps of h [s]; sense: whether a
    camera frame is taken after the step, with draws noise (seeds, N, 3) scaled by noise_std
    (B, 3); P: `PlantArrays`, its block signals read at row j. In order, per robot:

    1. link: the command sent cmd_delay[b] ticks ago (zero before the first arrives), from the
       ring of sent commands (R_c, B, N, 2);
    2. wheels: left, right = (v ∓ ω·L/2)/d [steps/s], d = mps [m/step], rounded to multiples
       of quantum[b] (0: exact), plus per-tick noise of std wheel_noise[b];
    3. motor lag: each wheel's speed w approaches its command c as a first-order lag of τ, exact
       per substep: w ← c + (w − c)·decay, decay = e^{−h/τ}; the substep moves at the mean
       speed c + (w − c)·beta, beta = (τ/h)(1 − e^{−h/τ}) (τ = 0: decay = beta = 0);
    4. efficiency: wheels × (k_l, k_r), then body (v, ω) × (k_v, k_ω) (block signals
       el, er, ev, ew (T, S, U_e, N), variant b: row eidx[b]);
    5. model (1) with m, plus the lateral slip velocity (slip (T, S, U_s, N) [m/s], row
       sidx[b]) along the left normal, both exact over each substep's arc;
    6. camera: the frame taken now goes into the ring frames (R_p, B, N, 3) (between frames
       the last is held), and the measured pose meas (B, N, 3) is the frame of
       pose_delay[b] ticks ago (the first frame before that).
    """
    S = mv.shape[0]
    B, N = true.shape[0], true.shape[1]
    ring, frames, wheel = P.ring, P.frames, P.wheel
    Rc, Rp = ring.shape[0], frames.shape[0]
    for b in range(B):
        d = didx[b]
        e = P.eidx[b]
        q = P.sidx[b]
        kc = k - P.cmd_delay[b]
        dec = P.decay[b]
        be = P.beta[b]
        qn = P.quantum[b]
        wn = P.wheel_noise[b]
        for n in range(N):
            ring[k % Rc, b, n, 0] = u[b, n, 0]
            ring[k % Rc, b, n, 1] = u[b, n, 1]
            cv = ring[kc % Rc, b, n, 0] if kc >= 0 else 0.0
            cw = ring[kc % Rc, b, n, 1] if kc >= 0 else 0.0
            mps = P.mps[b, n]
            ha = P.half_axle[b, n]
            cl = (cv - cw * ha) / mps
            cr = (cv + cw * ha) / mps
            if qn > 0.0:
                cl = qn * np.rint(cl / qn)
                cr = qn * np.rint(cr / qn)
            nl = 0.0
            nr = 0.0
            if wn > 0.0:
                nl = wn * P.wnoise[j, seed_index[b], n, 0]
                nr = wn * P.wnoise[j, seed_index[b], n, 1]
            wl = wheel[b, n, 0]
            wr = wheel[b, n, 1]
            x = true[b, n, 0]
            y = true[b, n, 1]
            psi = true[b, n, 2]
            c = math.cos(psi)
            s = math.sin(psi)
            for i in range(S):
                ml = cl + (wl - cl) * be
                mr = cr + (wr - cr) * be
                wl = cl + (wl - cl) * dec
                wr = cr + (wr - cr) * dec
                left = (ml + nl) * P.el[j, i, e, n]
                right = (mr + nr) * P.er[j, i, e, n]
                v = mps * 0.5 * (left + right) * P.ev[j, i, e, n] - mv[i, d, n]
                w = mps * (right - left) / (2.0 * ha) * P.ew[j, i, e, n] - mw[i, d, n]
                lat = P.slip[j, i, q, n]
                if lat != 0.0:
                    half = 0.5 * h * w
                    ch, sh = half_turn(half)
                    ratio = sh / half if half != 0.0 else 1.0
                    # ∫ lat·(−sin ψ, cos ψ) dt over the arc: the chord rule, turned by π/2.
                    x -= lat * h * ratio * (s * ch + c * sh)
                    y += lat * h * ratio * (c * ch - s * sh)
                x, y, psi, c, s = arc(x, y, psi, c, s, v, w, h)
            wheel[b, n, 0] = wl
            wheel[b, n, 1] = wr
            true[b, n, 0] = x
            true[b, n, 1] = y
            true[b, n, 2] = psi
    kk = k + 1
    for b in range(B):
        src = (kk - P.pose_delay[b]) % Rp
        for n in range(N):
            for ch in range(3):
                if sense:
                    frames[kk % Rp, b, n, ch] = (
                        true[b, n, ch] + noise_std[b, ch] * noise[seed_index[b], n, ch]
                    )
                else:
                    frames[kk % Rp, b, n, ch] = frames[(kk - 1) % Rp, b, n, ch]
        for n in range(N):
            for ch in range(3):
                meas[b, n, ch] = frames[src, b, n, ch]


# ==============================================================================================
# Metrics (`formctl.loop.metrics`): distances from the lanes, per-block accumulators
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def norm(dx, dy):
    """√(dx² + dy²) [m]: `math.hypot` without its guard against overflow and underflow, which
    distances of metres never reach, at a third of its cost (the metrics take three a robot and
    tick)."""
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def lane_distance(table, delta, before, inv_ds, m, row, px, py, s, left):
    """|distance| [m] of (px, py) from the lane ``left`` metres left of the path, by two Newton
    steps of the projection starting at arc length s [m]."""
    d = 0.0
    for _ in range(2):
        x, y, _, k, c, sn = lookup(table, delta, before, inv_ds, m, row, s)
        qx = x - left * sn
        qy = y + left * c
        along = (px - qx) * c + (py - qy) * sn
        d = -(px - qx) * sn + (py - qy) * c
        s += along / max(1.0 - k * (left + d), 0.2)
    return abs(d)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def knot_distance(table, knots, k0, k1, px, py, left):
    """Exact distance [m] of (px, py) from the whole lane ``left`` metres left of a sharp
    polyline: the lane is straight between consecutive knot rows knots[k0:k1] (the lookup
    interpolates linearly between samples, so the lane through the table's samples is a
    polyline whose bends are the knots), so the nearest point is on one of its knot-to-knot
    segments."""
    best = math.inf
    j = knots[k0]
    ax = table[j, 0] - left * table[j, 5]
    ay = table[j, 1] + left * table[j, 4]
    for i in range(k0 + 1, k1):
        j = knots[i]
        bx = table[j, 0] - left * table[j, 5]
        by = table[j, 1] + left * table[j, 4]
        ux = bx - ax
        uy = by - ay
        L2 = ux * ux + uy * uy
        w = ((px - ax) * ux + (py - ay) * uy) / L2 if L2 > 0.0 else 0.0
        w = min(max(w, 0.0), 1.0)
        d = norm(px - ax - w * ux, py - ay - w * uy)
        if d < best:
            best = d
        ax = bx
        ay = by
    return best


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def path_distance(path, row, px, py, s, left):
    """Distance [m] of (px, py) from its lane on the path whose sample 0 is ``row``: exact over
    the whole lane for a sharp polyline (`knot_distance`), else `lane_distance` (Newton from
    arc length s [m], exact on a smooth path near its reference)."""
    p = row // path.m
    k0 = path.knot_ptr[p]
    k1 = path.knot_ptr[p + 1]
    if k1 > k0:
        return knot_distance(path.table, path.knots, k0, k1, px, py, left)
    return lane_distance(
        path.table, path.delta, path.before, path.inv_ds, path.m, row, px, py, s, left
    )


#: [m] a Newton step of the metric's leader progress beyond which it takes more (`place_robots`)
CATCH_UP = 0.01


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def place_robots(path, places, b, k, t, lx, ly, live, place):
    """The prescribed positions of variant b's robots at tick k, time t [s], from its leader's
    true position (lx, ly) [m]: the leader's progress places.s_leader[b] (`PlanArrays`, the
    metric's own, not the controller's) takes one Newton step of its projection on the path
    (after four from s = 0 at k = 0, as `formctl.planning.Planner.reset`), and `plan_variant`
    lays out the formation from it into place (7, B, N): the leader's reference on the clock,
    each follower at its place relative to the leader. A tick whose leader pose is unknown or
    whose variant is not live holds the progress; when the poses return (a gap in a recording)
    and the step exceeds `CATCH_UP`, up to three more steps bring the progress to the leader's
    projection (a run, whose leader moves speed·dt ≤ 2 mm a tick, never takes them)."""
    s_leader = places.s_leader
    if k == 0:
        s_leader[b] = 0.0
        if math.isfinite(lx) and math.isfinite(ly):
            for _ in range(4):
                x, y, _, _, c, sn = lookup(
                    path.table, path.delta, path.before, path.inv_ds, path.m, places.rows[b],
                    s_leader[b],
                )  # fmt: skip
                s_leader[b] += (lx - x) * c + (ly - y) * sn
    if not (live and math.isfinite(lx) and math.isfinite(ly)):
        x, y, _, _, _, _ = lookup(
            path.table, path.delta, path.before, path.inv_ds, path.m, places.rows[b], s_leader[b]
        )
        lx = x  # at the foot of the progress: the Newton step is zero
        ly = y
    before = s_leader[b]
    plan_variant(path, places, b, t, lx, ly, place)
    for _ in range(3):
        if abs(s_leader[b] - before) <= CATCH_UP:
            break
        before = s_leader[b]
        plan_variant(path, places, b, t, lx, ly, place)


@njit(cache=_CACHE, fastmath=_FAST)
def tick_metrics(
    k, t, counted_tick, x, y, xr, yr, thv, thw, mv, mw, live, spacing, crit, path, places, place,
    peak, sumsq, count, last_violation, form, pathd,
):  # fmt: skip
    """One tick k at time t [s] of every variant (`formctl.loop.metrics`): x, y true
    positions, xr, yr the references the controller chased, thv, thw Θ, mv, mw m over the
    period, all (B, N); live (B,) not diverged (and the pose known); counted_tick: the tick is
    in the steady regime. The prescribed positions are placed from the true poses alone
    (`place_robots` into place (7, B, N), with places the metric's `PlanArrays`). Writes form
    (B, N) (distance from the prescribed position) and pathd (B, N) (distance from the lane);
    accumulates, over counted ticks of live variants, peak and sumsq (6, B, N) of: 0 formation
    error, 1 path deviation, 2 |Θ_v − m_v|, 3 |Θ_ω − m_ω|, 4 the inter-robot distance error of
    neighbours (n−1, n) at index n, 5 the controller tracking error (distance from the
    reference chased); count (B,); last_violation (B,): last tick at which the group broke a
    criterion, transient included. spacing (B,); crit (B, 2)."""
    for b in range(x.shape[0]):
        metrics_variant(
            b, k, t, counted_tick, x, y, xr, yr, thv, thw, mv, mw, live, spacing, crit, path,
            places, place, peak, sumsq, count, last_violation, form, pathd,
        )  # fmt: skip


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def metrics_variant(
    b, k, t, counted_tick, x, y, xr, yr, thv, thw, mv, mw, live, spacing, crit, path, places,
    place, peak, sumsq, count, last_violation, form, pathd,
):  # fmt: skip
    """`tick_metrics` for variant b alone."""
    N = x.shape[1]
    worst_form = 0.0
    worst_path = 0.0
    alive = live[b]
    place_robots(path, places, b, k, t, x[b, 0], y[b, 0], alive, place)
    row = places.rows[b]
    # The leader's own place in the formation (its progress, not its clock): the prescribed
    # inter-robot distances are those between places, so a lagging leader is no error of them.
    s0 = places.s_leader[b] + places.forward[b, 0]
    lx, ly, _, _, c0, sn0 = lookup(path.table, path.delta, path.before, path.inv_ds, path.m,
                                   row, s0)  # fmt: skip
    prev_x = lx - places.left[b, 0] * sn0
    prev_y = ly + places.left[b, 0] * c0
    counted = alive and counted_tick
    if counted:
        count[b] += 1
    for n in range(N):
        px = x[b, n]
        py = y[b, n]
        sx = place[REF_X, b, n]
        sy = place[REF_Y, b, n]
        e = norm(px - sx, py - sy)
        d = path_distance(path, row, px, py, s0 if n == 0 else place[REF_S, b, n],
                          places.left[b, n])  # fmt: skip
        form[b, n] = e
        pathd[b, n] = d
        if n > 0 or N == 1:
            worst_form = max(worst_form, e)
        worst_path = max(worst_path, d)
        if not counted:
            if n > 0:
                prev_x = sx
                prev_y = sy
            continue
        r_v = abs(thv[b, n] - mv[b, n])
        r_w = abs(thw[b, n] - mw[b, n])
        if not math.isfinite(r_v):  # m unknown (real robots)
            r_v = 0.0
            r_w = 0.0
        ctl = norm(px - xr[b, n], py - yr[b, n])
        if not math.isfinite(ctl):  # the reference chased unknown (a recording)
            ctl = 0.0
        vals = (e, d, r_v, r_w, 0.0, ctl)
        if n > 0:
            actual = norm(px - x[b, n - 1], py - y[b, n - 1])
            want = norm(sx - prev_x, sy - prev_y)
            vals = (e, d, r_v, r_w, abs(actual - want), ctl)
            prev_x = sx
            prev_y = sy
        for q in range(6):
            v = vals[q]
            if v > peak[q, b, n]:
                peak[q, b, n] = v
            sumsq[q, b, n] += v * v
    if alive and (100.0 * worst_form / spacing[b] > crit[b, 0] or worst_path > crit[b, 1]):
        last_violation[b] = k


@njit(cache=_CACHE, fastmath=_FAST, **_NO_REFCOUNTS)
def block_metrics(
    buf, n_ticks, k0, times, steady, alive, spacing, crit, path, places, place, peak, sumsq,
    count, last_violation,
):  # fmt: skip
    """Evaluate the first n_ticks ticks of a recorder block (`formctl.loop.metrics`), one
    `tick_metrics` per tick: buf (C, T, B, N) gives the channels and takes C_FORM and C_PATH;
    times (T,) [s]; steady (T,) and alive (T, B) select the ticks that count; the rest as
    `tick_metrics`. Compiled without reference counting (like `sweep_block`): it allocates
    nothing, and the 13 views a tick takes of buf would otherwise cost more than the metrics
    themselves."""
    for t in range(n_ticks):
        tick_metrics(
            k0 + t, times[t], steady[t], buf[C_X, t], buf[C_Y, t], buf[C_XREF, t],
            buf[C_YREF, t], buf[C_THV, t], buf[C_THW, t], buf[C_MV, t], buf[C_MW, t], alive[t],
            spacing, crit, path, places, place, peak, sumsq, count, last_violation,
            buf[C_FORM, t], buf[C_PATH, t],
        )  # fmt: skip


# ==============================================================================================
# The fused simulator block (`formctl.loop.fused`)
# ==============================================================================================


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def period_m(mv, mw, j, d, n):
    """m over tick j's period for robot n of disturbance row d: the mean of its S substeps'
    values in mv, mw (T, S, U, N) [m/s, rad/s]."""
    S = mv.shape[1]
    sv = 0.0
    sw = 0.0
    for i in range(S):
        sv += mv[j, i, d, n]
        sw += mw[j, i, d, n]
    return sv / S, sw / S


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def record_variant(rec, j, b, true, ref, psiref, u, theta, fpsi, psi_rate, mv, mw, d):
    """Tick j of variant b into the recorder's buffer rec (C, T, B, N): every channel of every
    robot (m over the period from disturbance row d)."""
    for n in range(true.shape[1]):
        rec[C_X, j, b, n] = true[b, n, 0]
        rec[C_Y, j, b, n] = true[b, n, 1]
        rec[C_PSI, j, b, n] = true[b, n, 2]
        rec[C_XREF, j, b, n] = ref[REF_X, b, n]
        rec[C_YREF, j, b, n] = ref[REF_Y, b, n]
        rec[C_PSIREF, j, b, n] = psiref[b, n]
        rec[C_V, j, b, n] = u[b, n, 0]
        rec[C_OMEGA, j, b, n] = u[b, n, 1]
        rec[C_THV, j, b, n] = theta[b, n, 0]
        rec[C_THW, j, b, n] = theta[b, n, 1]
        rec[C_MV, j, b, n], rec[C_MW, j, b, n] = period_m(mv, mw, j, d, n)
        rec[C_FPSI, j, b, n] = fpsi[b, n]
        rec[C_PSIRATE, j, b, n] = psi_rate[b, n]
        rec[C_SREF, j, b, n] = ref[REF_S, b, n]


@njit(cache=_CACHE, fastmath=_FAST, nogil=True, **_NO_REFCOUNTS)
def sweep_block(
    k0, ticks, dt, h, sense_every, mv, mw, didx, noise, seed_index, noise_std, true, meas, path,
    plan, ref, gains, state, acc,
):  # fmt: skip
    """The closed loop's block on the ideal plant without time series (a sweep's), variant by
    variant, in `sim_block`'s order: each live
    variant runs the block's ticks in a row (its state stays in the core's cache) and stops at
    the tick it diverges; a variant that diverged before the block is skipped. Every step of a
    tick is that of `sim_block` (`plan_variant`, `control_variant`, `metrics_variant`,
    `integrate_variant`, the measurement) and the variants share nothing but read-only inputs,
    so the metrics are bit-identical; only a diverged variant's poses after its divergence are
    not computed, which a sweep never reads. Returns the ticks done: ``ticks``, or fewer when
    every variant diverged (the last divergence's tick + 1, as `sim_block`).

    Compiled without numba's reference counting (``_nrt=False``; it allocates nothing, and its
    callers hold every array for the call): with it, the arrays unpacked from the argument
    tuples at each per-variant step cost two atomic operations each, about a third of the tick
    (perf: ``nrt_atomic_add``). The per-variant steps and the path lookups are inlined
    (``inline="always"``) so that they are lowered the same way."""
    B, N = true.shape[0], true.shape[1]
    theta, diverged, u = state.theta, state.diverged, state.u
    tick0 = state.tick[0]
    x, y, thv, thw = true[:, :, 0], true[:, :, 1], theta[:, :, 0], theta[:, :, 1]
    rx, ry = ref[REF_X], ref[REF_Y]
    done = 0
    for b in range(B):
        if diverged[b]:
            continue
        d = didx[b]
        for j in range(ticks):
            t = (k0 + j) * dt
            plan_variant(path, plan, b, t, meas[b, 0, 0], meas[b, 0, 1], ref)
            control_variant(meas, ref, dt, t, gains, state, b, tick0 + j)
            acc.live[b] = not diverged[b]
            for n in range(N):
                acc.mv[b, n], acc.mw[b, n] = period_m(mv, mw, j, d, n)
            metrics_variant(
                b, k0 + j, t, t >= acc.settle - 1e-9, x, y, rx, ry, thv, thw, acc.mv, acc.mw,
                acc.live, acc.spacing, acc.crit, path, acc.places, acc.place, acc.peak, acc.sumsq,
                acc.count, acc.last_violation, acc.form, acc.path,
            )  # fmt: skip
            integrate_variant(true, u, mv[j], mw[j], d, h, b)
            if (k0 + j + 1) % sense_every == 0:
                for n in range(N):
                    for c in range(3):
                        meas[b, n, c] = (
                            true[b, n, c] + noise_std[b, c] * noise[j, seed_index[b], n, c]
                        )
            if diverged[b]:
                done = max(done, j + 1)
                break
        else:
            done = ticks
    state.tick[0] = tick0 + done
    return done


@njit(cache=_CACHE, fastmath=_FAST, nogil=True, **_NO_REFCOUNTS)
def record_block(
    k0, ticks, dt, h, sense_every, mv, mw, didx, noise, seed_index, noise_std, true, meas, path,
    plan, ref, gains, state, rec, rec_t, alive,
):  # fmt: skip
    """The closed loop's block on the ideal plant with time series (a run's), variant by
    variant (as `sweep_block`,
    without reference counting, for the same reason): every variant runs all the block's ticks,
    recorded into rec (C, T, B, N), rec_t (T,), alive (T, B) exactly as `sim_block` records
    them. A variant that diverged keeps being simulated (its command is zero), as in the batch;
    the ticks done are ``ticks`` unless every variant diverged, then the tick after the last
    divergence — ticks recorded beyond it are never filled in (`Recorder.filled`), and the run
    stops there."""
    B, N = true.shape[0], true.shape[1]
    theta, diverged, u = state.theta, state.diverged, state.u
    fpsi, psiref, psi_rate = state.fpsi, state.psiref, state.psi_rate
    tick0 = state.tick[0]
    done = 0
    for j in range(ticks):
        rec_t[j] = (k0 + j) * dt
    for b in range(B):
        d = didx[b]
        end = ticks  # the tick after this variant's divergence, or the block's end
        if diverged[b]:
            end = 0
        for j in range(ticks):
            t = (k0 + j) * dt
            plan_variant(path, plan, b, t, meas[b, 0, 0], meas[b, 0, 1], ref)
            was = diverged[b]
            control_variant(meas, ref, dt, t, gains, state, b, tick0 + j)
            if diverged[b] and not was:
                end = j + 1
            alive[j, b] = not diverged[b]
            record_variant(rec, j, b, true, ref, psiref, u, theta, fpsi, psi_rate, mv, mw, d)
            integrate_variant(true, u, mv[j], mw[j], d, h, b)
            if (k0 + j + 1) % sense_every == 0:
                for n in range(N):
                    for c in range(3):
                        meas[b, n, c] = (
                            true[b, n, c] + noise_std[b, c] * noise[j, seed_index[b], n, c]
                        )
        if not diverged[b]:
            end = ticks
        done = max(done, end)
    state.tick[0] = tick0 + done
    return done


@njit(cache=_CACHE, fastmath=_FAST, nogil=True)
def sim_block(
    k0,
    ticks,
    dt,
    h,
    sense_every,
    mv,
    mw,
    didx,
    noise,
    seed_index,
    noise_std,
    true,
    meas,
    path,
    plan,
    ref,
    gains,
    state,
    rec,
    rec_t,
    alive,
    plant,
    keep,
    acc,
):
    """``ticks`` ticks of the simulated closed loop on the plant beyond model (1) from tick k0,
    in the order of `run_loop`: plan → control → record → step → measure. mv, mw: (T, S, U, N)
    disturbances, variant b seeing row didx[b]; noise (T, seeds, N, 3) standard normal draws
    for the measurement after each step, variant b using stream seed_index[b] scaled by
    noise_std (B, 3). Records into rec (C, T, B, N), rec_t (T,), alive (T, B). Returns the
    number of ticks done (fewer when every variant diverged). path, plan, gains, state: as
    `plan_tick` and `control_tick` take them; plant: `PlantArrays` (`plant_tick`). Without
    ``keep`` nothing is recorded: each tick's metrics are accumulated in place into ``acc``
    (`MetricArrays`, `tick_metrics`) from the very values the recorder would have held, so the
    metrics are bit-identical and a sweep moves no time series through memory. On the ideal
    plant (model (1) exactly) the block runs variant by variant instead: `sweep_block` without
    time series, `record_block` with them; `formctl.loop.fused` picks the kernel (each is a
    cached library of its own, and loading only the one a command needs saves it 20–50 ms).
    Releases the GIL: threads may run blocks of different batches at once."""
    B, N = true.shape[0], true.shape[1]
    theta, diverged, u, fpsi, psiref = (
        state.theta,
        state.diverged,
        state.u,
        state.fpsi,
        state.psiref,
    )
    psi_rate = state.psi_rate
    for j in range(ticks):
        t = (k0 + j) * dt
        lx = meas[:, 0, 0].copy()
        ly = meas[:, 0, 1].copy()
        plan_tick(path, plan, t, lx, ly, ref)
        control_tick(meas, ref, dt, t, gains, state)
        if not keep:
            for b in range(B):
                acc.live[b] = not diverged[b]
                for n in range(N):
                    acc.mv[b, n], acc.mw[b, n] = period_m(mv, mw, j, didx[b], n)
            tick_metrics(
                k0 + j, t, t >= acc.settle - 1e-9, true[:, :, 0], true[:, :, 1], ref[REF_X],
                ref[REF_Y], theta[:, :, 0], theta[:, :, 1], acc.mv, acc.mw, acc.live,
                acc.spacing, acc.crit, path, acc.places, acc.place, acc.peak, acc.sumsq, acc.count,
                acc.last_violation, acc.form, acc.path,
            )  # fmt: skip
        if keep:
            rec_t[j] = t
            for b in range(B):
                alive[j, b] = not diverged[b]
                record_variant(
                    rec, j, b, true, ref, psiref, u, theta, fpsi, psi_rate, mv, mw, didx[b]
                )
        plant_tick(
            k0 + j, u, true, meas, mv[j], mw[j], didx, h, (k0 + j + 1) % sense_every == 0,
            noise[j], seed_index, noise_std, plant, j,
        )  # fmt: skip
        done = True
        for b in range(B):
            if not diverged[b]:
                done = False
        if done:
            return j + 1
    return ticks


light_cache_loads(globals())
