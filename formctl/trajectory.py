"""Prescribed paths, parametrised by arc length s [m]: sinusoid, polyline, spline.

Every path is turned into a `PathTable`: position, tangent heading and curvature sampled on a
uniform arc-length grid (spacing ≤ 1 mm), looked up by linear interpolation. Lookups are plain
array gathers, so one call serves any array of arc lengths — for B batch variants with their own
paths too (tables are stacked, one row per path).

Beyond the ends the path continues as a straight line along its end tangent (stored in the table
as padding). Followers of a column therefore start behind the leader on the extension before the
first point, and the target point that stops at the end has a well-defined neighbourhood.

Path kinds:

* ``sinusoid``: y = a·sin(2πx/λ) for x ∈ [0, length];
* ``polyline``: straight segments between the points. A unicycle cannot follow a corner without
  error, so the corners are rounded with circular fillets of ``corner_radius`` (reduced where the
  segments are too short). The fillet *is* the prescribed path, so it is what deviations are
  measured against; ``corner_radius: 0`` gives sharp corners;
* ``spline``: a C² cubic spline through the points, parametrised by chord length.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from formctl.scenario import TrajectoryConfig

if TYPE_CHECKING:
    from formctl import kernels

Array = NDArray[Any]  # float arrays; shapes are in the docstrings

_DENSE = 0.0002  # dense sampling step before resampling [m]
_GRID = 0.001  # arc-length grid of the lookup table [m]


def dense_points(cfg: TrajectoryConfig) -> Array:
    """The path as a dense polyline, (M, 2) [m], consecutive points ≲ 0.2 mm apart."""
    if cfg.kind == "sinusoid":
        # Arc length ≤ length·sqrt(1 + (2πa/λ)²); sample x finely enough for that.
        stretch = np.sqrt(1.0 + (2 * np.pi * cfg.amplitude / cfg.wavelength) ** 2)
        n = int(np.ceil(cfg.length * stretch / _DENSE)) + 1
        x = np.linspace(0.0, cfg.length, n)
        return np.column_stack([x, cfg.amplitude * np.sin(2 * np.pi * x / cfg.wavelength)])
    pts = np.asarray(cfg.points, float)
    if cfg.kind == "spline":
        from scipy.interpolate import CubicSpline  # imported here: 0.5 s that other paths skip

        chord = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        spline = CubicSpline(chord, pts, bc_type="natural")
        # Oversample: the spline's arc length exceeds its chord length.
        n = int(np.ceil(2 * chord[-1] / _DENSE)) + 1
        return np.asarray(spline(np.linspace(0.0, chord[-1], n)))
    return _filleted_polyline(pts, cfg.corner_radius)


def _filleted_polyline(pts: Array, radius: float) -> Array:
    """Straight segments between ``pts`` with circular arcs of ``radius`` at interior corners."""
    out: list[Array] = [pts[:1]]
    start = pts[0]
    for i in range(1, len(pts)):
        p = pts[i]
        if i == len(pts) - 1 or radius <= 0:
            out.append(_segment(start, p))
            start = p
            continue
        d1 = p - pts[i - 1]
        d2 = pts[i + 1] - p
        l1, l2 = np.hypot(*d1), np.hypot(*d2)
        u1, u2 = d1 / l1, d2 / l2
        turn = np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], u1 @ u2)  # signed turning angle
        if abs(turn) < 1e-9:
            continue
        # Tangent length r·tan(|φ|/2), at most half of either neighbouring segment.
        r = min(radius, 0.5 * min(l1, l2) / np.tan(abs(turn) / 2))
        t = r * np.tan(abs(turn) / 2)
        a, b = p - u1 * t, p + u2 * t
        out.append(_segment(start, a))
        normal = np.array([-u1[1], u1[0]]) * np.sign(turn)
        centre = a + normal * r
        phi0 = np.arctan2(*(a - centre)[::-1])
        n = max(int(np.ceil(r * abs(turn) / _DENSE)), 2)
        phis = phi0 + np.linspace(0.0, turn, n)[1:]
        out.append(centre + r * np.column_stack([np.cos(phis), np.sin(phis)]))
        start = b
    return np.concatenate(out)


def _segment(a: Array, b: Array) -> Array:
    n = max(int(np.ceil(np.hypot(*(b - a)) / _DENSE)), 1)
    return a + (b - a) * np.linspace(0.0, 1.0, n + 1)[1:, None]


@dataclass
class PathTable:
    """Stacked uniform arc-length tables of P paths, padded with their straight extensions.

    table: (P·M, 6) rows [x m, y m, heading rad (unwrapped), kappa 1/m, cos heading, sin heading]
    (the last two spare the compiled loops their trigonometry), path p's sample j at row
    p·M + j; delta: row differences (for interpolation); length, ds: (P,) [m]; before: arc length
    of straight extension stored ahead of s = 0 [m]; M: samples per path (padding included).
    Beyond the padding, positions are clamped to its ends (robots that far off count as
    diverged long before). knots, knot_ptr: for sharp polylines (``corner_radius: 0``) the
    rows where the path bends, with its first and last rows, path p's in
    knots[knot_ptr[p]:knot_ptr[p + 1]] (empty for other paths): between knots the lane is
    straight, so the path deviation is the exact distance from the whole lane
    (`formctl.kernels.knot_distance`).
    """

    table: Array
    delta: Array
    length: Array
    ds: Array
    before: float
    M: int
    knots: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))
    knot_ptr: NDArray[np.intp] = field(default_factory=lambda: np.zeros(1, np.intp))

    @classmethod
    def build(
        cls, configs: list[TrajectoryConfig], before: float = 1.0, after: float = 1.0
    ) -> PathTable:
        """Tables for the given paths, extended by ``before``/``after`` metres at the ends."""
        raw = [_table(dense_points(c)) for c in configs]
        ds = _GRID
        n_before = int(np.ceil(before / ds)) + 1
        n_after = int(np.ceil(after / ds)) + 1
        m = max(len(r[0]) for r in raw) + n_before + n_after
        table = np.empty((len(raw), m, 6))
        lengths = np.empty(len(raw))
        for p, (x, y, h, k, _) in enumerate(raw):
            n = len(x)
            lengths[p] = ds * (n - 1)
            pre = ds * np.arange(-n_before, 0)
            post = ds * np.arange(1, m - n - n_before + 1)
            table[p, :, 0] = np.concatenate(
                [x[0] + pre * np.cos(h[0]), x, x[-1] + post * np.cos(h[-1])]
            )
            table[p, :, 1] = np.concatenate(
                [y[0] + pre * np.sin(h[0]), y, y[-1] + post * np.sin(h[-1])]
            )
            table[p, :, 2] = np.concatenate([np.full(n_before, h[0]), h, np.full(len(post), h[-1])])
            table[p, :, 3] = np.concatenate([np.zeros(n_before), k, np.zeros(len(post))])
            table[p, :, 4] = np.cos(table[p, :, 2])
            table[p, :, 5] = np.sin(table[p, :, 2])
        flat = table.reshape(-1, 6)
        delta = np.zeros_like(flat)
        delta[:-1] = flat[1:] - flat[:-1]
        knots = [
            _knots(table[p, :, 2]) + p * m
            if c.kind == "polyline" and c.corner_radius == 0.0
            else np.zeros(0, np.intp)
            for p, c in enumerate(configs)
        ]
        ptr = np.concatenate([[0], np.cumsum([len(k) for k in knots])]).astype(np.intp)
        return cls(
            flat,
            delta,
            lengths,
            np.full(len(raw), ds),
            n_before * ds,
            m,
            np.concatenate(knots).astype(np.intp),
            ptr,
        )

    def kernel_args(self) -> kernels.PathArrays:
        """The table as the compiled kernels take it."""
        from formctl import kernels

        return kernels.PathArrays(
            self.table,
            self.delta,
            self.before,
            1.0 / float(self.ds[0]),
            self.M,
            self.knots,
            self.knot_ptr,
        )

    def rows(self, path: Array | int) -> Array:
        """Row offset of each path's sample 0 (at s = −before), shaped like ``path``."""
        return np.asarray(path, np.intp) * self.M

    def sample(self, s: Array, path: Array | int = 0) -> tuple[Array, Array, Array, Array]:
        """Position, heading and curvature at arc lengths ``s`` on paths ``path``.

        s: any shape [m]; path: ints broadcastable to s (index of the path). Returns (x, y,
        heading, kappa), each of s's shape.
        """
        out = self.lookup(s, self.rows(path))
        return out[..., 0], out[..., 1], out[..., 2], out[..., 3]

    def lookup(self, s: Array, rows: Array) -> Array:
        """(…, 6) table rows (see the class) at arc lengths s, on the paths starting at `rows`."""
        u = (s + self.before) * (1.0 / self.ds[0])
        u = np.minimum(np.maximum(u, 0.0), self.M - 2.0)
        i = u.astype(np.intp)
        w = u - i
        j = i + rows
        return self.table.take(j, axis=0) + w[..., None] * self.delta.take(j, axis=0)


