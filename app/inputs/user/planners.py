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
  rule a noisy user can shuttle between a wall and the move towards it).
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
        self.memo_key: tuple[object, ...] | None = None
        self._memo: tuple[Plan, object, float | None, int] = (Plan(0, 0.0, True), None, None, -1)

    def plan(self, seen: np.ndarray, attended: int, margin_rad: float) -> Plan:
        v = self.view
        key = (seen.tobytes(), attended, margin_rad, v.leg_key, self.leg_key, self.last_wall_d, self.banned_ray)
        if key == self.memo_key:
            plan, self.leg_key, self.last_wall_d, self.banned_ray = self._memo
            return plan
        plan = self.plan_now(seen, attended, margin_rad)
        self.memo_key = key
        self._memo = (plan, self.leg_key, self.last_wall_d, self.banned_ray)
        return plan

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
        if d0 <= band + 0.5 * margin_rad:
            self.last_wall_d = None
        else:
            # Touching a wall, or about to: getting back inside comes first. Take the
            # joint that brings the rod furthest back towards the middle (keeping the
            # attended one if it does nearly as well) and drive it there.
            near = max(2, int(0.12 / res))
            i_near = D[:, :near].argmin(axis=1)
            best = d0 - D[_RAYS, i_near]
            where = _RAY_SIGN * i_near * res
            m_best = int(np.argmax(best))
            m_att = 2 * attended + int(best[2 * attended + 1] > best[2 * attended])
            # Keep the attended joint only while the rod is not already on the wall
            # and not drifting further out (then something else is carrying it away).
            drifting = self.last_wall_d is not None and d0 > self.last_wall_d + 1e-4
            if d0 <= v.half_width_rad and not drifting and best[m_att] >= 0.7 * best[m_best]:
                m_best = m_att
            self.last_wall_d = d0
            if best[m_best] > 0.0:
                j = m_best // 2
                self.banned_ray = m_best ^ 1
                return Plan(j, float(seen[j] + where[m_best]))
        # Home in on the barrier once the straight line to it is clear of the walls.
        d_line, _ = field.lookup(seen + self._seg_t * (goal - seen))
        if d_line[1:].max() <= band:
            return home_in(seen, goal, v.barrier_tolerance_rad, [attended, 1 - attended], attended, False,
                           c.aim_fraction)
        # Along each ray: the stretch before it first comes within the margin of a wall
        # (or leaves the grid), and the best advance along the corridor within it.
        bad = D > max(band, d0 + 1e-9)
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
