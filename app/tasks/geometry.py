"""Polyline geometry in joint space (numpy, vectorised over points)."""

from __future__ import annotations

import numpy as np

__all__ = ["Polyline"]


class Polyline:
    """A piecewise-linear path through ``points`` (shape ``(n, 2+)``)."""

    def __init__(self, points: np.ndarray) -> None:
        p = np.asarray(points, dtype=np.float64)
        if p.ndim != 2 or p.shape[0] < 2:
            raise ValueError("a polyline needs at least two points")
        self.points = p
        self.a = p[:-1]
        self.d = p[1:] - p[:-1]
        self.seg_len = np.linalg.norm(self.d, axis=1)
        if np.any(self.seg_len == 0):
            raise ValueError("polyline has repeated points")
        self.cum = np.concatenate(([0.0], np.cumsum(self.seg_len)))
        self.length = float(self.cum[-1])
        self._inv_len2 = 1.0 / self.seg_len**2
        self._a2 = [tuple(map(float, r[:2])) for r in self.a]
        self._d2 = [tuple(map(float, r[:2])) for r in self.d]
        self._len2 = self.seg_len.tolist()
        self._cum2 = self.cum[:-1].tolist()
        # Per segment (ax, ay, dx, dy, L * L) as plain floats, for distance_point.
        self._segs2 = [(ax, ay, dx, dy, L * L)
                       for (ax, ay), (dx, dy), L in zip(self._a2, self._d2, self._len2, strict=True)]

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the path and arc length of the closest point, for points ``x`` (m, dim)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        rel = x[:, None, :] - self.a[None, :, :]  # (m, s, dim)
        t = (rel * self.d[None]).sum(axis=2) * self._inv_len2  # (m, s)
        np.clip(t, 0.0, 1.0, out=t)
        err = rel - t[..., None] * self.d[None]
        d2 = (err * err).sum(axis=2)
        k = d2.argmin(axis=1)
        rows = np.arange(x.shape[0])
        return np.sqrt(d2[rows, k]), self.cum[k] + t[rows, k] * self.seg_len[k]

    def project_point(self, x: float, y: float) -> tuple[float, float]:
        """:meth:`project` for one 2-D point in plain floats (the per-step hot path)."""
        best_d2 = float("inf")
        best_s = 0.0
        for (ax, ay), (dx, dy), L, c in zip(self._a2, self._d2, self._len2, self._cum2, strict=True):
            t = ((x - ax) * dx + (y - ay) * dy) / (L * L)
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            ex = x - (ax + t * dx)
            ey = y - (ay + t * dy)
            d2 = ex * ex + ey * ey
            if d2 < best_d2:
                best_d2 = d2
                best_s = c + t * L
        return best_d2**0.5, best_s

    def distance_point(self, x: float, y: float) -> float:
        """The distance of :meth:`project_point` alone (the task's per-step wall test):
        the same operations, without the arc length."""
        best_d2 = float("inf")
        for ax, ay, dx, dy, L2 in self._segs2:
            t = ((x - ax) * dx + (y - ay) * dy) / L2
            t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
            ex = x - (ax + t * dx)
            ey = y - (ay + t * dy)
            d2 = ex * ex + ey * ey
            if d2 < best_d2:
                best_d2 = d2
        return best_d2**0.5


