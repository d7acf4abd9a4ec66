"""One channel's least squares: y ≈ K·z(τ, d) + b on the lag grid (`Channel`), τ refined between
grid points (`refine`), and the sums a block-bootstrap resample reweights (`Window`)."""

from __future__ import annotations

import numpy as np

from formctl.identify.prediction import delayed, lagged, smoothed
from formctl.identify.recording import Array

#: The lag grid [s]: 0 and 161 values from 1 ms to 2 s (4 % apart).
TAU_GRID = np.concatenate([[0.0], np.geomspace(1e-3, 2.0, 161)])


class Channel:
    """One channel's data: y (N, T−1) the velocity plus the known m, u (N, T−1) its command,
    z (G, N, T−1) the lag grid's outputs, each smoothed over ``box`` ticks."""

    def __init__(self, y: Array, u: Array, dt: float, bias: bool, box: int = 1):
        self.u, self.dt, self.bias, self.box = u, dt, bias, box
        self.y = smoothed(y, box)
        self.z = np.stack([self.pred(tau) for tau in TAU_GRID])

    def pred(self, tau: float) -> Array:
        """The command (N, T−1) through the lag τ [s], smoothed like y."""
        return smoothed(lagged(self.u, tau, self.dt), self.box)

    def sse(self, z: Array, w: Array) -> tuple[Array, Array, Array]:
        """SSE, K, b of y ≈ K z + b (b = 0 without bias) for z (G, N, T') with tick weights
        w (T',), for every grid row at once."""
        y = self.y[:, -z.shape[-1] :] if z.shape[-1] != self.y.shape[-1] else self.y
        sw = w.sum() * y.shape[0]
        szz = np.einsum("gnt,gnt,t->g", z, z, w)
        szy = np.einsum("gnt,nt,t->g", z, y, w)
        syy = float(np.einsum("nt,nt,t->", y, y, w))
        if self.bias:
            sz = np.einsum("gnt,t->g", z, w)
            sy = float(np.einsum("nt,t->", y, w))
            det = szz * sw - sz * sz
            with np.errstate(divide="ignore", invalid="ignore"):
                K = np.where(det > 0, (szy * sw - sz * sy) / det, 0.0)
                b = np.where(det > 0, (szz * sy - sz * szy) / det, 0.0)
            sse = syy - K * szy - b * sy
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                K = np.where(szz > 0, szy / szz, 0.0)
            b = np.zeros_like(K)
            sse = syy - K * szy
        return np.maximum(sse, 0.0), K, b

    def at(self, d: int, w: Array, rows: Array | None = None) -> tuple[Array, Array, Array]:
        """`sse` with the command delayed d ticks (the first d ticks left out: they see the
        recording's start, not the command)."""
        z = self.z if rows is None else self.z[rows]
        zd = delayed(z, d)[..., d:]
        return self.sse(zd, w[d:])

    def tss(self, w: Array) -> float:
        y = self.y
        mean = float(np.einsum("nt,t->", y, w)) / (w.sum() * y.shape[0])
        return float(np.einsum("nt,t->", (y - mean) ** 2, w))


def refine(ch: Channel, d: int, w: Array, g: int) -> float:
    """τ [s] minimising the SSE between grid points g − 1 and g + 1."""
    from scipy.optimize import minimize_scalar

    lo = TAU_GRID[max(g - 1, 0)]
    hi = TAU_GRID[min(g + 1, len(TAU_GRID) - 1)]
    if hi <= lo:
        return float(TAU_GRID[g])

    def cost(tau: float) -> float:
        z = delayed(ch.pred(tau)[None], d)[..., d:]
        return float(ch.sse(z, w[d:])[0][0])

    best = minimize_scalar(cost, bounds=(lo, hi), method="bounded", options={"xatol": 1e-5})
    tau = float(best.x)
    return tau if cost(tau) <= cost(float(TAU_GRID[g])) else float(TAU_GRID[g])


class Window:
    """A channel's sums for the bootstrap: the lag on 41 values around τ̂ [s] (±50 %; 0 … dt
    when τ̂ = 0), each delay of ``near``, summed over robots per tick from tick ``skip`` on, so
    that a resample's weighted least squares is a product with its tick weights."""

    def __init__(self, ch: Channel, tau: float, near: list[int], skip: int):
        self.taus = tau * np.linspace(0.5, 1.5, 41) if tau > 0 else np.linspace(0.0, ch.dt, 41)
        self.bias, self.skip = ch.bias, skip
        z = np.stack([ch.pred(t) for t in self.taus])  # (G, N, T)
        y = ch.y[:, skip:]
        self.sy = y.sum(axis=0)
        self.syy = (y * y).sum(axis=0)
        self.n = float(y.shape[0])
        self.zz, self.zy, self.z = [], [], []
        for d in near:
            zd = delayed(z, d)[..., skip:]
            self.zz.append((zd * zd).sum(axis=1))
            self.zy.append((zd * y).sum(axis=1))
            self.z.append(zd.sum(axis=1))

    def _solve(self, i: int, w: Array) -> tuple[Array, Array, Array]:
        w = w[self.skip :]
        szz, szy, sz = self.zz[i] @ w, self.zy[i] @ w, self.z[i] @ w
        sy, syy, sw = float(self.sy @ w), float(self.syy @ w), self.n * float(w.sum())
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.bias:
                det = szz * sw - sz * sz
                K = np.where(det > 0, (szy * sw - sz * sy) / det, 0.0)
                b = np.where(det > 0, (szz * sy - sz * szy) / det, 0.0)
            else:
                K = np.where(szz > 0, szy / szz, 0.0)
                b = np.zeros_like(K)
        sse = np.maximum(syy - K * szy - b * sy, 0.0)
        tss = max(syy - sy * sy / sw, 1e-300)
        return sse / tss, K, b

    def cost(self, i: int, w: Array) -> float:
        return float(self._solve(i, w)[0].min())

    def fit(self, i: int, w: Array) -> tuple[float, float, float]:
        """(τ, K, b) of the resample: τ at the vertex of the parabola through the SSE's
        smallest point and its neighbours."""
        sse, K, b = self._solve(i, w)
        g = int(np.argmin(sse))
        if 0 < g < len(self.taus) - 1:
            x, s = self.taus[g - 1 : g + 2], sse[g - 1 : g + 2]
            curv = s[0] - 2 * s[1] + s[2]
            if curv > 0:
                step = x[1] - x[0]
                off = 0.5 * step * (s[0] - s[2]) / curv
                frac = off / step
                k = K[g] + frac * (K[g + 1] - K[g] if frac > 0 else K[g] - K[g - 1])
                bb = b[g] + frac * (b[g + 1] - b[g] if frac > 0 else b[g] - b[g - 1])
                return float(x[1] + off), float(k), float(bb)
        return float(self.taus[g]), float(K[g]), float(b[g])
