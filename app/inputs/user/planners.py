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

__all__ = ["Plan", "WaypointPlanner", "MazePlanner"]

# The maze planner's four look-ahead rays (DistanceField.axis_rays order): the
# joint each moves and its direction.
_RAYS = np.arange(4)
_RAY_JOINT = np.array([0, 0, 1, 1])
_RAY_SIGN = np.array([1.0, -1.0, 1.0, -1.0])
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


class MazePlanner:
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
        self._ray_cols = np.arange(self._ray_n)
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
        within ``band`` of the centreline."""
        corner = seen.copy()
        corner[first] = goal[first]
        d1, _ = self.field.lookup(seen + self._seg_t * (corner - seen))
        d2, _ = self.field.lookup(corner + self._seg_t * (goal - corner))
        return max(float(d1[1:].max()), float(d2.max())) <= band

    def plan_now(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        c = self.cfg
        line = v.centerline
        goal = v.target_rad
        key = v.leg_key
        new_leg = key != self.leg_key
        self.leg_key = key
        if new_leg or (self.banned_ray >= 0 and attended != self.banned_ray // 2):
            self.banned_ray = -1
        band = v.half_width_rad - margin_rad
        forward = 1.0 if v.target == "turn" else -1.0
        # A ray along each joint axis in each direction (the grid's own rows and
        # columns: 2 mrad apart, up to 0.4 rad).
        field = self.field
        res = field.res
        D, S, L = field.axis_rays(seen, self._ray_n)  # (4, n): +shoulder, -shoulder, +elbow, -elbow
        d0, s0 = float(D[0, 0]), float(S[0, 0])
        if new_leg:
            self.best_progress, self.stalled = -np.inf, 0
        if forward * s0 > self.best_progress + _HEADWAY_RAD:
            self.best_progress, self.stalled = forward * s0, 0
        else:
            self.stalled += 1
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
            aim_pt = point_at(line, float(np.clip(s0 + forward * 0.05, 0.0, line.length)))
            return home_in(seen, aim_pt, 0.5 * band, [attended, 1 - attended], attended, False, c.aim_fraction)
        if inside:
            self.last_wall_d = None
        else:
            # Touching a wall, or about to: getting back inside comes first, by the
            # shortest move along a joint axis that gets the rod a margin inside the
            # band again (the attended joint if it is no more than 1.5x as long; if no
            # move within 0.12 rad does, the one that gets furthest back towards the
            # middle) and drive it there.
            near = max(2, int(0.12 / res))
            Dn = D[:, :near]
            safe = Dn <= max(band - margin_rad, 0.5 * band)
            reach = np.where(safe.any(axis=1), safe.argmax(axis=1), near)
            m_att = 2 * attended + int(reach[2 * attended + 1] < reach[2 * attended])
            self.last_wall_d = d0
            if reach.min() < near:
                m_best = int(np.argmin(reach))
                if reach[m_att] <= 1.5 * reach[m_best]:
                    m_best = m_att
                i_to = int(reach[m_best])
            else:
                i_near = Dn.argmin(axis=1)
                best = d0 - D[_RAYS, i_near]
                m_best = int(np.argmax(best))
                i_to = int(i_near[m_best])
            if i_to > 0:
                j = m_best // 2
                self.banned_ray = m_best ^ 1
                return Plan(j, float(seen[j] + _RAY_SIGN[m_best] * i_to * res))
        # Along each ray: the stretch before it first comes within the margin of a wall
        # (or leaves the grid; moving along a wall is not coming closer to it: one grid
        # cell of slack), and the best advance along the corridor within it.
        bad = D > max(band, d0 + res)
        first = bad.argmax(axis=1)
        last = np.where(bad[_RAYS, first], first - 1, L - 1)
        adv = forward * (S - s0)
        adv[self._ray_cols > last[:, None]] = -np.inf
        if self.banned_ray >= 0:
            adv[self.banned_ray] = -np.inf
            last[self.banned_ray] = 0
        i = adv.argmax(axis=1)
        ok = last > 0
        gains = np.where(ok, adv[_RAYS, i], 0.0).reshape(2, 2)
        ends = np.where(ok, seen[_RAY_JOINT] + _RAY_SIGN * i * res, 0.0).reshape(2, 2)
        best_k = np.argmax(gains, axis=1)
        best_gain = gains[np.arange(2), best_k]
        other = 1 - attended
        if best_gain[attended] >= c.min_progress_rad and not (new_leg and best_gain[other] > 2 * best_gain[attended]):
            return Plan(attended, float(ends[attended, best_k[attended]]))
        if best_gain[other] >= c.min_progress_rad:
            return Plan(other, float(ends[other, best_k[other]]))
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