def _knots(heading: Array) -> NDArray[np.intp]:
    """Rows (M,) of one path's table where its heading [rad] changes on either side (a sharp
    corner's samples), with the first and the last row: the bends of the sampled polyline.
    Headings of one straight segment agree to ~1e-15 rad; 1e-9 rad of a bend is ≤ 1e-9 m of
    lane at a metre's offset."""
    bend = np.flatnonzero(np.abs(np.diff(heading)) > 1e-9)
    rows = np.unique(np.concatenate([[0, len(heading) - 1], bend, bend + 1]))
    return rows.astype(np.intp)


def _table(points: Array) -> tuple[Array, Array, Array, Array, float]:
    """Resampling of a dense polyline on the arc-length grid s = 0, _GRID, 2·_GRID, …:
    x, y, heading, kappa, ds. The last sample lies within one grid step of the end."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-12])
    points = points[keep]
    seg = seg[seg > 1e-12]
    s = np.concatenate([[0.0], np.cumsum(seg)])
    grid = np.arange(max(int(s[-1] / _GRID), 1) + 1) * _GRID
    heading_seg = np.unwrap(np.arctan2(np.diff(points[:, 1]), np.diff(points[:, 0])))
    mid = 0.5 * (s[1:] + s[:-1])
    x = np.interp(grid, s, points[:, 0])
    y = np.interp(grid, s, points[:, 1])
    heading = np.interp(grid, mid, heading_seg)
    kappa = np.gradient(heading, grid)
    return x, y, heading, kappa, _GRID
