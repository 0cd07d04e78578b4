"""The maze planner in the joint space of three or more joints (``corridor3``).

The same person as :class:`~app.inputs.user.planners.MazePlanner` (whose rules it
follows one for one), looking along each joint's axis in both directions: how far that
joint can move before coming within the wall margin, and how much that advances along
the corridor. It keeps the attended joint while that still advances by
``min_progress_rad``, otherwise it switches to the joint that advances most; it homes in
on a barrier once a one-joint-at-a-time path to it is clear; off the corridor, getting
back inside comes first (and the move that led there is not repeated with the same
joint until it has switched); after ``_STALL_PLANS`` plans without headway it heads for
the centreline a little ahead. The two-joint maze keeps its own planner (a precomputed
2-D distance grid, the paper's runs unchanged); here the distances are exact
projections on the centreline (:meth:`Polyline.project`) of the rays' samples, which
costs a few hundred microseconds per plan in 3-D instead of a grid of millions of cells.
"""

from __future__ import annotations

import numpy as np

from app.inputs.user.planners import _STALL_PLANS, CorridorOpening, Plan, escape_move, home_in, point_at
from app.inputs.user.profile import UserModelConfig
from app.inputs.user.view import MazeView

__all__ = ["CorridorPlanner"]

_RES_RAD = 0.002
_RAY_N = 201


class CorridorPlanner(CorridorOpening):
    """The maze planner for ``n >= 2`` joints (see the module docstring)."""

    def __init__(self, view: MazeView, cfg: UserModelConfig) -> None:
        self.view = view
        self.cfg = cfg
        n = len(view.joints)
        self.n = n
        self._lo = np.asarray(view.lo_rad) - 0.05
        self._hi = np.asarray(view.hi_rad) + 0.05
        # Ray r moves joint r // 2, + for even r, - for odd r; sample i is i * res away.
        self._ray_joint = np.repeat(np.arange(n), 2)
        self._ray_sign = np.tile([1.0, -1.0], n)
        steps = np.arange(_RAY_N) * _RES_RAD
        off = np.zeros((2 * n, _RAY_N, n))
        for r in range(2 * n):
            off[r, :, r // 2] = self._ray_sign[r] * steps
        self._offsets = off
        self._cols = np.arange(_RAY_N)
        self._seg_t = np.linspace(0.0, 1.0, 24)[:, None]
        self.leg_key: object = None
        self.banned_ray = -1
        self.best_progress = -np.inf
        self.stalled = 0
        self.memo_key: tuple[object, ...] | None = None
        self._memo: tuple[Plan, object, int] = (Plan(0, 0.0, True), None, -1)

    def plan(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        key = (seen.tobytes(), attended, margin_rad, v.leg_key, self.leg_key, self.banned_ray,
               self.stalled >= _STALL_PLANS)
        if key == self.memo_key:
            plan, self.leg_key, self.banned_ray = self._memo
            self.stalled += 1
            return plan
        plan = self.plan_now(seen, attended, margin_rad)
        self.memo_key = key
        self._memo = (plan, self.leg_key, self.banned_ray)
        return plan

    def _rays(self, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance, arc length) of every ray's samples, shape (2n, N), and each ray's
        number of samples inside the bounds (the look-ahead stops there)."""
        pts = seen[None, None, :] + self._offsets
        d, s = self.view.centerline.project(pts.reshape(-1, self.n))
        D = d.reshape(2 * self.n, _RAY_N)
        S = s.reshape(2 * self.n, _RAY_N)
        j = self._ray_joint
        room = np.where(self._ray_sign > 0, self._hi[j] - seen[j], seen[j] - self._lo[j])
        L = np.clip((room / _RES_RAD).astype(np.int64) + 1, 1, _RAY_N)
        D[self._cols[None, :] >= L[:, None]] = np.inf
        return D, S, L

    def _axis_path_clear(self, seen: np.ndarray, goal: np.ndarray, order: list[int], band: float) -> bool:
        """Whether moving the joints to the goal one at a time in ``order`` stays within
        ``band`` of the centreline."""
        a = seen.copy()
        line = self.view.centerline
        for k, j in enumerate(order):
            b = a.copy()
            b[j] = goal[j]
            d, _ = line.project(a + self._seg_t * (b - a))
            if float((d[1:] if k == 0 else d).max()) > band:
                return False
            a = b
        return True

    def plan_now(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        c = self.cfg
        n = self.n
        line = v.centerline
        goal = v.target_rad
        new_leg, band, forward = self._open(attended, margin_rad)
        D, S, L = self._rays(seen)
        d0, s0 = float(D[0, 0]), float(S[0, 0])
        self._headway(new_leg, forward, s0)
        others = [j for j in range(n) if j != attended]
        inside = d0 <= band + 0.5 * margin_rad
        if inside:
            for first in [attended, *others]:
                order = [first, *[j for j in range(n) if j != first]]
                if self._axis_path_clear(seen, goal, order, band):
                    self.stalled = 0
                    return home_in(seen, goal, v.barrier_tolerance_rad, order, attended, first != attended,
                                   c.aim_fraction)
        if self.stalled >= _STALL_PLANS:
            return self._unstall(seen, s0, forward, band, [attended, *others], attended)
        if not inside:
            # Back inside first: the shortest axis move that gets a margin inside the band
            # (the attended joint's if no more than 1.5x as long), else the one that gets
            # furthest back towards the middle.
            near = max(2, int(0.12 / _RES_RAD))
            m_best, i_to = escape_move(D[:, :near], near, d0, band, margin_rad, attended)
            if i_to > 0:
                j = m_best // 2
                self.banned_ray = m_best ^ 1
                return Plan(j, float(seen[j] + self._ray_sign[m_best] * i_to * _RES_RAD))
        # Along each ray: the stretch before it comes within the margin of a wall, and
        # the best advance along the corridor within it.
        bad = D > max(band, d0 + _RES_RAD)
        first_bad = bad.argmax(axis=1)
        rays = np.arange(2 * n)
        last = np.where(bad[rays, first_bad], first_bad - 1, L - 1)
        adv = forward * (S - s0)
        adv[self._cols[None, :] > last[:, None]] = -np.inf
        if self.banned_ray >= 0:
            adv[self.banned_ray] = -np.inf
            last[self.banned_ray] = 0
        i = adv.argmax(axis=1)
        ok = last > 0
        gains = np.where(ok, adv[rays, i], 0.0).reshape(n, 2)
        ends = np.where(ok, seen[self._ray_joint] + self._ray_sign * i * _RES_RAD, 0.0).reshape(n, 2)
        best_k = np.argmax(gains, axis=1)
        best_gain = gains[np.arange(n), best_k]
        other = max(others, key=lambda j: best_gain[j])
        if best_gain[attended] >= c.min_progress_rad and not (new_leg and best_gain[other] > 2 * best_gain[attended]):
            return Plan(attended, float(ends[attended, best_k[attended]]))
        if best_gain[other] >= c.min_progress_rad:
            return Plan(other, float(ends[other, best_k[other]]))
        s_aim = float(np.clip(s0 + forward * 0.05, 0.0, line.length))
        err = point_at(line, s_aim) - seen
        j = int(np.argmax(np.abs(err)))
        return Plan(j, float(seen[j] + err[j]))
