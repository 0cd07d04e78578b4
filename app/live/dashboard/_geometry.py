"""Task geometry for drawing, in joint space (numpy only, no viser).

The maze corridor is "within ``half_width`` of the centreline" (see
:mod:`app.tasks.maze`), so its walls are the two offset curves of the
centreline: straight offsets of each segment, joined by an arc on the outside
of a bend (where the distance to the corner point rules) and by the miter point
on the inside (where the two offset lines cross). Nothing here knows about the
arm; the dashboard maps these points through forward kinematics for 3-D.
"""

from __future__ import annotations

import numpy as np

__all__ = ["corridor_walls", "resample_polyline", "within_tolerance", "is_x_sorted"]


def _unit_normals(points: np.ndarray) -> np.ndarray:
    """Left unit normals of each segment of a 2-D polyline, shape (n - 1, 2)."""
    d = np.diff(points, axis=0)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.stack([-d[:, 1], d[:, 0]], axis=1)


def _offset_curve(points: np.ndarray, half_width: float, side: float, arc_step_rad: float) -> np.ndarray:
    """One wall: the centreline offset by ``half_width`` to the left (side=+1) or right (-1)."""
    n = side * _unit_normals(points)
    out = [points[0] + half_width * n[0]]
    for j in range(1, len(points) - 1):
        na, nb = n[j - 1], n[j]
        # The normals turn with the path (> 0: a left turn) whichever side they
        # point to; a wall is on the inside of a bend when the path turns towards it.
        turn = float(na[0] * nb[1] - na[1] * nb[0])
        if side * turn > 0:
            out.append(points[j] + half_width * (na + nb) / (1.0 + float(na @ nb)))
        else:
            a0 = np.arctan2(na[1], na[0])
            a1 = np.arctan2(nb[1], nb[0])
            da = (a1 - a0 + np.pi) % (2 * np.pi) - np.pi
            k = max(2, int(np.ceil(abs(da) / arc_step_rad)) + 1)
            for a in np.linspace(a0, a0 + da, k):
                out.append(points[j] + half_width * np.array([np.cos(a), np.sin(a)]))
    out.append(points[-1] + half_width * n[-1])
    return np.array(out)


def corridor_walls(centerline: np.ndarray, half_width: float, *, arc_step_rad: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """The left and right walls (each ``(m, 2)``) of a corridor around ``centerline`` ``(n, 2)``.

    Every wall point lies at distance ``half_width`` from the centreline (the
    maze's contact boundary); the walls are open at the two ends, where the
    barriers are.
    """
    p = np.asarray(centerline, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 2 or len(p) < 2:
        raise ValueError("centerline must be an (n >= 2, d >= 2) array")
    if p.shape[1] > 2:
        return _projected_walls(p, half_width, arc_step_rad)
    return (_offset_curve(p, half_width, +1.0, arc_step_rad), _offset_curve(p, half_width, -1.0, arc_step_rad))


def _projected_walls(p: np.ndarray, half_width: float, arc_step_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """A corridor in 3+ joints drawn as its walls in the plane of the first two joints (the
    joint-space view's axes), each wall point taking the other joints' angles of the
    centreline at the same arc length of the projection (so forward kinematics puts the
    walls beside the tube). A stretch moving only the other joints projects to a point."""
    xy = p[:, :2]
    keep = np.concatenate(([True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9))
    q, xy = p[keep], xy[keep]
    if len(q) < 2:  # the corridor moves only joints beyond the first two: nothing to offset
        q = np.vstack([p[0], p[-1]])
        xy = q[:, :2] + np.array([[0.0, 0.0], [1e-6, 0.0]])
    cum = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))))
    walls = []
    for side in (+1.0, -1.0):
        w = _offset_curve(xy, half_width, side, arc_step_rad)
        # arc length of each wall point's nearest point on the projected centreline
        a, d = xy[:-1], np.diff(xy, axis=0)
        rel = w[:, None, :] - a[None]
        t = np.clip((rel * d[None]).sum(axis=2) / (d * d).sum(axis=1)[None], 0.0, 1.0)
        dist = np.linalg.norm(rel - t[..., None] * d[None], axis=2)
        k = dist.argmin(axis=1)
        s = cum[k] + t[np.arange(len(w)), k] * np.diff(cum)[k]
        extra = np.stack([np.interp(s, cum, q[:, c]) for c in range(2, p.shape[1])], axis=1)
        walls.append(np.hstack([w, extra]))
    return walls[0], walls[1]


def resample_polyline(points: np.ndarray, step: float) -> np.ndarray:
    """Points along a polyline no more than ``step`` apart (its vertices kept).

    Forward kinematics bends straight joint-space segments, so a wall is
    sampled finely before it is mapped into 3-D.
    """
    p = np.asarray(points, dtype=np.float64)
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:], strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0.0, 1.0, k + 1)[1:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def within_tolerance(angles_rad: np.ndarray, centres_rad: np.ndarray, tolerance_rad: float) -> np.ndarray:
    """For each centre (row of ``centres_rad``), whether ``angles_rad`` lies within the tolerance
    (Euclidean distance in joint space, as :meth:`WaypointTask.in_zone`), over the joints both
    have (a view of the first two joints of a task of more)."""
    c = np.asarray(centres_rad, dtype=np.float64)
    q = np.asarray(angles_rad, dtype=np.float64)
    m = min(c.shape[1], q.shape[0])
    d = c[:, :m] - q[:m]
    return np.hypot.reduce(d, axis=1) <= tolerance_rad


def is_x_sorted(points: np.ndarray) -> bool:
    """Whether a polyline never goes back in its first coordinate (it can be drawn as
    a line in a chart whose x values must be sorted)."""
    return bool(np.all(np.diff(np.asarray(points)[:, 0]) >= 0.0))
