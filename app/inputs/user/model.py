"""A simulated person doing a task with toggling proportional control.

Closed loop on what a person observes: the joint angles (seen
``reaction_delay_s`` late), the task in front of them (a read-only
:mod:`view <app.inputs.user.view>`: geometry and the next target, no mode, no
phase, no predictions) and the joint they hear they are attending. Its
parameters are the same in every phase: whatever changes between phases comes
from the arm.

Each step (``act``) is one of five states:

* **move**: every ``replan_period_s`` a :mod:`planner <app.inputs.user.planners>`
  picks the joint and the angle to drive it to, from the user's belief of the
  angles (:class:`~app.inputs.user.motor.ForwardModel`); the
  :mod:`motor layer <app.inputs.user.motor>` makes the signal. While moving, an
  attention lapse starts with hazard ``lapse_rate_per_min`` (stop, look, resume).
* **toggling**: the plan needs another joint: signal 0 for an exponential
  hesitation (mean ``hesitation_s``) plus the gesture ``toggle_duration_s``, then
  the toggle. With ``toggle_fail_prob`` it does not register (the user hears
  nothing and tries again); with ``double_toggle_prob`` it registers twice
  (toggled past the joint: they hear the wrong one and toggle again).
* **pause**: ``after_toggle_pause_s`` to hear the feedback and react;
* **lapse**: signal 0 for an exponential time (mean ``lapse_mean_s``);
* **slip**: while holding still at a target, with hazard ``hold_slip_rate_per_min``
  the attended joint twitches (``slip_signal`` of a random sign for ``slip_s``):
  the user sees it late and corrects; if it left the zone the hold restarts.

Attention drifts (an Ornstein-Uhlenbeck process on the log of a factor ``m``,
sd ``attention_sd``, correlation ``attention_corr_s``): hesitations and lapses
last ``m`` times longer and come ``m`` times as often, and peak effort is
``max_signal / m``. Fatigue (``fatigue_per_hour``) grows delay, noise and
hesitation over the session. In the maze the wall margin varies from leg to
leg (``wall_margin_sd``). Everything random comes from one generator seeded by
``seed``.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from app.control.controller import UserInput
from app.inputs.user.lag import ArmLagLearner
from app.inputs.user.motor import ForwardModel, Gain, MotorNoise
from app.inputs.user.planner_nd import CorridorPlanner
from app.inputs.user.planners import MazePlanner, Plan, WaypointPlanner
from app.inputs.user.profile import UserModelConfig
from app.inputs.user.view import MazeView, TaskView, view_of
from app.tasks import Task

__all__ = ["SimulatedUser"]

_F64 = np.dtype(np.float64)

_new_tuple = tuple.__new__
_REST = UserInput(0.0, False)
_TOGGLE = UserInput(0.0, True)


class SimulatedUser:
    """Produces a :class:`UserInput` per step for a task (see module docstring)."""

    def __init__(self, task: Task | TaskView, rate_hz: float, config: UserModelConfig | None = None) -> None:
        config = UserModelConfig() if config is None else config
        self.view = view_of(task)
        self.cfg = c = config
        self.dt_s = 1.0 / rate_hz
        self.rng = np.random.default_rng(config.seed)
        self._normals: list[float] = []
        self._uniforms: list[float] = []
        self._obs: deque[tuple[float, np.ndarray]] = deque()
        self.forward = ForwardModel(c.speed_rad_s, c.forward_model_gain, self.dt_s)
        self.noise = MotorNoise(c, self.dt_s)
        self.gain = Gain(c)
        self.arm_lag = ArmLagLearner(self.dt_s)
        self.planner: MazePlanner | CorridorPlanner | WaypointPlanner
        if isinstance(self.view, MazeView):
            # Two joints: the paper's maze planner; more: the same rules in N-D (planner_nd).
            self.planner = (MazePlanner(self.view, c) if len(self.view.joints) == 2
                            else CorridorPlanner(self.view, c))
            self._margin_max = 0.5 * self.view.half_width_rad
        else:
            self.planner = WaypointPlanner(self.view, c)
            self._margin_max = 0.0
        self.mode = "move"  # "move" | "toggling" | "pause" | "lapse" | "slip"
        self._until_s = 0.0
        self._next_plan_s = -1.0
        self.plan = Plan(0, 0.0, True)
        self._extra_toggle = False
        self._att_log = 0.0
        self._att_a = math.exp(-self.dt_s / c.attention_corr_s)
        self._att_b = c.attention_sd * math.sqrt(1.0 - self._att_a**2)
        self._leg_key: object = None
        self.margin_rad = c.wall_margin_rad
        self._lapse_hazard = c.lapse_rate_per_min / 60.0 * self.dt_s
        self._slip_hazard = c.hold_slip_rate_per_min / 60.0 * self.dt_s
        self._slip_u = 0.0
        self._tiring = c.fatigue_per_hour > 0.0  # (no fatigue: the factor is exactly 1)

    # -- random numbers, drawn in batches ----------------------------------------
    def _normal(self) -> float:
        if not self._normals:
            self._normals = self.rng.standard_normal(1024).tolist()
        return self._normals.pop()

    def _uniform(self) -> float:
        if not self._uniforms:
            self._uniforms = self.rng.random(1024).tolist()
        return self._uniforms.pop()

    def _exponential(self, mean_s: float) -> float:
        return -mean_s * math.log(1.0 - self._uniform()) if mean_s > 0.0 else 0.0

    # -- observation -------------------------------------------------------------
    def _observe(self, t_s: float, angles: np.ndarray, delay_s: float) -> np.ndarray:
        """What the user sees at ``t_s``: the angles ``delay_s`` old (``angles`` is copied)."""
        obs = self._obs
        # (A float64 array's own copy: what np.array(angles, dtype=float64) makes, for less.)
        obs.append((t_s, angles.copy() if type(angles) is np.ndarray and angles.dtype is _F64
                    else np.array(angles, dtype=np.float64)))
        cut = t_s - delay_s + 1e-9
        while len(obs) > 1 and obs[1][0] <= cut:
            obs.popleft()
        seen_t, seen = obs[0]
        lag = self.arm_lag
        if lag.waiting_since_s >= 0.0:
            lag.observe(seen_t, seen)
        return seen

    @property
    def attention(self) -> float:
        """The attention factor ``m`` (1: as the profile; > 1: distracted)."""
        return math.exp(self._att_log)

    # -- the step ----------------------------------------------------------------
    def act(self, t_s: float, angles_rad: np.ndarray, attended: int) -> UserInput:
        """The user's input at ``t_s`` given the task joints' angles (as they see them)
        and the joint they heard they attend."""
        c = self.cfg
        fat = c.fatigue(t_s) if self._tiring else 1.0
        delay = c.reaction_delay_s * fat
        seen = self._observe(t_s, angles_rad, delay)
        if self._att_b > 0.0:
            normals = self._normals
            z = normals.pop() if normals else self._normal()
            self._att_log = self._att_log * self._att_a + self._att_b * z
        mode = self.mode
        if mode == "toggling":
            if t_s < self._until_s - 1e-9:
                return _REST
            self._start_pause(t_s)
            r = self._uniform()
            if r < c.toggle_fail_prob:
                return _REST
            self._extra_toggle = r < c.toggle_fail_prob + c.double_toggle_prob
            return _TOGGLE
        if mode == "slip":
            if t_s < self._until_s - 1e-9:
                self.arm_lag.command(t_s, attended, self._slip_u, False)
                return UserInput(self._slip_u, False)
            self.mode = "move"
        elif mode != "move":
            if self._extra_toggle:
                self._extra_toggle = False
                self._start_pause(t_s)  # the second announcement is heard out too
                return _TOGGLE
            if t_s < self._until_s - 1e-9:
                return _REST
            self.mode = "move"
            self._next_plan_s = t_s
        m = math.exp(self._att_log)  # the attention factor
        if self._lapse_hazard > 0.0 and not self.plan.hold and self._uniform() < self._lapse_hazard * m:
            self.mode = "lapse"
            self._until_s = t_s + self._exponential(c.lapse_mean_s * m)
            self.noise.rest()
            return _REST
        # The whole loop's delay as the user has come to know it: their own and the arm's.
        loop_delay = delay + self.arm_lag.lag_s
        forward = self.forward
        forward.forget(t_s, loop_delay)
        if t_s >= self._next_plan_s - 1e-9:
            key = self.view.leg_key
            if key != self._leg_key:
                self._leg_key = key
                self._new_leg()
            self.plan = self.planner.plan(seen, attended, self.margin_rad)
            self._next_plan_s = t_s + c.replan_period_s
        plan = self.plan
        if plan.joint != attended:
            self.mode = "toggling"
            self._until_s = t_s + c.toggle_duration_s + self._exponential(c.hesitation_s * m * fat)
            self.noise.rest()
            return _REST
        if plan.hold:
            self.noise.rest()
            if self._slip_hazard > 0.0 and self._uniform() < self._slip_hazard:
                self.mode = "slip"
                self._until_s = t_s + c.slip_s
                self._slip_u = math.copysign(c.slip_signal, self._uniform() - 0.5)
                self.arm_lag.command(t_s, attended, self._slip_u, False)
                return UserInput(self._slip_u, False)
            return _REST
        belief = float(seen[attended])
        d = forward.displacement_of(attended)
        if d != 0.0:
            belief += d
        u = self.gain.signal(plan.target_rad - belief, loop_delay, min(1.0, c.max_signal / m))
        forward.record(t_s, attended, u)
        out = self.noise.apply(u, self._normal(), fat)
        self.arm_lag.command(t_s, attended, out, True)
        return _new_tuple(UserInput, (out, False))  # UserInput(out, False) without its __new__'s frame

    def _start_pause(self, t_s: float) -> None:
        self.mode = "pause"
        self._until_s = t_s + self.cfg.after_toggle_pause_s

    def _new_leg(self) -> None:
        """A new leg of the task: in the maze, this leg's wall margin."""
        c = self.cfg
        if self._margin_max > 0.0:
            z = self._normal()
            self.margin_rad = min(self._margin_max, c.wall_margin_rad * math.exp(c.wall_margin_sd * z))
