"""Learned arbitration between assistance ingredients: a contextual bandit over stretches.

The paper (Sherstan et al. 2015, sec. V) suggests learning the choice of horizon or
ingredient "with the toggles as the reward signal". Measured here: the confidence gate
alone wins on the mazes (few wall contacts), the rest term on waypoint circuits (fewer
toggles); neither on both. :class:`IngredientArbiter` learns which one to use where.

**Decisions per stretch.** A stretch is the motion between two dwells (the arm at rest
for ``dwell_steps`` steps in a row, as in :mod:`app.learning.rest`). At each dwell the
arbiter closes the stretch that ended and picks the ingredient (the *arm*, ``0..n_arms-1``)
for the next one; the arm is held for the whole stretch, so the cost of the stretch is
the cost of that choice.

**Cost** of a stretch (lower is better; all observable, nothing about the task):

    C = toggles + undo_weight * undos + step_cost * steps

``toggles`` the user's toggles in it, ``steps`` its length (time), ``undos`` the times the
user drove a joint against the direction the machine last moved it (the user taking back
what the assistance did: pulling the elbow back into a corridor, or back onto a waypoint).
Per joint ``m_j`` = the sign of the last command the machine sent while ``j`` was
unattended; when the user drives ``j`` with signal ``u``: an undo if ``m_j u < 0``, then
``m_j = 0`` (each machine motion is taken back at most once).

**Context** of a stretch: where it starts, the last two dwell places (normalised angles,
the rest predictor's memory), tile-coded (``n_tilings`` tilings of width ``width``), plus
one always-active global slot. Per slot and arm the learner keeps the sum of the costs
and the count of stretches (every-visit Monte Carlo of a one-step bandit: the estimate is
a sample mean). For the context's tiles ``i`` and arm ``a``:

    n_a = sum_i N[i, a] / n_tilings,   m_a = sum_i S[i, a] / sum_i N[i, a]
    Q_a = (n_a m_a + k g_a) / (n_a + k)          (g_a = S[global, a] / N[global, a]:
                                                  shrinkage toward the arm's mean anywhere)

and the choice is ``argmin_a Q_a - explore * sqrt(log(1 + sum_b n_b) / (n_a + 1))`` (a
lower confidence bound on the cost: UCB1 for costs), an arm never tried anywhere first
(the lowest index first). Deterministic; no randomness needed. Pure numpy, no I/O;
checkpointable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.learning.tiles import TileCoder

__all__ = ["ArbiterPolicy", "IngredientArbiter", "NO_ARM"]

NO_ARM = -1
"""No ingredient chosen yet (before the first dwell, or while the arbiter is not in use)."""


@dataclass(frozen=True)
class ArbiterPolicy:
    """How the arbiter scores and chooses (the arbitrating strategy's parameters)."""

    n_arms: int = 2
    undo_weight: float = 1.0
    """Cost of one undo, in toggles."""
    step_cost: float = 0.0
    """Cost of one step of a stretch, in toggles (time weight per second / rate)."""
    explore: float = 1.0
    """Width of the confidence bound, in toggles (0: greedy)."""
    prior_stretches: float = 2.0
    """k: pseudo-count of the shrinkage toward the arm's global mean."""
    direct_toggles: float = 0.0
    """A context whose stretches took at most this many toggles on average (any arm, the
    training phase included) is *direct* and gets ``direct_arm`` without a contest (0: off)."""
    direct_arm: int = 1
    """The arm of a direct context."""
    staircase_arm: int = -1
    """The arm of every other context (-1: the arms contest it, by their learned costs)."""


class IngredientArbiter:
    """Per-stretch choice of an ingredient from its learned cost (see module docstring).

    Args:
        n_joints: controlled joints.
        n_arms: ingredients to choose among (the most any policy may use).
        dwell_steps: steps at rest in a row that end a stretch.
        n_tilings, width, memory_size, seed: the context's tile coder (inputs: the last two
            dwell places, normalised).
        max_steps: a stretch this long is closed (and learned from) without a dwell.
    """

    def __init__(self, n_joints: int, *, n_arms: int = 4, dwell_steps: int = 60, n_tilings: int = 8,
                 width: float = 0.25, memory_size: int = 4096, seed: int = 13, max_steps: int = 1800) -> None:
        if n_arms < 1 or dwell_steps < 1 or max_steps < 1:
            raise ValueError("n_arms, dwell_steps and max_steps must be >= 1")
        self.n_joints, self.n_arms = int(n_joints), int(n_arms)
        self.dwell_steps, self.max_steps = int(dwell_steps), int(max_steps)
        self.coder = TileCoder(2 * self.n_joints, n_tilings, memory_size, width=width, seed=seed)
        self.n_tilings = int(n_tilings)
        self.global_slot = int(memory_size)
        self.cost_sum = np.zeros((memory_size + 1, self.n_arms))
        self.count = np.zeros((memory_size + 1, self.n_arms))
        self.toggle_sum = np.zeros(memory_size + 1)
        self.stretches = np.zeros(memory_size + 1)
        """Toggles and stretches seen from each slot whatever the arm (TPC included)."""
        self.arm = NO_ARM
        """The ingredient of the stretch in progress."""
        self._context = np.zeros(self.n_tilings + 1, dtype=np.int64)
        self._still = 0
        self._toggles = 0
        self._undos = 0
        self._steps = 0
        self._started = False
        """A dwell has been seen (the stretch in progress has a context)."""
        self.machine_dir = np.zeros(self.n_joints)
        """Sign of the machine's last command to each joint while unattended (0: none, or taken back)."""

    # -- estimates --------------------------------------------------------------------------
    def context(self, dwells01: np.ndarray) -> np.ndarray:
        """Slots of a context: the dwells' tiles and the global slot."""
        tiles = self.coder.indices(np.fmin(np.fmax(np.asarray(dwells01, dtype=np.float64), 0.0), 1.0))
        return np.concatenate([tiles, [self.global_slot]]).astype(np.int64)

    def estimate(self, slots: np.ndarray, policy: ArbiterPolicy) -> tuple[np.ndarray, np.ndarray]:
        """(Q_a, n_a) for the arms ``0..policy.n_arms-1`` at a context (module docstring)."""
        k = policy.n_arms
        tiles, g = slots[:-1], slots[-1]
        s = self.cost_sum[tiles, :k].sum(axis=0)
        c = self.count[tiles, :k].sum(axis=0)
        n = c / self.n_tilings
        g_mean = np.where(self.count[g, :k] > 0, self.cost_sum[g, :k] / np.maximum(self.count[g, :k], 1.0), 0.0)
        local = np.where(c > 0, s / np.maximum(c, 1e-12), g_mean)
        prior = policy.prior_stretches
        q = (n * local + prior * g_mean) / np.maximum(n + prior, 1e-12)
        return q, n

    def stretch_toggles(self, slots: np.ndarray, prior: float) -> float:
        """Mean toggles of a stretch from this context, any arm (shrunk toward the global mean)."""
        tiles, g = slots[:-1], slots[-1]
        g_mean = self.toggle_sum[g] / self.stretches[g] if self.stretches[g] > 0 else 0.0
        n = float(self.stretches[tiles].sum()) / self.n_tilings
        local = float(self.toggle_sum[tiles].sum()) / n / self.n_tilings if n > 0 else g_mean
        return (n * local + prior * g_mean) / max(n + prior, 1e-12)

    def choose(self, slots: np.ndarray, policy: ArbiterPolicy) -> int:
        """The arm for a stretch starting at this context."""
        if policy.direct_toggles > 0.0 and self.stretches[self.global_slot] > 0 \
                and self.stretch_toggles(slots, policy.prior_stretches) <= policy.direct_toggles:
            return int(policy.direct_arm)
        if policy.staircase_arm >= 0:
            return int(policy.staircase_arm)
        k = policy.n_arms
        untried = np.flatnonzero(self.count[self.global_slot, :k] == 0)
        if untried.size:
            return int(untried[0])
        q, n = self.estimate(slots, policy)
        bonus = policy.explore * np.sqrt(math.log(1.0 + float(n.sum())) / (n + 1.0))
        return int(np.argmin(q - bonus))

    # -- one step -----------------------------------------------------------------------------
    def step(self, dwells01: np.ndarray, *, moved: bool, toggled: bool, attended: int, signal: float,
             sent_rad_s: np.ndarray, policy: ArbiterPolicy | None, learning: bool = True) -> int:
        """Account for the last step and return the arm in force.

        ``dwells01``: the rest predictor's last two dwell places after this step (its
        memory); ``moved`` / ``toggled``: the last command sent moved a joint / was a
        toggle; ``attended`` and ``signal``: the joint the user drove and their signal;
        ``sent_rad_s``: the velocities the backend got. ``policy`` None: the arbiter is not
        in use (no arm is chosen: :data:`NO_ARM`, and no arm's cost is learned; the toggles
        per stretch are, while ``learning``).
        """
        if not learning:
            return self.arm
        sent = np.asarray(sent_rad_s, dtype=np.float64)
        if signal != 0.0:
            if self.machine_dir[attended] * signal < 0.0:
                self._undos += 1
            self.machine_dir[attended] = 0.0
        others = np.arange(self.n_joints) != attended
        moving = others & (np.abs(sent) > 1e-9)
        self.machine_dir[moving] = np.sign(sent[moving])
        self._toggles += int(toggled)
        self._steps += 1
        self._still = 0 if moved else self._still + 1
        if self._still == self.dwell_steps or self._steps >= self.max_steps:
            self._close(policy)
            self._context = self.context(dwells01)
            self.arm = NO_ARM if policy is None else self.choose(self._context, policy)
        elif policy is None:
            self.arm = NO_ARM
        elif self.arm == NO_ARM and self._started:
            # The arbiter just came into use mid-stretch (e.g. the assisted phase began):
            # choose for the stretch in progress from where it started.
            self.arm = self.choose(self._context, policy)
        return self.arm

    def _close(self, policy: ArbiterPolicy | None) -> None:
        """Learn the cost of the stretch that just ended (if an arm was in force) and start anew."""
        if self._started:
            self.toggle_sum[self._context] += self._toggles
            self.stretches[self._context] += 1.0
        self._started = True
        if policy is not None and 0 <= self.arm < self.n_arms:
            cost = self._toggles + policy.undo_weight * self._undos + policy.step_cost * self._steps
            self.cost_sum[self._context, self.arm] += cost
            self.count[self._context, self.arm] += 1.0
        self._toggles = self._undos = self._steps = 0

    # -- checkpoints ------------------------------------------------------------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        return {"cost_sum": self.cost_sum.copy(), "count": self.count.copy(), "context": self._context.copy(),
                "toggle_sum": self.toggle_sum.copy(), "stretches": self.stretches.copy(),
                "machine_dir": self.machine_dir.copy(),
                "counters": np.array([self.arm, self._still, self._toggles, self._undos, self._steps,
                                      int(self._started)], dtype=np.int64)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        cs, cn = np.asarray(state["cost_sum"], dtype=np.float64), np.asarray(state["count"], dtype=np.float64)
        ctx, md = np.asarray(state["context"]), np.asarray(state["machine_dir"], dtype=np.float64)
        c = np.asarray(state["counters"]).astype(np.int64)
        ts, st = np.asarray(state["toggle_sum"], dtype=np.float64), np.asarray(state["stretches"], dtype=np.float64)
        if cs.shape != self.cost_sum.shape or cn.shape != self.count.shape or ctx.shape != self._context.shape \
                or md.shape != self.machine_dir.shape or c.shape != (6,) or ts.shape != self.toggle_sum.shape \
                or st.shape != self.stretches.shape:
            raise ValueError("arbiter arrays do not fit")
        if ctx.dtype.kind not in "iu" or int(ctx.min()) < 0 or int(ctx.max()) > self.global_slot \
                or not NO_ARM <= int(c[0]) < self.n_arms or int(c[1:].min()) < 0 or float(cn.min()) < 0.0 \
                or float(st.min()) < 0.0:
            raise ValueError("arbiter counters out of range")
        self.cost_sum, self.count = cs.copy(), cn.copy()
        self._context, self.machine_dir = ctx.astype(np.int64), md.copy()
        self.toggle_sum, self.stretches = ts.copy(), st.copy()
        self.arm, self._still, self._toggles, self._undos, self._steps = (int(x) for x in c[:5])
        self._started = bool(c[5])
