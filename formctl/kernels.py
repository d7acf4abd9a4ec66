"""Compiled per-robot equations, one section per node of the paper's loop: angles and
trigonometry, path lookup, planning, disturbance m(t), differentiator, controller (6)+(12),
kinematics (1) and saturation, metrics, the fused simulator block, and the sweep block as
structure of arrays.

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
from numba.core.compiler import CompilerBase, DefaultPassBuilder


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
# and three more of the structure-of-arrays plan (`_soa_plan`): the path's curvature and the
# cos and sin of its heading at REF_S, which the lane distances start from (`_soa_metrics`)
REF_K, REF_C, REF_SN = range(7, 10)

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


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def wrap(a: float) -> float:
    """Angle wrapped to [−π, π] [rad] (times 1/2π rather than divided by 2π: a division is on the
    tick's critical path twice a robot)."""
    return a - _TWO_PI * np.rint(a * _INV_TWO_PI)


#: [rad] the largest |z| `half_turn` takes its series for (beyond it: `sincos`)
SMALL_TURN = 0.05


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def half_turn(z):
    """(cos z, sin z) for the small angles of one tick; series exact to 1e-12 for |z| ≤ 0.05."""
    if abs(z) > SMALL_TURN:
        s, c = sincos(z)
        return c, s
    return small_turn(z)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def small_turn(z):
    """`half_turn`'s series alone, for a z the caller knows is not beyond `SMALL_TURN` (NaN
    included, which `half_turn` also takes through the series): a loop whose every angle is
    small costs no `sincos` (`_soa_control`, `_soa_integrate`)."""
    z2 = z * z
    return 1.0 - z2 * (0.5 - z2 / 24.0), z * (1.0 - z2 * (1.0 / 6.0 - z2 / 120.0))


# ==============================================================================================
# Trigonometry: sin, cos and atan2 as polynomials
#
# The compiled loops take their sines, cosines and directions from these functions rather than
# from the C library: straight-line arithmetic with no call and no branch, which the compiler
# vectorises across variants (a libm call per lane stops it: this CPU's compiler has no vector
# maths library), and whose results are the same bits on every platform and libm version. IEEE
# semantics throughout (no fast-math): NaN and ±inf propagate, which divergence detection needs.
#
# sin, cos: the argument is reduced to r = x − k·π/2, |r| ≤ π/4, by Cody–Waite subtraction with
# π/2 split in three parts (`_PIO2_1` and `_PIO2_2` carry 33 bits each, so k·_PIO2_1 and
# k·_PIO2_2 are exact for |k| < 2²⁰: |x| ≲ 1.6e6 rad), then fdlibm's minimax polynomials on
# [−π/4, π/4] (sin degree 13, cos degree 14, polynomial error below 2⁻⁵⁸), and the quadrant
# k mod 4 picks and signs the result. atan2: the ratio min/max of |y|, |x| (≤ 1), above tan π/8
# turned into (min − max)/(min + max) with π/4 added back (one division either way), fdlibm's
# atan polynomial (degree 23, error below 2⁻⁵⁶ on |t| ≤ 7/16), then the octant. The measured
# error against libm (tests/test_trig.py, dense grids and the edge cases): sin, cos and atan2
# within 2 units in the last place of the result (1.1e-16 absolute for sin and cos, 4.4e-16 for
# atan2 in [−π, π]: `TRIG_ULP`). Beyond |x| = `TRIG_RANGE` (1e6 rad, where k·π/2 is still
# subtracted exactly) sin and cos are NaN rather than a wrong value: the loop's angles are
# headings of at most a few thousand radians, and a run whose heading grows beyond that has
# diverged. ±inf and NaN give NaN as libm does; atan2's edge cases (signed zeros, ±inf) are
# C99's.
# ==============================================================================================

#: [rad] the largest |x| of `sincos`: within it k·π/2 is subtracted exactly; beyond it, NaN
TRIG_RANGE = 1.0e6
#: the measured bounds of `sincos` and `arctan2` against libm, in units of the last place of the
#: result (tests/test_trig.py holds them on dense grids up to `TRIG_RANGE`)
TRIG_ULP = 2.0
_TWO_OVER_PI = 2.0 / math.pi
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of π/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_3 = 2.02226624879595063154e-21  # the rest: π/2 − _PIO2_1 − _PIO2_2
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11
_AT = (
    3.33333333333329318027e-01,
    -1.99999999998764832476e-01,
    1.42857142725034663711e-01,
    -1.11111104054623557880e-01,
    9.09088713343650656196e-02,
    -7.69187620504482999495e-02,
    6.66107313738753120669e-02,
    -5.83357013379057348645e-02,
    4.97687799461593236017e-02,
    -3.65315727442169155270e-02,
    1.62858201153657823623e-02,
)
_TAN_PI_8 = 0.41421356237309503  # tan(π/8)
_PIO4_HI = 7.85398163397448278999e-01  # π/4 = _PIO4_HI + _PIO4_LO
_PIO4_LO = 3.06161699786838301793e-17
_PIO2_HI = 1.57079632679489655800e00
_PIO2_LO = 6.12323399573676603587e-17
_PI_HI = 3.14159265358979311600e00
_PI_LO = 1.22464679914735317720e-16


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def sincos(x):
    """(sin x, cos x) [x in rad] by one shared range reduction and two polynomials (the
    section's header gives the method and error). Branch-free: vectorises."""
    k = np.rint(x * _TWO_OVER_PI) + 0.0  # + 0.0: k = +0 for x = −0, so that r = −0 there
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    if not abs(x) <= TRIG_RANGE:  # beyond the exact reduction (and ±inf): NaN, not a wrong value
        r = math.nan
    z = r * r
    s = r + (z * r) * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    if r == 0.0:  # sin(−0) = −0 (the sum above gives +0)
        s = r
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (
        ((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    )
    q = k - 4.0 * np.floor(0.25 * k)  # the quadrant k mod 4, in floats (NaN for NaN)
    odd = q == 1.0 or q == 3.0
    sv = c if odd else s
    cv = s if odd else c
    if q >= 2.0:
        sv = -sv
    if q == 1.0 or q == 2.0:
        cv = -cv
    return sv, cv


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def arctan2(y, x):
    """The direction of (x, y) in [−π, π] [rad], as C's atan2 (the section's header gives the
    method, the error and the edge cases). Branch-free: vectorises."""
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    mx = ay if swap else ax
    mn = ax if swap else ay
    same = mn == mx  # |y| = |x|: π/4 exactly (also both infinite), or both zero
    big = mn > _TAN_PI_8 * mx or same
    num = mn - mx if big else mn
    den = mn + mx if big else mx
    if mx == 0.0:
        den = 1.0
    t = num / den
    if same or mx == math.inf:  # exact cases (t = 0; finite over infinite is 0)
        t = 0.0
    z = t * t
    w = z * z
    s1 = z * (_AT[0] + w * (_AT[2] + w * (_AT[4] + w * (_AT[6] + w * (_AT[8] + w * _AT[10])))))
    s2 = w * (_AT[1] + w * (_AT[3] + w * (_AT[5] + w * (_AT[7] + w * _AT[9]))))
    hi = _PIO4_HI if big and mx != 0.0 else 0.0
    lo = _PIO4_LO if big and mx != 0.0 else 0.0
    if mx == math.inf and not same:  # finite over infinite: 0 (or π/2 once swapped)
        hi = 0.0
        lo = 0.0
    a = hi - ((t * (s1 + s2) - lo) - t)  # atan(mn / mx) in [0, π/4]
    if swap:
        a = (_PIO2_HI - a) + _PIO2_LO
    if math.copysign(1.0, x) < 0.0:
        a = (_PI_HI - a) + _PI_LO
    a = math.copysign(a, y)
    if x != x or y != y:
        a = x + y
    return a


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
    u = u if u >= 0.0 else 0.0  # NaN too: any sample is as good, and the index stays in the table
    u = m - 2.0 if u > m - 2.0 else u
    i = np.int64(u)  # u ≥ 0: signed conversions are single instructions, unsigned ones are not
    w = u - i
    j = np.uint64(row) + np.uint64(i)  # unsigned: no test for a negative index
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


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def body_rate(px, py, ppsi, x, y, psi, c, s, dt):
    """Backward difference of two poses in the robot's frame: (forward speed [m/s], heading
    rate [rad/s]) = fᵀ(ψ_mid)·Δx/dt, ψ_mid the mean heading of the step (an arc's chord).
    c, s: cos ψ and sin ψ of the newer pose (the direction of ψ_mid is rotated from them)."""
    dpsi = wrap(psi - ppsi)
    ch, sh = half_turn(0.5 * dpsi)
    return body_rate_turned(px, py, x, y, c, s, dpsi, ch, sh, dt)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def body_rate_turned(px, py, x, y, c, s, dpsi, ch, sh, dt):
    """`body_rate` from the heading step dpsi [rad] and (cos, sin) of its half (ch, sh)."""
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
                sq, cq = sincos(q[2])
                rv, rw = body_rate(p[0], p[1], p[2], q[0], q[1], q[2], cq, sq, dt)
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
        sp, cp = sincos(psi)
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
            psi_ref = arctan2(Fy, Fx)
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


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def saturation(v, om, half_axle, lim):
    """Curvature-preserving saturation: the factor k in (0, 1] by which (v [m/s], ω [rad/s])
    are scaled so that the faster wheel, at body speed |v| + |ω|·half_axle [m/s], runs at most
    at lim [m/s]. Twin of `formctl.kinematics.saturation_scale` (wheel steps/s)."""
    peak = abs(v) + abs(om) * half_axle
    if peak > lim:
        return lim / peak
    return 1.0


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def arc(x, y, psi, c, s, v, w, h):
    """Model (1) over h [s] with the effective velocities v [m/s], ω = w [rad/s] held: the exact
    arc, its chord v·h·sin(ωh/2)/(ωh/2) in the direction ψ + ωh/2. The heading's (cos, sin) =
    (c, s) is carried along and rotated, so consecutive arcs cost no trigonometry.
    Returns (x, y, psi, c, s) after the arc."""
    half = 0.5 * h * w
    ch, sh = half_turn(half)
    return arc_turned(x, y, psi, c, s, v, half, ch, sh, h)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def arc_turned(x, y, psi, c, s, v, half, ch, sh, h):
    """`arc` from half the turn, half = ωh/2 [rad], and its (cos, sin) (ch, sh)."""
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
        sp, cp = sincos(p)
        nx, ny, np_, _, _ = arc(x[i], y[i], p, cp, sp, v[i], w[i], h)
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
        s, c = sincos(psi)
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
            s, c = sincos(psi)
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
        s, d = lane_step(px, py, s, left, x - left * sn, y + left * c, k, c, sn)
    return abs(d)


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def lane_step(px, py, s, left, qx, qy, k, c, sn):
    """One Newton step of `lane_distance` from arc length s [m], given the lane's point (qx, qy)
    there, the path's curvature k and the cos c and sin sn of its heading: (the next s, the
    signed distance d [m] of (px, py) from the lane at s)."""
    along = (px - qx) * c + (py - qy) * sn
    d = -(px - qx) * sn + (py - qy) * c
    return s + along / max(1.0 - k * (left + d), 0.2), d


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def lane_distance_from(table, delta, before, inv_ds, m, row, px, py, s, left, qx, qy, k, c, sn):
    """`lane_distance` whose first lookup, at s, the caller already made (`lane_step`'s qx, qy,
    k, c, sn): the same steps, so the same bits, with one lookup fewer."""
    s, d = lane_step(px, py, s, left, qx, qy, k, c, sn)
    x, y, _, k, c, sn = lookup(table, delta, before, inv_ds, m, row, s)
    s, d = lane_step(px, py, s, left, x - left * sn, y + left * c, k, c, sn)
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


# ==============================================================================================
# The sweep block as structure of arrays (`formctl.loop.fused`)
#
# `sweep_block`'s maths lane by lane across variants: every quantity is a contiguous row of B
# variants ((N, B) per robot quantity, (B,) per variant), each step of the tick is a pass of its
# own over those rows with the variants innermost (`_soa_plan`, `_soa_control`, `_soa_metrics`,
# `_soa_integrate`, `_soa_measure`), and the passes call no C library function (the trigonometry
# is `sincos` and `arctan2`), index with unsigned integers and test no divisor (numpy's error
# model: every divisor here is nonzero, guarded or a period), so the compiler vectorises each
# pass over four variants at a time. Each variant's operations are those of `sweep_block`, in
# the same order, so the two give the same bits (tests/loop/test_soa.py). A variant that has
# diverged is computed along and its state kept as it was (every write is a select on
# ``active``), where `sweep_block` skips it; a block stops once every variant has diverged.
# `soa_supported` says which batches it takes: those without latency compensation
# (``predict``) and without sharp polylines; `formctl.loop.fused` runs the others on
# `sweep_block`.
# ==============================================================================================

#: The lanes of a batch (`soa_lanes` allocates them): the controller's and the metrics' state,
#: transposed from the (B, N, …) arrays of `ControlState` and `MetricArrays` at a block's start
#: and back at its end. Rows of (C, N, B) and (N, B) arrays, (B,) per variant.
Lanes = namedtuple(
    "Lanes",
    "true meas ref place theta prev prev_ok stages expd psi_rate u fpsi psiref fresh held hist "
    "A gain ff alpha theta_lim err2 half_axle lim_ms law ki rows prows fwd left mfwd mleft didx "
    "seeds noise_std peak sumsq form pathd mv mw sub dist work active bad lx ly st rate s0 wf wp "
    "px py live s_lead speed length s_place pspeed plength div div_at count lastv spacing crit",
)


def soa_lanes(B: int, N: int, order: int, R: int, S: int) -> Any:
    """`Lanes` for B variants of N robots, ``order`` filter stages, R rows of command
    history and S substeps of m a tick (zeros; `sweep_soa_block` fills them from the batch's
    state)."""

    def z(*shape: int, dtype: Any = np.float64) -> np.ndarray:
        return np.zeros(shape, dtype)

    u64, flag, i64 = np.uint64, np.bool_, np.int64
    return Lanes(
        true=z(3, N, B), meas=z(3, N, B), ref=z(10, N, B), place=z(10, N, B), theta=z(2, N, B),
        prev=z(3, N, B), prev_ok=z(N, B, dtype=flag), stages=z(3, max(order, 1), N, B),
        expd=z(2, N, B), psi_rate=z(N, B), u=z(2, N, B), fpsi=z(N, B), psiref=z(N, B),
        fresh=z(N, B, dtype=flag), held=z(N, B), hist=z(R, 2, N, B), A=z(9, B), gain=z(B),
        ff=z(B), alpha=z(B), theta_lim=z(2, B), err2=z(B), half_axle=z(N, B), lim_ms=z(N, B),
        law=z(B, dtype=i64), ki=z(B), rows=z(B, dtype=u64), prows=z(B, dtype=u64),
        fwd=z(N, B), left=z(N, B), mfwd=z(N, B), mleft=z(N, B), didx=z(B, dtype=u64),
        seeds=z(B, dtype=u64), noise_std=z(3, B), peak=z(6, N, B), sumsq=z(6, N, B),
        form=z(N, B), pathd=z(N, B), mv=z(N, B), mw=z(N, B), sub=z(2, S, N, B), dist=z(N, B),
        work=tuple(z(B) for _ in range(6)), active=z(B, dtype=flag), bad=z(B, dtype=flag),
        lx=z(B), ly=z(B), st=z(B), rate=z(B), s0=z(B), wf=z(B), wp=z(B), px=z(B), py=z(B),
        live=z(B, dtype=flag), s_lead=z(B), speed=z(B), length=z(B), s_place=z(B),
        pspeed=z(B), plength=z(B), div=z(B, dtype=flag), div_at=z(B), count=z(B, dtype=i64),
        lastv=z(B, dtype=i64), spacing=z(B), crit=z(B, 2),
    )  # fmt: skip


def soa_supported(gains: Any, path: Any) -> bool:
    """Whether `sweep_soa_block` computes this batch: no latency compensation in any variant
    and no sharp polyline among the paths (`knot_distance`)."""
    return not bool(np.any(gains.predict > 0.0)) and int(path.knot_ptr[-1]) == 0


#: unsigned loop counters for the passes: numba tests a signed index for being negative (to count
#: from the end), which makes the addresses opaque to the vectoriser
_U = np.uint64


class _DistinctArrays(CompilerBase):
    """numba's nopython pipeline with its ``noalias`` flag set: every array an `_SOA` pass is
    given is declared to share no memory with any other it is given (LLVM's ``noalias`` on
    each data pointer), so the compiler vectorises loops that touch many rows without a
    run-time overlap test between each pair (LLVM gives up beyond a handful of pairs:
    "unsafe dependent memory operations").

    Measured (column3 μ sweep, 256 points, the same run): with it and the passes' writes as
    selects on values loaded unconditionally, `sweep_soa_block` takes 80 against 108 ns per
    nominal robot-step, with the same bits. What it relies on: the jit option
    ``pipeline_class`` (documented) and the compiler flag ``noalias`` (numba's own, not a
    documented option, read by its lowering as of numba 0.68). A numba release that drops
    the flag makes this a plain pipeline: the same results, at the slower speed
    (tests/loop/test_soa.py checks the bits, not the speed). What it asks of the callers:
    the arrays of one call never overlap (`sweep_soa_block` passes distinct `Lanes` fields
    and distinct rows of them; tests/loop/test_soa.py holds the fields disjoint)."""

    def define_pipelines(self) -> list[Any]:
        self.state.flags.noalias = True
        return [DefaultPassBuilder.define_nopython_pipeline(self.state)]


#: the passes' options: numpy's error model (no test of each divisor, a branch that stops the
#: vectoriser; every divisor of the passes is nonzero or its quotient unused), no reference
#: counting (they allocate nothing), the GIL released, their arrays distinct (`_DistinctArrays`)
_SOA: dict[str, Any] = {
    "pipeline_class": _DistinctArrays,
    "cache": _CACHE,
    "fastmath": _FAST,
    "error_model": "numpy",
    "nogil": True,
    "_nrt": False,
}


@njit(**_SOA)
def _soa_plan(table, delta, before, inv_ds, m, rows, speed, length, forward, left, s_leader,
              t, lx, ly, active, st_, rate_, ref):  # fmt: skip
    """`plan_variant` for every variant: the leader's progress s_leader (B,) from its
    position (lx, ly) (B,) (kept where not ``active``), then the references ref (10, N, B);
    st_, rate_ (B,) scratch. forward, left: (N, B)."""
    B = s_leader.shape[0]
    N = forward.shape[0]
    for b in range(_U(B)):
        x, y, _, _, c, sn = lookup(table, delta, before, inv_ds, m, rows[b], s_leader[b])
        s = s_leader[b] + ((lx[b] - x) * c + (ly[b] - y) * sn)
        kept = s_leader[b]
        s_leader[b] = s if active[b] else kept
        st = speed[b] * t
        rate = speed[b]
        if st >= length[b]:
            st = length[b]
            rate = 0.0
        st_[b] = st
        rate_[b] = rate
    for n in range(_U(N)):
        for b in range(_U(B)):
            s = (st_[b] if n == 0 else s_leader[b]) + forward[n, b]
            x, y, h, k, c, sn = lookup(table, delta, before, inv_ds, m, rows[b], s)
            lf = left[n, b]
            lane = rate_[b] * (1.0 - k * lf)
            ref[REF_X, n, b] = x - lf * sn
            ref[REF_Y, n, b] = y + lf * c
            ref[REF_VX, n, b] = lane * c
            ref[REF_VY, n, b] = lane * sn
            ref[REF_HEADING, n, b] = h
            ref[REF_RATE, n, b] = k * rate_[b]
            ref[REF_S, n, b] = s
            ref[REF_K, n, b] = k
            ref[REF_C, n, b] = c
            ref[REF_SN, n, b] = sn


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def _soa_rates(meas, prev, expd, dt, n, b, small, work):
    """Lane b of robot n: (sin ψ, cos ψ) of its measured heading and its body rates' errors
    fᵀ(F − ẋ̂) = m − Θ before filtering into the rows of ``work`` (`_soa_control`), the half
    heading step's turn by its series where ``small`` (a constant: the loop holds no branch)."""
    psi = meas[2, n, b]
    sp, cp = sincos(psi)
    dpsi = wrap(psi - prev[2][n, b])
    if small:
        ch, sh = small_turn(0.5 * dpsi)
    else:
        ch, sh = half_turn(0.5 * dpsi)
    wv, ww = body_rate_turned(prev[0][n, b], prev[1][n, b], meas[0, n, b], meas[1, n, b], cp,
                              sp, dpsi, ch, sh, dt)  # fmt: skip
    work[0][b] = sp
    work[1][b] = cp
    work[2][b] = expd[0][n, b] - wv
    work[3][b] = expd[1][n, b] - ww
    work[4][b] = ww


@njit(**_SOA)
def _soa_control(meas, ref, dt, t, A, gain, ff, alpha, order, theta_lim, err2, half_axle,
                 lim_ms, law, ki, theta, prev, prev_ok, stages, expd, psi_rate, u, fpsi, psiref,
                 fresh, held, hist, diverged, diverged_at, active, bad, work):  # fmt: skip
    """`control_variant` for every variant (without latency compensation): the law (6) with
    the tuning law (12) or integral action. Lanes of `Lanes`; the written ones of several
    rows are passed row by row (theta, prev, stages, expd, u: tuples of their rows; hist:
    this tick's two rows), so that the compiler sees rows that cannot overlap; bad (B,) and
    work (six (B,) arrays) scratch. Robot by robot, each step a loop over the variants (the
    filter's stages too)."""
    N, B = meas.shape[1], meas.shape[2]
    sp_, cp_, dv_, dw_, rw_ = work[0], work[1], work[2], work[3], work[4]
    for b in range(_U(B)):
        bad[b] = False
    for n in range(_U(N)):
        large = 0  # lanes whose half heading step is beyond the series of `half_turn`
        for b in range(_U(B)):
            dpsi = wrap(meas[2, n, b] - prev[2][n, b])
            large += abs(0.5 * dpsi) > SMALL_TURN
        if large == 0:  # one loop or the other: each is straight-line code
            for b in range(_U(B)):
                _soa_rates(meas, prev, expd, dt, n, b, True, work)
        else:
            for b in range(_U(B)):
                _soa_rates(meas, prev, expd, dt, n, b, False, work)
        for i in range(_U(order)):
            for b in range(_U(B)):
                upd = prev_ok[n, b] & fresh[n, b] & active[b]
                a = alpha[b]
                s0 = stages[0][i, n, b]
                s1 = stages[1][i, n, b]
                s2 = stages[2][i, n, b]
                dv = s0 + a * (dv_[b] - s0)
                dw = s1 + a * (dw_[b] - s1)
                rw = s2 + a * (rw_[b] - s2)
                stages[0][i, n, b] = dv if upd else s0
                stages[1][i, n, b] = dw if upd else s1
                stages[2][i, n, b] = rw if upd else s2
                dv_[b] = dv
                dw_[b] = dw
                rw_[b] = rw
        for b in range(_U(B)):
            act = active[b]
            x = meas[0, n, b]
            y = meas[1, n, b]
            psi = meas[2, n, b]
            sp = sp_[b]
            cp = cp_[b]
            upd = prev_ok[n, b] & fresh[n, b] & act
            g = gain[b] * dt
            th0 = theta[0][n, b]
            th1 = theta[1][n, b]
            kept = psi_rate[n, b]
            psi_rate[n, b] = rw_[b] if upd else kept
            if upd:
                th0 = th0 + g * dv_[b]
                th1 = th1 + g * dw_[b]
            kept = prev[0][n, b]
            prev[0][n, b] = x if act else kept
            kept = prev[1][n, b]
            prev[1][n, b] = y if act else kept
            kept = prev[2][n, b]
            prev[2][n, b] = psi if act else kept
            kept = prev_ok[n, b]
            prev_ok[n, b] = fresh[n, b] if act else kept
            ex = ref[REF_X, n, b] - x
            ey = ref[REF_Y, n, b] - y
            vx = ref[REF_VX, n, b]
            vy = ref[REF_VY, n, b]
            kappa_rate = ref[REF_RATE, n, b]
            f = ff[b]
            Fx = vx * f + A[0, b] * ex + A[1, b] * ey
            Fy = vy * f + A[3, b] * ex + A[4, b] * ey
            F2 = Fx * Fx + Fy * Fy
            steer = (f > 0.0) & (F2 > 1e-6)
            direction = arctan2(Fy, Fx)
            psi_ref = direction if steer else ref[REF_HEADING, n, b]
            epsi = wrap(psi_ref - psi)
            Gx = Fx + A[2, b] * epsi
            Gy = Fy + A[5, b] * epsi
            fg = cp * Gx + sp * Gy
            evx = vx - fg * cp
            evy = vy - fg * sp
            dFx = -kappa_rate * vy + A[0, b] * evx + A[1, b] * evy
            dFy = kappa_rate * vx + A[3, b] * evx + A[4, b] * evy
            turning = (Fx * dFy - Fy * dFx) / F2
            rate_ff = turning if steer else kappa_rate * f
            Fpsi = rate_ff + A[6, b] * ex + A[7, b] * ey + A[8, b] * epsi
            if (law[b] == LAW_INTEGRAL) & fresh[n, b] & (held[n, b] == 0.0):
                gi = ki[b] * dt
                th0 = th0 + gi * (cp * ex + sp * ey)  # the along-track error [m]
                th1 = th1 + gi * epsi
            v = cp * Gx + sp * Gy + th0
            om = Fpsi + th1
            k = saturation(v, om, half_axle[n, b], lim_ms[n, b])
            kept = theta[0][n, b]
            theta[0][n, b] = th0 if act else kept
            kept = theta[1][n, b]
            theta[1][n, b] = th1 if act else kept
            h = 1.0 if k < 1.0 else 0.0
            kept = held[n, b]
            held[n, b] = h if act else kept
            kept = u[0][n, b]
            u[0][n, b] = v * k if act else kept
            kept = u[1][n, b]
            u[1][n, b] = om * k if act else kept
            kept = fpsi[n, b]
            fpsi[n, b] = Fpsi if act else kept
            kept = psiref[n, b]
            psiref[n, b] = psi_ref if act else kept
            ok = (
                (abs(th0) <= theta_lim[0, b])
                & (abs(th1) <= theta_lim[1, b])
                & (ex * ex + ey * ey <= err2[b])
                & math.isfinite(v)
                & math.isfinite(om)
            )
            bad[b] = bad[b] | (not ok)
    for b in range(_U(B)):
        if bad[b] and not diverged[b] and active[b]:
            diverged[b] = True
            diverged_at[b] = t
    for n in range(_U(N)):
        for b in range(_U(B)):
            act = active[b]
            stop = act & diverged[b]
            u0 = 0.0 if stop else u[0][n, b]
            u1 = 0.0 if stop else u[1][n, b]
            u[0][n, b] = u0
            u[1][n, b] = u1
            kept = expd[0][n, b]
            expd[0][n, b] = u0 - theta[0][n, b] if act else kept
            kept = expd[1][n, b]
            expd[1][n, b] = u1 - theta[1][n, b] if act else kept
            kept = hist[0][n, b]
            hist[0][n, b] = u0 if act else kept
            kept = hist[1][n, b]
            hist[1][n, b] = u1 if act else kept


@njit(**_SOA)
def _soa_period(mv, mw, j, didx, live, diverged, active, pmv, pmw, sub, work):
    """Tick j's m (mv, mw (T, S, U, N), variant b seeing row didx[b]) into sub (2, S, N, B)
    substep by substep, and over the period (`period_m`, summed in the same order) into pmv,
    pmw (N, B) where ``active``; live (B,) = not diverged; work two (B,) arrays scratch."""
    S, N = mv.shape[1], mv.shape[3]
    B = didx.shape[0]
    sv, sw = work[0], work[1]
    for b in range(_U(B)):
        kept = live[b]
        live[b] = (not diverged[b]) if active[b] else kept
    for n in range(_U(N)):
        for b in range(_U(B)):
            sv[b] = 0.0
            sw[b] = 0.0
        for i in range(_U(S)):
            for b in range(_U(B)):
                d = didx[b]
                a = mv[j, i, d, n]
                c = mw[j, i, d, n]
                sub[0, i, n, b] = a
                sub[1, i, n, b] = c
                sv[b] += a
                sw[b] += c
        for b in range(_U(B)):
            act = active[b]
            kept_v = pmv[n, b]
            kept_w = pmw[n, b]
            pmv[n, b] = sv[b] / S if act else kept_v
            pmw[n, b] = sw[b] / S if act else kept_w


@njit(**_SOA)
def _soa_place(k, table, delta, before, inv_ds, m, rows, s_leader, true, live, active, lx, ly):
    """The first half of `place_robots` for every variant: the metric's leader progress
    s_leader (B,) started at tick 0, and the leader position (lx, ly) (B,) its Newton step
    takes (the foot of the progress where the variant is not live)."""
    B = s_leader.shape[0]
    if k == 0:
        for b in range(_U(B)):
            if active[b]:
                s_leader[b] = 0.0
                x0 = true[0, 0, b]
                y0 = true[1, 0, b]
                if math.isfinite(x0) and math.isfinite(y0):
                    for _ in range(4):
                        x, y, _, _, c, sn = lookup(
                            table, delta, before, inv_ds, m, rows[b], s_leader[b]
                        )
                        s_leader[b] += (x0 - x) * c + (y0 - y) * sn
    for b in range(_U(B)):
        px = true[0, 0, b]
        py = true[1, 0, b]
        x, y, _, _, _, _ = lookup(table, delta, before, inv_ds, m, rows[b], s_leader[b])
        keep = live[b] & math.isfinite(px) & math.isfinite(py)
        lx[b] = px if keep else x
        ly[b] = py if keep else y


@njit(**_SOA)
def _soa_catch_up(s_leader, before, active, catch):
    """Which variants' metric progress moved by more than `CATCH_UP` (`place_robots`) into
    catch (B,), their ``before`` set to it; whether any did."""
    any_ = False
    for b in range(s_leader.shape[0]):
        c = active[b] & (abs(s_leader[b] - before[b]) > CATCH_UP)
        catch[b] = c
        if c:
            before[b] = s_leader[b]
            any_ = True
    return any_


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def _soa_add(peak, sumsq, v, n, live):
    """One metric's values v (B,) of robot n into its peak and sum of squares (N, B) where
    the variant is ``live`` (the caller adds only ticks that count)."""
    for b in range(_U(v.shape[0])):
        counted = live[b]
        x = v[b]
        p = peak[n, b]
        peak[n, b] = x if counted & (x > p) else p
        s = sumsq[n, b]
        sumsq[n, b] = s + x * x if counted else s


@njit(**_SOA)
def _soa_metrics(k, counted_tick, true, ref, theta, pmv, pmw, live, active, spacing, crit, table,
                 delta, before, inv_ds, m, rows, s_leader, forward, left, place, peak, sumsq,
                 count, last_violation, form, pathd, s0, px, py, wf, wp, dist, vals):  # fmt: skip
    """`metrics_variant` for every variant, after `_soa_place` and the placing `_soa_plan`:
    rows of `Lanes` (peak, sumsq: tuples of their six rows); s0, px, py, wf, wp (B,), dist
    (N, B), vals (six (B,) arrays) scratch. The lane distances (path lookups, which do not
    vectorise) first, each from the lookup its place was computed with (the leader's here, a
    follower's in the placing plan: `lane_distance_from`), then robot by robot each quantity
    in a loop over the variants of its own (few arrays a loop: the compiler checks each pair it
    writes and reads for overlap)."""
    N, B = true.shape[1], true.shape[2]
    v0, v1, v2, v3, v4, v5 = vals
    for b in range(_U(B)):
        s = s_leader[b] + forward[0, b]
        lx, ly, _, k0, c0, sn0 = lookup(table, delta, before, inv_ds, m, rows[b], s)
        s0[b] = s
        px[b] = lx - left[0, b] * sn0
        py[b] = ly + left[0, b] * c0
        v0[b] = k0  # the leader's lookup, for its lane distance below (vals are scratch)
        v1[b] = c0
        v2[b] = sn0
        wf[b] = 0.0
        wp[b] = 0.0
        kept = count[b]
        count[b] = kept + 1 if live[b] & counted_tick else kept
    for b in range(_U(B)):  # the leader's lane point is its place (px, py) of the loop above
        dist[0, b] = lane_distance_from(table, delta, before, inv_ds, m, rows[b], true[0, 0, b],
                                        true[1, 0, b], s0[b], left[0, b], px[b], py[b], v0[b],
                                        v1[b], v2[b])  # fmt: skip
    for n in range(_U(1), _U(N)):  # a follower's: its place, where the placing plan looked up
        for b in range(_U(B)):
            dist[n, b] = lane_distance_from(
                table, delta, before, inv_ds, m, rows[b], true[0, n, b], true[1, n, b],
                place[REF_S, n, b], left[n, b], place[REF_X, n, b], place[REF_Y, n, b],
                place[REF_K, n, b], place[REF_C, n, b], place[REF_SN, n, b],
            )  # fmt: skip
    for n in range(_U(N)):
        for b in range(_U(B)):
            e = norm(true[0, n, b] - place[REF_X, n, b], true[1, n, b] - place[REF_Y, n, b])
            d = dist[n, b]
            v0[b] = e
            v1[b] = d
            kept = form[n, b]
            form[n, b] = e if active[b] else kept
            kept = pathd[n, b]
            pathd[n, b] = d if active[b] else kept
        for b in range(_U(B)):
            if n > 0 or N == 1:
                worst = wf[b]
                e = v0[b]
                wf[b] = e if e > worst else worst  # max(wf, e), without its call
            worst = wp[b]
            d = v1[b]
            wp[b] = d if d > worst else worst
        for b in range(_U(B)):
            r_v = abs(theta[0, n, b] - pmv[n, b])
            r_w = abs(theta[1, n, b] - pmw[n, b])
            if not math.isfinite(r_v):  # m unknown (real robots)
                r_v = 0.0
                r_w = 0.0
            ctl = norm(true[0, n, b] - ref[REF_X, n, b], true[1, n, b] - ref[REF_Y, n, b])
            if not math.isfinite(ctl):
                ctl = 0.0
            v2[b] = r_v
            v3[b] = r_w
            v5[b] = ctl
        if n > 0:
            for b in range(_U(B)):
                x = true[0, n, b]
                y = true[1, n, b]
                sx = place[REF_X, n, b]
                sy = place[REF_Y, n, b]
                actual = norm(x - true[0, n - _U(1), b], y - true[1, n - _U(1), b])
                want = norm(sx - px[b], sy - py[b])
                v4[b] = abs(actual - want)
                px[b] = sx
                py[b] = sy
        else:
            for b in range(_U(B)):
                v4[b] = 0.0
        if counted_tick:  # before the settling time nothing is added
            _soa_add(peak[0], sumsq[0], v0, n, live)
            _soa_add(peak[1], sumsq[1], v1, n, live)
            _soa_add(peak[2], sumsq[2], v2, n, live)
            _soa_add(peak[3], sumsq[3], v3, n, live)
            _soa_add(peak[4], sumsq[4], v4, n, live)
            _soa_add(peak[5], sumsq[5], v5, n, live)
    for b in range(_U(B)):
        over = (100.0 * wf[b] / spacing[b] > crit[b, 0]) | (wp[b] > crit[b, 1])
        kept = last_violation[b]
        last_violation[b] = k if live[b] & over else kept


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def _soa_arc(u, sub, h, n, i, b, small, work):
    """Lane b of robot n over substep i: `arc` on the pose carried in the rows of ``work``
    (`_soa_integrate`), its half turn by the series where ``small`` (a constant)."""
    half = 0.5 * h * (u[1, n, b] - sub[1, i, n, b])
    if small:
        ch, sh = small_turn(half)
    else:
        ch, sh = half_turn(half)
    x, y, psi, c, s = arc_turned(work[0][b], work[1][b], work[2][b], work[3][b], work[4][b],
                                 u[0, n, b] - sub[0, i, n, b], half, ch, sh, h)  # fmt: skip
    work[0][b] = x
    work[1][b] = y
    work[2][b] = psi
    work[3][b] = c
    work[4][b] = s


@njit(**_SOA)
def _soa_integrate(rows, u, sub, h, active, work):
    """`integrate_variant` for every variant: model (1) over one period with m held on each
    substep (sub (2, S, N, B), `_soa_period`), true (3, N, B) (written through its rows, the
    tuple ``rows``) kept where not ``active``;
    work six (B,) arrays scratch."""
    tx, ty, tpsi = rows
    S, N, B = sub.shape[1], tx.shape[0], tx.shape[1]
    x_, y_, psi_, c_, s_ = work[0], work[1], work[2], work[3], work[4]
    for n in range(_U(N)):
        for b in range(_U(B)):
            psi = tpsi[n, b]
            s, c = sincos(psi)
            x_[b] = tx[n, b]
            y_[b] = ty[n, b]
            psi_[b] = psi
            c_[b] = c
            s_[b] = s
        for i in range(_U(S)):
            large = 0  # lanes whose half turn is beyond the series of `half_turn`
            for b in range(_U(B)):
                large += abs(0.5 * h * (u[1, n, b] - sub[1, i, n, b])) > SMALL_TURN
            if large == 0:  # one loop or the other: each is straight-line code
                for b in range(_U(B)):
                    _soa_arc(u, sub, h, n, i, b, True, work)
            else:
                for b in range(_U(B)):
                    _soa_arc(u, sub, h, n, i, b, False, work)
        for b in range(_U(B)):
            act = active[b]
            kept = tx[n, b]
            tx[n, b] = x_[b] if act else kept
            kept = ty[n, b]
            ty[n, b] = y_[b] if act else kept
            kept = tpsi[n, b]
            tpsi[n, b] = psi_[b] if act else kept


@njit(**_SOA)
def _soa_measure(true, meas, noise, j, seeds, noise_std, active):
    """The measurement after the step: meas = true + noise_std·noise[j] (3, N, B), where
    ``active``."""
    N, B = true.shape[1], true.shape[2]
    for c in range(3):
        for n in range(_U(N)):
            for b in range(_U(B)):
                v = true[c, n, b] + noise_std[c, b] * noise[j, seeds[b], n, c]
                kept = meas[c, n, b]
                meas[c, n, b] = v if active[b] else kept


@njit(cache=_CACHE, fastmath=_FAST, inline="always")
def _rows6(a):
    """The six rows of a (6, N, B) array, as a tuple."""
    return (a[0], a[1], a[2], a[3], a[4], a[5])


@njit(cache=_CACHE, fastmath=_FAST, nogil=True, **_NO_REFCOUNTS)
def sweep_soa_block(
    k0, ticks, dt, h, sense_every, mv, mw, didx, noise, seed_index, noise_std, true, meas, path,
    plan, ref, gains, state, acc, L, lanes,
):  # fmt: skip
    """`sweep_block` computed as structure of arrays (the section's header): the same
    arguments and results, L the `Lanes` (`soa_lanes`) of the variants ``lanes`` (A,) — those
    not diverged at the block's start, lane a holding variant lanes[a]: their state is copied
    into the lanes at the start and back at the end, and a variant that diverged in an earlier
    block costs nothing. ``ref`` is not written (the references live in L.ref). Returns the
    ticks done, as `sweep_block`."""
    B, N = lanes.shape[0], true.shape[1]  # B: the lanes
    th, diverged = state.theta, state.diverged
    R = state.hist.shape[0]
    order = gains.order
    for a in range(B):
        b = lanes[a]
        L.rows[a] = plan.rows[b]
        L.prows[a] = acc.places.rows[b]
        L.didx[a] = didx[b]
        L.seeds[a] = seed_index[b]
        L.active[a] = not diverged[b]
        L.live[a] = acc.live[b]
        L.div[a] = diverged[b]
        L.div_at[a] = state.diverged_at[b]
        L.s_lead[a] = plan.s_leader[b]
        L.speed[a] = plan.speed[b]
        L.length[a] = plan.length[b]
        L.s_place[a] = acc.places.s_leader[b]
        L.pspeed[a] = acc.places.speed[b]
        L.plength[a] = acc.places.length[b]
        L.count[a] = acc.count[b]
        L.lastv[a] = acc.last_violation[b]
        L.spacing[a] = acc.spacing[b]
        L.crit[a, 0] = acc.crit[b, 0]
        L.crit[a, 1] = acc.crit[b, 1]
        for c in range(3):
            L.noise_std[c, a] = noise_std[b, c]
            for r in range(3):
                L.A[3 * c + r, a] = gains.A[b, c, r]
        L.gain[a] = gains.gain[b]
        L.ff[a] = gains.ff[b]
        L.alpha[a] = gains.alpha[b]
        L.err2[a] = gains.err2[b]
        L.law[a] = gains.law[b]
        L.ki[a] = gains.ki[b]
        L.theta_lim[0, a] = gains.theta_lim[b, 0]
        L.theta_lim[1, a] = gains.theta_lim[b, 1]
        for n in range(N):
            L.fwd[n, a] = plan.forward[b, n]
            L.left[n, a] = plan.left[b, n]
            L.mfwd[n, a] = acc.places.forward[b, n]
            L.mleft[n, a] = acc.places.left[b, n]
            L.half_axle[n, a] = gains.half_axle[b, n]
            L.lim_ms[n, a] = gains.lim_ms[b, n]
            for c in range(3):
                L.true[c, n, a] = true[b, n, c]
                L.meas[c, n, a] = meas[b, n, c]
                L.prev[c, n, a] = state.prev[b, n, c]
            for c in range(2):
                L.theta[c, n, a] = th[b, n, c]
                L.expd[c, n, a] = state.expd[b, n, c]
                L.u[c, n, a] = state.u[b, n, c]
                for r in range(R):
                    L.hist[r, c, n, a] = state.hist[r, b, n, c]
            for q in range(3):
                for i in range(order):
                    L.stages[q, i, n, a] = state.stages[q, i, b, n]
            for q in range(6):
                L.peak[q, n, a] = acc.peak[q, b, n]
                L.sumsq[q, n, a] = acc.sumsq[q, b, n]
            L.prev_ok[n, a] = state.prev_ok[b, n]
            L.fresh[n, a] = state.fresh[b, n]
            L.held[n, a] = state.held[b, n]
            L.psi_rate[n, a] = state.psi_rate[b, n]
            L.fpsi[n, a] = state.fpsi[b, n]
            L.psiref[n, a] = state.psiref[b, n]
            L.form[n, a] = acc.form[b, n]
            L.pathd[n, a] = acc.path[b, n]
            L.mv[n, a] = acc.mv[b, n]
            L.mw[n, a] = acc.mw[b, n]
    T, D, bf, ids, m = path.table, path.delta, path.before, path.inv_ds, path.m
    tick0 = state.tick[0]
    done = 0
    alive = False
    for b in range(B):
        alive = alive or L.active[b]
    for j in range(ticks if alive else 0):
        k = k0 + j
        t = k * dt
        for b in range(B):
            L.lx[b] = L.meas[0, 0, b]
            L.ly[b] = L.meas[1, 0, b]
        _soa_plan(T, D, bf, ids, m, L.rows, L.speed, L.length, L.fwd, L.left, L.s_lead,
                  t, L.lx, L.ly, L.active, L.st, L.rate, L.ref)  # fmt: skip
        r = (tick0 + j) % R
        _soa_control(
            L.meas, L.ref, dt, t, L.A, L.gain, L.ff, L.alpha, order, L.theta_lim, L.err2,
            L.half_axle, L.lim_ms, L.law, L.ki, (L.theta[0], L.theta[1]),
            (L.prev[0], L.prev[1], L.prev[2]), L.prev_ok, (L.stages[0], L.stages[1], L.stages[2]),
            (L.expd[0], L.expd[1]), L.psi_rate, (L.u[0], L.u[1]), L.fpsi, L.psiref, L.fresh,
            L.held, (L.hist[r, 0], L.hist[r, 1]), L.div, L.div_at, L.active, L.bad,
            L.work,
        )  # fmt: skip
        _soa_period(mv, mw, j, L.didx, L.live, L.div, L.active, L.mv, L.mw, L.sub, L.work)
        _soa_place(k, T, D, bf, ids, m, L.prows, L.s_place, L.true, L.live, L.active,
                   L.lx, L.ly)  # fmt: skip
        for b in range(B):
            L.s0[b] = L.s_place[b]
        _soa_plan(T, D, bf, ids, m, L.prows, L.pspeed, L.plength, L.mfwd, L.mleft,
                  L.s_place, t, L.lx, L.ly, L.active, L.st, L.rate, L.place)  # fmt: skip
        for _ in range(3):
            if not _soa_catch_up(L.s_place, L.s0, L.active, L.bad):
                break
            _soa_plan(T, D, bf, ids, m, L.prows, L.pspeed, L.plength, L.mfwd,
                      L.mleft, L.s_place, t, L.lx, L.ly, L.bad, L.st, L.rate,
                      L.place)  # fmt: skip
        _soa_metrics(
            k, t >= acc.settle - 1e-9, L.true, L.ref, L.theta, L.mv, L.mw, L.live, L.active,
            L.spacing, L.crit, T, D, bf, ids, m, L.prows, L.s_place, L.mfwd, L.mleft,
            L.place, _rows6(L.peak), _rows6(L.sumsq), L.count, L.lastv, L.form, L.pathd, L.s0,
            L.px, L.py, L.wf, L.wp, L.dist, L.work,
        )  # fmt: skip
        _soa_integrate((L.true[0], L.true[1], L.true[2]), L.u, L.sub, h, L.active,
                       L.work)  # fmt: skip
        if (k + 1) % sense_every == 0:
            _soa_measure(L.true, L.meas, noise, j, L.seeds, L.noise_std, L.active)
        alive = False
        for b in range(B):
            L.active[b] = not L.div[b]
            alive = alive or L.active[b]
        done = j + 1
        if not alive:
            break
    for a in range(B):
        b = lanes[a]
        acc.live[b] = L.live[a]
        diverged[b] = L.div[a]
        state.diverged_at[b] = L.div_at[a]
        plan.s_leader[b] = L.s_lead[a]
        acc.places.s_leader[b] = L.s_place[a]
        acc.count[b] = L.count[a]
        acc.last_violation[b] = L.lastv[a]
        for n in range(N):
            for c in range(3):
                true[b, n, c] = L.true[c, n, a]
                meas[b, n, c] = L.meas[c, n, a]
                state.prev[b, n, c] = L.prev[c, n, a]
            for c in range(2):
                th[b, n, c] = L.theta[c, n, a]
                state.expd[b, n, c] = L.expd[c, n, a]
                state.u[b, n, c] = L.u[c, n, a]
                for r in range(R):
                    state.hist[r, b, n, c] = L.hist[r, c, n, a]
            for q in range(3):
                for i in range(order):
                    state.stages[q, i, b, n] = L.stages[q, i, n, a]
            for q in range(6):
                acc.peak[q, b, n] = L.peak[q, n, a]
                acc.sumsq[q, b, n] = L.sumsq[q, n, a]
            state.prev_ok[b, n] = L.prev_ok[n, a]
            state.held[b, n] = L.held[n, a]
            state.psi_rate[b, n] = L.psi_rate[n, a]
            state.fpsi[b, n] = L.fpsi[n, a]
            state.psiref[b, n] = L.psiref[n, a]
            acc.form[b, n] = L.form[n, a]
            acc.path[b, n] = L.pathd[n, a]
            acc.mv[b, n] = L.mv[n, a]
            acc.mw[b, n] = L.mw[n, a]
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
