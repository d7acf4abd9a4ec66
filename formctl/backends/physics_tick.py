"""Compiled arithmetic of one physics control period (`formctl.backends.physics`): the wheel
targets of every substep before MuJoCo steps, the poses from the free bodies after.

* `wheel_targets`: per substep j, (v, ω) − m_j (zero for a broken variant) through the e-puck's
  wheel commander — per-axis rate limit, curvature-keeping saturation, whole steps/s within the
  wheel limit — then the wheel speeds as velocity-actuator targets [rad/s] and the (v, ω) they
  realise through the nominal wheel geometry. The same operations in the same order as the
  numpy commander of the robot backend (`formctl.backends.epuck.wheels.WheelCommander`,
  `formctl.kinematics`), so the same bytes: tests/backends/test_physics_tick.py holds them equal
  on seeded random commands, saturated and rate-limited ones included.
* `poses`: (x, y, ψ) of each robot's free body from the quaternion [w, x, y, z], the heading
  continued from the last one (no jump of 2π), NaN for a broken variant; at a measurement the
  measured poses too, the true ones plus the seed's noise draw scaled per variant.

One pass over registers per robot, no allocation, no call into another module's compiled code
(numba's cache watches each file on its own; see `formctl.kernels`); compiled once like the
simulator's kernels (``formctl compile``, `warm_up`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from formctl import kernels

_CACHE = kernels._CACHE  # the same test of a writable numba cache
_FAST = kernels._FAST  # no fast-math: the numpy twins' bytes, IEEE NaN and inf
_TWO_PI = 2.0 * np.pi  # as `formctl.kinematics.step_length` computes it


@njit(cache=_CACHE, fastmath=_FAST)
def _rint(x: float) -> float:
    """x rounded to the nearest whole number, ties to even (numpy's ``rint``) [finite x]."""
    f = math.floor(x)
    d = x - f  # exact
    if d > 0.5 or (d == 0.5 and f % 2.0 != 0.0):
        return f + 1.0
    return f


@njit(cache=_CACHE, fastmath=_FAST)
def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


@njit(cache=_CACHE, fastmath=_FAST)
def wheel_targets(u, m, broken, r, axle, spr, limit, max_dv, max_dw, last, ctrl, applied, m_mean):
    """Wheel targets of one control period; returns −1, or the first robot (flat index b·N + n)
    whose target (v − m_v, ω − m_ω) is not finite (then nothing is meaningful).

    u (B, N, 2) [m/s, rad/s] the command; m (S, B, N, 2) the model (1) disturbance at the S
    substep midpoints; broken (B,) bool (target zero); r, axle [m], spr [steps/rev], limit
    [steps/s] (B·N,) (limit already capped at the firmware's); max_dv [m/s], max_dw [rad/s] the
    rate limits over one substep; last (B·N, 2) the commander's last (v, ω), updated.
    Out: ctrl (S, B, 2N) actuator targets [rad/s], wheels ordered left, right per robot;
    applied (B, N, 2) the mean (v, ω) the wheels realise plus the mean m; m_mean (B, N, 2)."""
    S, B, N = m.shape[0], m.shape[1], m.shape[2]
    for b in range(B):
        for n in range(N):
            i = b * N + n
            rv = 0.0
            rw = 0.0
            for j in range(S):
                tv = 0.0 if broken[b] else u[b, n, 0] - m[j, b, n, 0]
                tw = 0.0 if broken[b] else u[b, n, 1] - m[j, b, n, 1]
                if not (math.isfinite(tv) and math.isfinite(tw)):
                    return i
                v = last[i, 0] + _clip(tv - last[i, 0], -max_dv, max_dv)
                w = last[i, 1] + _clip(tw - last[i, 1], -max_dw, max_dw)
                d = _TWO_PI * r[i] / spr[i]  # [m/step]
                peak = (abs(v) + abs(w) * axle[i] / 2) / d
                k = limit[i] / peak if peak > limit[i] else 1.0
                v = v * k
                w = w * k
                last[i, 0] = v
                last[i, 1] = w
                half = w * axle[i] / 2.0
                lim = math.floor(limit[i])
                left = _clip(_rint((v - half) / d), -lim, lim)  # [steps/s]
                right = _clip(_rint((v + half) / d), -lim, lim)
                sl = left * d
                sr = right * d
                rv += (sl + sr) / 2.0
                rw += (sr - sl) / axle[i]
                rad = 2 * np.pi / spr[i]  # [rad/step]
                ctrl[j, b, 2 * n] = left * rad
                ctrl[j, b, 2 * n + 1] = right * rad
            mv = m[0, b, n, 0]
            mw = m[0, b, n, 1]
            for j in range(1, S):
                mv += m[j, b, n, 0]
                mw += m[j, b, n, 1]
            mv = mv / S
            mw = mw / S
            m_mean[b, n, 0] = mv
            m_mean[b, n, 1] = mw
            applied[b, n, 0] = rv / S + mv
            applied[b, n, 1] = rw / S + mw
    return -1


@njit(cache=_CACHE, fastmath=_FAST)
def poses(qpos, qadr, first, last_psi, broken, true, sense, draws, seed_index, std, meas):
    """Poses of the free bodies, and a measurement of them when ``sense``.

    qpos (B, nq) the variants' positions, robot n's free joint at qadr[n] ([x, y, z, w, qx, qy,
    qz]); first: no heading yet to continue from; last_psi (B, N) [rad] the last headings,
    updated (also for a broken variant); broken (B,) bool. Out: true (B, N, 3) [m, m, rad], NaN
    for a broken variant; when ``sense``, meas (B, N, 3) = true + draws[seed_index[b]] · std[b]
    (NaN for a broken variant), with draws (seeds, N, 3) standard normal, std (B, 3)."""
    B, N = true.shape[0], true.shape[1]
    for b in range(B):
        g = seed_index[b]
        for n in range(N):
            a = qadr[n]
            w, x, y, z = qpos[b, a + 3], qpos[b, a + 4], qpos[b, a + 5], qpos[b, a + 6]
            psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
            if not first:
                last = last_psi[b, n]
                if math.isfinite(last):
                    psi = last + ((psi - last + np.pi) % (2 * np.pi) - np.pi)
            last_psi[b, n] = psi
            if broken[b]:
                true[b, n, 0] = np.nan
                true[b, n, 1] = np.nan
                true[b, n, 2] = np.nan
            else:
                true[b, n, 0] = qpos[b, a]
                true[b, n, 1] = qpos[b, a + 1]
                true[b, n, 2] = psi
            if sense:
                for c in range(3):
                    meas[b, n, c] = (
                        np.nan if broken[b] else true[b, n, c] + draws[g, n, c] * std[b, c]
                    )


def warm_up() -> None:
    """Compile (or load from cache) the two kernels with the argument types the backend
    passes, on one robot (no MuJoCo needed)."""
    one = np.ones(1)
    wheel_targets(
        np.zeros((1, 1, 2)), np.zeros((1, 1, 1, 2)), np.zeros(1, bool), one, one, one, one, 0.1,
        0.1, np.zeros((1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 1, 2)),
    )  # fmt: skip
    qpos = np.zeros((1, 7))
    qpos[0, 3] = 1.0
    z = np.zeros((1, 1, 3))
    poses(qpos, np.zeros(1, np.intp), True, np.zeros((1, 1)), np.zeros(1, bool), z, True, z,
          np.zeros(1, np.intp), np.zeros((1, 3)), z.copy())  # fmt: skip


kernels.light_cache_loads(globals())