class DistanceField:
    """:meth:`Polyline.project` sampled on a grid, for fast approximate look-ups.

    Used where many points are queried per step and ``resolution`` accuracy is
    enough (the simulated user's look-ahead); scoring uses the exact projection.
    Points outside the grid get distance ``inf``.
    """

    def __init__(self, line: Polyline, lo: np.ndarray, hi: np.ndarray, resolution: float = 0.002) -> None:
        self.lo = np.asarray(lo, dtype=np.float64)[:2]
        self.res = float(resolution)
        self.shape = tuple(int(np.ceil((h - lo_) / self.res)) + 1 for lo_, h in zip(self.lo, np.asarray(hi)[:2], strict=True))
        gx = self.lo[0] + self.res * np.arange(self.shape[0])
        gy = self.lo[1] + self.res * np.arange(self.shape[1])
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        pts = np.stack([X.ravel(), Y.ravel()], axis=1)
        dist = np.empty(pts.shape[0])
        arc = np.empty(pts.shape[0])
        for i in range(0, pts.shape[0], 4096):
            dist[i:i + 4096], arc[i:i + 4096] = line.project(pts[i:i + 4096])
        self.dist = dist.reshape(self.shape)
        self.arc = arc.reshape(self.shape)
        self._dist_flat, self._arc_flat = dist, arc
        self._inv_res = 1.0 / self.res
        self._max_idx = np.array(self.shape, dtype=np.int64) - 1
        self._strides = np.array([self.shape[1], 1], dtype=np.int64)
        self._pads: dict[int, tuple[np.ndarray, np.ndarray, int, np.ndarray]] = {}

    def lookup(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance, arc length) at the grid cell nearest each point of ``x`` (m, 2)."""
        f = (x - self.lo) * self._inv_res + 0.5
        lo_f = f.min(axis=0).tolist()
        hi_f = f.max(axis=0).tolist()
        if lo_f[0] >= 0.0 and lo_f[1] >= 0.0 and hi_f[0] < self.shape[0] and hi_f[1] < self.shape[1]:
            # Every point inside the grid (the common case): no clipping, no masking.
            flat = f.astype(np.int64) @ self._strides
            return self._dist_flat.take(flat), self._arc_flat.take(flat)
        outside = (f < 0.0).any(axis=1) | (f[:, 0] >= self.shape[0]) | (f[:, 1] >= self.shape[1])
        idx = f.astype(np.int64)
        np.minimum(np.maximum(idx, 0, out=idx), self._max_idx, out=idx)
        flat = idx[:, 0] * self.shape[1] + idx[:, 1]
        d = self._dist_flat.take(flat)
        d[outside] = np.inf
        return d, self._arc_flat.take(flat)

    def axis_rays(self, x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance, arc length, length) of the four rays from ``x`` along the axes.

        The rays go along +axis 0, -axis 0, +axis 1, -axis 1 (in that order) from
        the grid cell nearest ``x``, sampled at the grid's resolution (sample ``i``
        is ``i * resolution`` away): slices of the grid, no interpolation. Returns
        arrays of shape ``(4, n)`` and the number of samples of each ray inside the
        grid, shape ``(4,)``; samples beyond a ray's length have distance ``inf``
        (arc length 0). A point outside the grid gives rays of length 1 with
        distance ``inf``.
        """
        pad = self._padded(n)
        ix = int(round((float(x[0]) - self.lo[0]) / self.res))
        iy = int(round((float(x[1]) - self.lo[1]) / self.res))
        nx, ny = self.shape
        if not (0 <= ix < nx and 0 <= iy < ny):
            d = np.full((4, n), np.inf)
            return d, np.zeros((4, n)), np.ones(4, dtype=np.int64)
        dist_p, arc_p, width, steps = pad
        flat = steps + ((ix + n) * width + iy + n)
        lengths = np.array([min(n, nx - ix), min(n, ix + 1), min(n, ny - iy), min(n, iy + 1)])
        return dist_p.take(flat), arc_p.take(flat), lengths

    def _padded(self, n: int) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        """The grid padded by ``n`` cells of distance inf on each side (flattened), its
        row width, and the flat offsets of the four rays' samples (built once per n)."""
        cached = self._pads.get(n)
        if cached is None:
            nx, ny = self.shape
            dist = np.full((nx + 2 * n, ny + 2 * n), np.inf)
            arc = np.zeros_like(dist)
            dist[n:n + nx, n:n + ny] = self.dist
            arc[n:n + nx, n:n + ny] = self.arc
            width = ny + 2 * n
            i = np.arange(n, dtype=np.int64)
            steps = np.stack([i * width, -i * width, i, -i])
            cached = self._pads[n] = (dist.ravel(), arc.ravel(), width, steps)
        return cached
