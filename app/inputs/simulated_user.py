"""A simulated person doing a task with toggling proportional control.

The model is closed loop on what a person observes: the joint angles (seen
``reaction_delay_s`` late), the task in front of them (waypoints, maze walls,
which barrier is next) and the joint they hear they are attending. It knows
nothing about DPCC or the predictions, and its parameters are the same in both
phases: whatever changes between phases comes from the arm.

Two layers:

* a **planner**, run every ``replan_period_s`` on the delayed observation,
  picks the joint to drive and the angle to drive it to:
  - waypoints: the instructed order of the leg ("up, then right"); keep the
    attended joint while it is off target by more than ``aim_fraction`` of the
    tolerance, then the next joint in the order that is off target;
  - maze: look along each joint's axis for how far it can move before coming
    within ``wall_margin_rad`` of a wall and how much that advances along the
    corridor; keep the attended joint while it still advances by at least
    ``min_progress_rad``, otherwise switch to the joint that advances most
    (the staircase a TPC user draws on a diagonal). Near a barrier, when the
    straight line to it is clear, home in on it like a waypoint.
* a **motor** layer turns the plan into a signal each step: proportional to the
  remaining distance (time constant ``time_constant_s``), at least
  ``min_signal`` while correcting, saturated at 1, plus Ornstein-Uhlenbeck noise
  while moving (a resting muscle is quiet). A toggle is a gesture: signal 0 for
  ``toggle_duration_s``, the toggle, then ``after_toggle_pause_s`` to hear the
  feedback and react before moving again.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from app.control.controller import UserInput
from app.tasks import MazeTask, Task, WaypointTask
from app.tasks.geometry import DistanceField, Polyline

__all__ = ["UserModelConfig", "SimulatedUser"]

# The planner's four look-ahead rays (DistanceField.axis_rays order): the joint
# each moves and its direction.
_RAYS = np.arange(4)
_RAY_JOINT = np.array([0, 0, 1, 1])
_RAY_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class UserModelConfig:
    """Parameters of the simulated user (defaults: a practised, careful person)."""

    reaction_delay_s: float = 0.2
    """Visual feedback delay: the user acts on angles this old."""
    replan_period_s: float = 0.1
    """How often the user reconsiders which joint to drive and where to."""
    time_constant_s: float = 0.4
    """Proportional closing of the error: signal = error / (time_constant * speed)."""
    min_signal: float = 0.15
    """Smallest deliberate signal (above the controller's deadband)."""
    noise_std: float = 0.06
    """Standard deviation of the signal noise while moving."""
    noise_corr_s: float = 0.3
    """Correlation time of the signal noise (Ornstein-Uhlenbeck)."""
    toggle_duration_s: float = 0.3
    """Time to make the toggle gesture (signal 0)."""
    after_toggle_pause_s: float = 0.3
    """Time to hear the feedback and react after a toggle."""
    aim_fraction: float = 0.4
    """Aim within this fraction of a target's tolerance."""
    wall_margin_rad: float = 0.012
    """Maze: keep at least this far from a wall."""
    min_progress_rad: float = 0.015
    """Maze: switch joints when the attended one advances less than this."""
    speed_rad_s: float = 0.2
    """The user's belief of full-signal speed (the TPC speed they practised with)."""
    seed: int = 0

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class SimulatedUser:
    """Produces a :class:`UserInput` per step for a task (see module docstring)."""

    def __init__(self, task: Task, rate_hz: float, config: UserModelConfig = UserModelConfig()) -> None:
        self.task = task
        self.cfg = config
        self.dt_s = 1.0 / rate_hz
        self.rng = np.random.default_rng(config.seed)
        self._normals: list[float] = []
        """Standard normal draws of ``rng``, drawn in batches (the same sequence as one
        draw at a time) and used from the end."""
        self._obs: deque[tuple[float, np.ndarray]] = deque()
        self._noise = 0.0
        self._noise_a = math.exp(-self.dt_s / config.noise_corr_s)
        self._noise_b = config.noise_std * math.sqrt(1.0 - self._noise_a**2)
        self._mode = "move"  # "move" | "toggling" | "pause"
        self._until_s = 0.0
        self._next_plan_s = -1.0
        self._joint = 0
        self._target = 0.0
        self._hold = True
        self._leg_key: object = None
        self._last_wall_d: float | None = None
        self._memo_key: tuple[object, ...] | None = None
        self._memo_plan: tuple[int, float, bool, object, float | None] = (0, 0.0, True, None, None)
        self._ray_n = 201  # maze look-ahead along an axis: 0.4 rad in 2 mrad cells
        self._ray_cols = np.arange(self._ray_n)
        if isinstance(task, MazeTask):
            self._plan = self._plan_maze
            # What the person sees of the maze, precomputed: distance to the
            # centreline and progress along it, at 2 mrad resolution.
            self._field = DistanceField(task.centerline, task.lo_rad - 0.05, task.hi_rad + 0.05)
            self._seg_t = np.linspace(0.0, 1.0, 24)[:, None]
        elif isinstance(task, WaypointTask):
            self._plan = self._plan_waypoints
        else:
            raise ValueError(f"no user model for task kind {task.kind!r}")

    # -- observation -----------------------------------------------------------
    def _observe(self, t_s: float, angles: np.ndarray) -> np.ndarray:
        self._obs.append((t_s, angles.copy()))
        cut = t_s - self.cfg.reaction_delay_s
        while len(self._obs) > 1 and self._obs[1][0] <= cut + 1e-9:
            self._obs.popleft()
        return self._obs[0][1]

    # -- the step ----------------------------------------------------------------
    def act(self, t_s: float, angles_rad: np.ndarray, attended: int) -> UserInput:
        """The user's input at ``t_s`` given the task joints' true angles."""
        seen = self._observe(t_s, np.asarray(angles_rad, dtype=np.float64))
        if self._mode == "toggling":
            if t_s >= self._until_s - 1e-9:
                self._mode = "pause"
                self._until_s = t_s + self.cfg.after_toggle_pause_s
                return UserInput(0.0, True)
            return UserInput(0.0, False)
        if self._mode == "pause":
            if t_s < self._until_s - 1e-9:
                return UserInput(0.0, False)
            self._mode = "move"
            self._next_plan_s = t_s
        if t_s >= self._next_plan_s - 1e-9:
            self._plan(t_s, seen, attended)
            self._next_plan_s = t_s + self.cfg.replan_period_s
        if self._joint != attended:
            self._mode = "toggling"
            self._until_s = t_s + self.cfg.toggle_duration_s
            self._noise = 0.0
            return UserInput(0.0, False)
        return UserInput(self._motor(seen), False)

    def _motor(self, seen: np.ndarray) -> float:
        if self._hold:
            self._noise = 0.0
            return 0.0
        err = self._target - float(seen[self._joint])
        c = self.cfg
        mag = min(1.0, max(c.min_signal, abs(err) / (c.time_constant_s * c.speed_rad_s)))
        if not self._normals:
            self._normals = self.rng.standard_normal(1024).tolist()[::-1]
        self._noise = self._noise * self._noise_a + self._noise_b * self._normals.pop()
        return max(-1.0, min(1.0, math.copysign(mag, err) + self._noise))

    # -- planners -----------------------------------------------------------------
    def _set(self, joint: int, target: float, hold: bool = False) -> None:
        self._joint, self._target, self._hold = joint, float(target), hold

    def _home_in(self, seen: np.ndarray, target: np.ndarray, tol: float, order: list[int],
                 attended: int, new_leg: bool) -> None:
        """Drive one joint at a time to ``target``; keep the attended one while it is off."""
        err = target - seen
        aim = self.cfg.aim_fraction * tol
        off = [j for j in order if abs(err[j]) > aim]
        if not off:
            # Close enough on every joint: rest, and only correct if it drifts out.
            if float(np.hypot.reduce(err)) <= tol * 0.8:
                self._set(attended, seen[attended], hold=True)
                return
            j = int(np.argmax(np.abs(err)))
            self._set(j, target[j])
            return
        j = off[0] if (new_leg or attended not in off) else attended
        self._set(j, target[j])

    def _plan_waypoints(self, t_s: float, seen: np.ndarray, attended: int) -> None:
        task: WaypointTask = self.task  # type: ignore[assignment]
        key = (len(task.circuits), task.leg_index)
        new_leg = key != self._leg_key
        self._leg_key = key
        order = [task.joints.index(j) for j in task.order]
        self._home_in(seen, task.target_rad, task.tolerance_rad, order, attended, new_leg)

    def _plan_maze(self, t_s: float, seen: np.ndarray, attended: int) -> None:
        """:meth:`_plan_maze_now`, remembered for the last inputs: while nothing the
        plan depends on changed (the arm at rest, holding at a barrier: ~40% of the
        plans) the same plan comes out, so it is not worked out again."""
        task: MazeTask = self.task  # type: ignore[assignment]
        key = (seen.tobytes(), attended, task.target, len(task.circuits), self._leg_key, self._last_wall_d)
        if key == self._memo_key:
            self._joint, self._target, self._hold, self._leg_key, self._last_wall_d = self._memo_plan
            return
        self._plan_maze_now(t_s, seen, attended)
        self._memo_key = key
        self._memo_plan = (self._joint, self._target, self._hold, self._leg_key, self._last_wall_d)

    def _plan_maze_now(self, t_s: float, seen: np.ndarray, attended: int) -> None:
        task: MazeTask = self.task  # type: ignore[assignment]
        c = self.cfg
        line = task.centerline
        goal = task.target_rad
        key = (len(task.circuits), task.target)
        new_leg = key != self._leg_key
        self._leg_key = key
        band = task.half_width_rad - c.wall_margin_rad
        forward = 1.0 if task.target == "turn" else -1.0
        # A ray along each joint axis in each direction (the grid's own rows and
        # columns: 2 mrad apart, up to 0.4 rad).
        field = self._field
        res = field.res
        n = self._ray_n
        D, S, L = field.axis_rays(seen, n)  # (4, n): +shoulder, -shoulder, +elbow, -elbow
        d0, s0 = float(D[0, 0]), float(S[0, 0])
        if d0 <= band + 0.5 * c.wall_margin_rad:
            self._last_wall_d = None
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
            drifting = self._last_wall_d is not None and d0 > self._last_wall_d + 1e-4
            if d0 <= task.half_width_rad and not drifting and best[m_att] >= 0.7 * best[m_best]:
                m_best = m_att
            self._last_wall_d = d0
            if best[m_best] > 0.0:
                j = m_best // 2
                self._set(j, seen[j] + where[m_best])
                return
        # Home in on the barrier once the straight line to it is clear of the walls.
        d_line, _ = field.lookup(seen + self._seg_t * (goal - seen))
        if d_line[1:].max() <= band:
            self._home_in(seen, goal, task.barrier_tolerance_rad, [attended, 1 - attended], attended, False)
            return
        # Along each ray: the stretch before it first comes within the margin of a wall
        # (or leaves the grid), and the best advance along the corridor within it.
        bad = D > max(band, d0 + 1e-9)
        first = bad.argmax(axis=1)
        last = np.where(bad[_RAYS, first], first - 1, L - 1)
        adv = forward * (S - s0)
        adv[self._ray_cols > last[:, None]] = -np.inf
        i = adv.argmax(axis=1)
        ok = last > 0
        gains = np.where(ok, adv[_RAYS, i], 0.0).reshape(2, 2)
        ends = np.where(ok, seen[_RAY_JOINT] + _RAY_SIGN * i * res, 0.0).reshape(2, 2)
        best_k = np.argmax(gains, axis=1)
        best_gain = gains[np.arange(2), best_k]
        other = 1 - attended
        if best_gain[attended] >= c.min_progress_rad and not (new_leg and best_gain[other] > 2 * best_gain[attended]):
            self._set(attended, ends[attended, best_k[attended]])
        elif best_gain[other] >= c.min_progress_rad:
            self._set(other, ends[other, best_k[other]])
        else:
            # Boxed in (or against a wall): head for the centreline a little ahead.
            s_aim = float(np.clip(s0 + forward * 0.05, 0.0, line.length))
            aim_pt = _point_at(line, s_aim)
            err = aim_pt - seen
            j = int(np.argmax(np.abs(err)))
            self._set(j, aim_pt[j])


def _point_at(line: Polyline, s: float) -> np.ndarray:
    """The point at arc length ``s`` along ``line``."""
    k = int(np.clip(np.searchsorted(line.cum, s) - 1, 0, line.seg_len.size - 1))
    t = (s - line.cum[k]) / line.seg_len[k]
    return line.a[k] + t * line.d[k]
