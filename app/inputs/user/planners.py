"""Where to go next: the user's planners for the waypoint circuit and the maze.

A planner runs every ``replan_period_s`` on what the user believes the angles to
be (:mod:`app.inputs.user.motor`: the delayed view plus their own recent
command) and returns a :class:`Plan`: the joint to drive, the angle to drive it
to, or hold.

* waypoints: the instructed order of the leg ("up, then right"); keep the
  attended joint while it is off target by more than ``aim_fraction`` of the
  tolerance, then the next joint in the order that is off target;
* maze: look along each joint's axis for how far it can move before coming
  within the wall margin of a wall and how much that advances along the
  corridor; keep the attended joint while it still advances by at least
  ``min_progress_rad``, otherwise switch to the joint that advances most (the
  staircase a TPC user draws on a diagonal). Near a barrier, when the straight
  line to it is clear, home in on it like a waypoint. Touching a wall, or about
  to: getting back inside comes first, and the move that led there is not taken
  again with the same joint until the user has switched joints (without this
  rule a noisy user can shuttle between a wall and the move towards it). A user
  who has made no headway along the corridor for ``_STALL_PLANS`` plans (about
  6 s) heads for the centreline a little ahead instead, one joint at a time,
  until they are moving on again: a person does not repeat a move that is not
  working.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from app.inputs.user.profile import UserModelConfig
from app.inputs.user.view import MazeView, WaypointView
from app.tasks.geometry import DistanceField, Polyline

try:
    from app.inputs.user import _scan_numba as _nb
except ImportError:  # numba not installed: the same scans in plain Python
    _nb = None  # type: ignore[assignment]

__all__ = ["Plan", "WaypointPlanner", "MazePlanner", "CorridorOpening", "escape_move"]

# The maze planner's four look-ahead rays (DistanceField.axis_rays order): the
# joint each moves and its direction.
_RAY_SIGN = np.array([1.0, -1.0, 1.0, -1.0])
_RAY_SIGN_F = (1.0, -1.0, 1.0, -1.0)
_STALL_PLANS = 60
_HEADWAY_RAD = 0.005


class Plan(NamedTuple):
    joint: int
    target_rad: float
    hold: bool = False


def home_in(seen: np.ndarray, target: np.ndarray, tol: float, order: list[int], attended: int, new_leg: bool,
            aim_fraction: float) -> Plan:
    """Drive one joint at a time to ``target``; keep the attended one while it is off."""
    err = target - seen
    aim = aim_fraction * tol
    off = [j for j in order if abs(err[j]) > aim]
    if not off:
        # Close enough on every joint: rest, and only correct if it drifts out.
        if float(np.hypot.reduce(err)) <= tol * 0.8:
            return Plan(attended, float(seen[attended]), True)
        j = int(np.argmax(np.abs(err)))
        return Plan(j, float(target[j]))
    j = off[0] if (new_leg or attended not in off) else attended
    return Plan(j, float(target[j]))


class WaypointPlanner:
    def __init__(self, view: WaypointView, cfg: UserModelConfig) -> None:
        self.view = view
        self.cfg = cfg
        self._leg_key: object = None

    def plan(self, seen: np.ndarray, attended: int, margin_rad: float = 0.0) -> Plan:
        v = self.view
        key = v.leg_key
        new_leg = key != self._leg_key
        self._leg_key = key
        return home_in(seen, v.target_rad, v.tolerance_rad, v.order, attended, new_leg, self.cfg.aim_fraction)


def escape_move(near_rays: np.ndarray, near: int, d0: float, band: float, margin_rad: float,
                attended: int) -> tuple[int, int]:
    """Back inside a corridor's band: which axis ray to take and how many samples along it.

    ``near_rays`` is the distance to the centreline along each axis ray (rows ``2 j`` and
    ``2 j + 1``: joint ``j`` up and down), its first ``near`` samples (``near`` also marks
    "not within them"); ``d0`` the distance here. The shortest move that gets a margin
    inside the band (the attended joint's if it is no more than 1.5x as long); if no ray
    gets there, the one that gets furthest back towards the middle. Shared by the 2-D and
    the N-joint maze planners.
    """
    safe = near_rays <= max(band - margin_rad, 0.5 * band)
    reach = np.where(safe.any(axis=1), safe.argmax(axis=1), near)
    m_att = 2 * attended + int(reach[2 * attended + 1] < reach[2 * attended])
    if reach.min() < near:
        m_best = int(np.argmin(reach))
        if reach[m_att] <= 1.5 * reach[m_best]:
            m_best = m_att
        return m_best, int(reach[m_best])
    i_near = near_rays.argmin(axis=1)
    best = d0 - near_rays[np.arange(near_rays.shape[0]), i_near]
    m_best = int(np.argmax(best))
    return m_best, int(i_near[m_best])


class CorridorOpening:
    """What both maze planners (this module's two-joint one and
    :class:`~app.inputs.user.planner_nd.CorridorPlanner`) do the same way on every plan:
    notice a new leg, forget a banned ray once the user has switched joints, keep the
    headway along the corridor (``stalled``: plans without ``_HEADWAY_RAD`` of it) and,
    stalled, head for the centreline a little ahead."""

    view: MazeView
    cfg: UserModelConfig
    leg_key: object
    banned_ray: int
    best_progress: float
    stalled: int

    def _open(self, attended: int, margin_rad: float) -> tuple[bool, float, float]:
        """The start of a plan: ``(new_leg, band, forward)``, the band the rod keeps inside
        and +1 towards the turn barrier, -1 back to the start."""
        v = self.view
        key = v.leg_key
        new_leg = key != self.leg_key
        self.leg_key = key
        if new_leg or (self.banned_ray >= 0 and attended != self.banned_ray // 2):
            self.banned_ray = -1
        band = v.half_width_rad - margin_rad
        forward = 1.0 if v.target == "turn" else -1.0
        return new_leg, band, forward

    def _headway(self, new_leg: bool, forward: float, s0: float) -> None:
        """Track the furthest point along the corridor (``s0``: arc length now)."""
        if new_leg:
            self.best_progress, self.stalled = -np.inf, 0
        if forward * s0 > self.best_progress + _HEADWAY_RAD:
            self.best_progress, self.stalled = forward * s0, 0
        else:
            self.stalled += 1

    def _unstall(self, seen: np.ndarray, s0: float, forward: float, band: float, order: list[int],
                 attended: int) -> Plan:
        """Stalled: home in on the centreline 0.05 rad ahead, one joint at a time in ``order``."""
        line = self.view.centerline
        aim_pt = point_at(line, float(np.clip(s0 + forward * 0.05, 0.0, line.length)))
        return home_in(seen, aim_pt, 0.5 * band, order, attended, False, self.cfg.aim_fraction)


class MazePlanner(CorridorOpening):
    """The maze planner (module docstring), remembered for the last inputs: while
    nothing the plan depends on changed (the arm at rest, holding at a barrier) the
    same plan comes out, so it is not worked out again."""

    def __init__(self, view: MazeView, cfg: UserModelConfig) -> None:
        self.view = view
        self.cfg = cfg
        # What the person sees of the maze, precomputed: distance to the centreline
        # and progress along it, at 2 mrad resolution.
        self.field = DistanceField(view.centerline, view.lo_rad - 0.05, view.hi_rad + 0.05)
        self._seg_t = np.linspace(0.0, 1.0, 24)[:, None]
        self._ray_n = 201  # look-ahead along an axis: 0.4 rad in 2 mrad cells
        # The grid flat (row-major, cell (i, j) at i * ny + j), for the scans.
        f = self.field
        self._grid = (float(f.lo[0]), float(f.lo[1]), 1.0 / f.res, f.shape[0], f.shape[1],
                      np.ascontiguousarray(f.dist, dtype=np.float64).ravel())
        self._arc = np.ascontiguousarray(f.arc, dtype=np.float64).ravel()
        self._seg_t_flat = np.ascontiguousarray(self._seg_t.ravel())
        self._seg_t_list: list[float] = self._seg_t_flat.tolist()
        self._ray_out = np.zeros(8)
        self._near = max(2, int(0.12 / f.res))  # the way back inside: within 0.12 rad
        i = np.arange(self._near)
        self._near_i = i
        self._near_padded: tuple[np.ndarray, np.ndarray, int, int] | None = None
        """For :meth:`_near_rays`: the distance grid padded with inf, its rays' offsets (built at first use)."""
        self.compiled = _nb is not None
        """Whether the scans run compiled (numba) or as plain Python (same results)."""
        self.leg_key: object = None
        self.last_wall_d: float | None = None
        self.banned_ray = -1
        """The ray back towards the wall just left (-1: none); see the module docstring."""
        self.best_progress = -np.inf
        """The furthest the user has come along the corridor on this leg (rad of arc)."""
        self.stalled = 0
        """Plans since ``best_progress`` last grew by ``_HEADWAY_RAD``."""
        self.memo_key: tuple[object, ...] | None = None
        self._memo: tuple[Plan, object, float | None, int] = (Plan(0, 0.0, True), None, None, -1)

    def plan(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        key = (seen.tobytes(), attended, margin_rad, v.leg_key, self.leg_key, self.last_wall_d, self.banned_ray,
               self.stalled >= _STALL_PLANS)
        if key == self.memo_key:
            plan, self.leg_key, self.last_wall_d, self.banned_ray = self._memo
            self.stalled += 1
            return plan
        plan = self.plan_now(seen, attended, margin_rad)
        self.memo_key = key
        self._memo = (plan, self.leg_key, self.last_wall_d, self.banned_ray)
        return plan

    def _l_path_clear(self, seen: np.ndarray, goal: np.ndarray, first: int, band: float) -> bool:
        """Whether moving joint ``first`` to the goal's angle, then the other, stays
        within ``band`` of the centreline (24 grid samples along each leg of the L)."""
        s0, s1 = float(seen[0]), float(seen[1])
        g0, g1 = float(goal[0]), float(goal[1])
        c0, c1 = (g0, s1) if first == 0 else (s0, g1)
        if self.compiled:
            lo0, lo1, inv, nx, ny, dist = self._grid
            ts = self._seg_t_flat
            return (_nb.segment_clear(dist, lo0, lo1, inv, nx, ny, s0, s1, c0, c1, band, ts, 1)
                    and _nb.segment_clear(dist, lo0, lo1, inv, nx, ny, c0, c1, g0, g1, band, ts, 0))
        return self._segment_clear(s0, s1, c0, c1, band, 1) and self._segment_clear(c0, c1, g0, g1, band, 0)

    def _segment_clear(self, a0: float, a1: float, b0: float, b1: float, band: float, skip: int) -> bool:
        """Whether the grid cells nearest the points ``a + t (b - a)``, t in
        ``linspace(0, 1, 24)[skip:]``, are all within ``band`` of the centreline (a point
        off the grid is not). Plain floats, the same IEEE operations as
        :meth:`DistanceField.lookup` on those points, stopping at the first point out."""
        lo0, lo1, inv, nx, ny, dist = self._grid
        e0, e1 = b0 - a0, b1 - a1
        for t in self._seg_t_list[skip:]:
            f0 = (a0 + t * e0 - lo0) * inv + 0.5
            f1 = (a1 + t * e1 - lo1) * inv + 0.5
            if not (0.0 <= f0 < nx and 0.0 <= f1 < ny) or dist[int(f0) * ny + int(f1)] > band:
                return False
        return True

    def _ray_choice(self, ix: int, iy: int, thr: float, s0: float, forward: float,
                    banned: int) -> tuple[list[float], list[int]]:
        """For each of the four axis rays from cell (ix, iy) (+shoulder, -shoulder,
        +elbow, -elbow, one grid cell a sample, up to ``_ray_n``): the best advance
        along the corridor, ``forward * (arc - s0)``, before the ray first comes
        further than ``thr`` from the centreline (or leaves the grid), and the sample
        where it is (the first of equals); (0, 0) for a ray with no stretch beyond its
        start and for the ``banned`` ray. A scan over the grid stopping at the first
        cell out (compiled where numba is installed): the same values as the vectorised
        form over the whole rays."""
        _lo0, _lo1, _inv, nx, ny, dist = self._grid
        if self.compiled:
            out = self._ray_out
            _nb.ray_choice(dist, self._arc, nx, ny, ix, iy, self._ray_n, thr, s0, forward, banned, out)
            vals = out.tolist()
            return vals[:4], [int(x) for x in vals[4:]]
        arc = self._arc
        n = self._ray_n
        base = ix * ny + iy
        gains = [0.0, 0.0, 0.0, 0.0]
        idx = [0, 0, 0, 0]
        for r, (step, length) in enumerate(((ny, min(n, nx - ix)), (-ny, min(n, ix + 1)),
                                            (1, min(n, ny - iy)), (-1, min(n, iy + 1)))):
            if r == banned:
                continue
            best, bi, last, p = -np.inf, 0, length - 1, base
            for i in range(length):
                if dist[p] > thr:
                    last = i - 1
                    break
                a = forward * (arc[p] - s0)
                if a > best:
                    best, bi = a, i
                p += step
            if last > 0:
                gains[r], idx[r] = best, bi
        return gains, idx

    def _near_rays(self, ix: int, iy: int) -> np.ndarray:
        """Distance to the centreline along the four axis rays from cell (ix, iy), their
        first ``_near`` samples (inf beyond the grid): what
        :meth:`DistanceField.axis_rays` gives there (one look-up in a padded copy of the distance
        grid, as there, without the arc lengths)."""
        padded = self._near_padded
        if padded is None:  # once: the grid with n cells of inf around it, flat, and the rays' offsets
            nx, ny, n = self._grid[3], self._grid[4], self._near
            grid = np.full((nx + 2 * n, ny + 2 * n), np.inf)
            grid[n:n + nx, n:n + ny] = self._grid[5].reshape(nx, ny)
            width = ny + 2 * n
            padded = self._near_padded = (grid.ravel(), np.array([width, -width, 1, -1])[:, None] * self._near_i,
                                          width, n)
        flat, steps, width, n = padded
        # (A sample beyond the grid falls in the padding: inf, as the grid's edge is to the scan.)
        return flat.take(steps + ((ix + n) * width + iy + n))

    def plan_now(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        c = self.cfg
        line = v.centerline
        goal = v.target_rad
        new_leg, band, forward = self._open(attended, margin_rad)
        field = self.field
        res = field.res
        lo0, lo1, _inv, nx, ny, dist = self._grid
        # The grid cell nearest the seen angles: where the look-ahead rays start.
        ix = int(round((float(seen[0]) - lo0) / res))
        iy = int(round((float(seen[1]) - lo1) / res))
        on_grid = 0 <= ix < nx and 0 <= iy < ny
        if on_grid:
            d0, s0 = float(dist[ix * ny + iy]), float(self._arc[ix * ny + iy])
        else:
            d0, s0 = np.inf, 0.0
        self._headway(new_leg, forward, s0)
        inside = d0 <= band + 0.5 * margin_rad
        if inside:
            # Home in on the barrier once a one-joint-at-a-time path to it is clear of
            # the walls (the attended joint first if that path is clear).
            for first in (attended, 1 - attended):
                if self._l_path_clear(seen, goal, first, band):
                    self.stalled = 0
                    return home_in(seen, goal, v.barrier_tolerance_rad, [first, 1 - first], attended,
                                   first != attended, c.aim_fraction)
        if self.stalled >= _STALL_PLANS:
            return self._unstall(seen, s0, forward, band, [attended, 1 - attended], attended)
        if inside:
            self.last_wall_d = None
        else:
            # Touching a wall, or about to: getting back inside comes first, by the
            # shortest move along a joint axis that gets the rod a margin inside the
            # band again (the attended joint if it is no more than 1.5x as long; if no
            # move within 0.12 rad does, the one that gets furthest back towards the
            # middle) and drive it there.
            near = self._near
            Dn = self._near_rays(ix, iy) if on_grid else np.full((4, near), np.inf)
            self.last_wall_d = d0
            m_best, i_to = escape_move(Dn, near, d0, band, margin_rad, attended)
            if i_to > 0:
                j = m_best // 2
                self.banned_ray = m_best ^ 1
                return Plan(j, float(seen[j] + _RAY_SIGN[m_best] * i_to * res))
        # Along each ray: the stretch before it first comes within the margin of a wall
        # (or leaves the grid; moving along a wall is not coming closer to it: one grid
        # cell of slack), and the best advance along the corridor within it.
        if on_grid:
            gains, idx = self._ray_choice(ix, iy, max(band, d0 + res), s0, forward, self.banned_ray)
            other = 1 - attended
            pick = [(gains[2 * j], idx[2 * j], 2 * j) if gains[2 * j] >= gains[2 * j + 1]
                    else (gains[2 * j + 1], idx[2 * j + 1], 2 * j + 1) for j in (0, 1)]
            for j, keep in ((attended, True), (other, False)):
                gain, i, r = pick[j]
                if gain >= c.min_progress_rad and not (
                        keep and new_leg and pick[other][0] > 2 * gain):
                    return Plan(j, float(seen[j]) + _RAY_SIGN_F[r] * i * res)
        # Boxed in (or against a wall): head for the centreline a little ahead.
        s_aim = float(np.clip(s0 + forward * 0.05, 0.0, line.length))
        aim_pt = point_at(line, s_aim)
        err = aim_pt - seen
        j = int(np.argmax(np.abs(err)))
        return Plan(j, float(aim_pt[j]))


def point_at(line: Polyline, s: float) -> np.ndarray:
    """The point at arc length ``s`` along ``line``."""
    k = int(np.clip(np.searchsorted(line.cum, s) - 1, 0, line.seg_len.size - 1))
    t = (s - line.cum[k]) / line.seg_len[k]
    return line.a[k] + t * line.d[k]
