"""Where the arm will next come to rest: an option-style prediction learned by Monte Carlo.

A GVF whose discount is 1 while the arm moves and 0 once it has rested for
``dwell_steps`` steps in a row (the option "move until the next dwell"), with the
joint angles as the cumulant at termination: its value in state ``s_t`` is the angle
at which the arm will next dwell,

    R_j(s_t) = E[ theta_{j, T} | s_t ],   T = the first step >= t at which the arm has
                                           been at rest for ``dwell_steps`` steps,

that is, on a waypoint circuit the next waypoint (the user holds each one), on a maze
the next barrier. Two more outcomes of the same option are learned alongside: whether
the user gets there with at most ``few_toggles`` toggles (``D``, the probability that the
stretch is "direct": 1 on a waypoint leg, 0 on a maze's staircase; a bounded outcome,
so its tile-coded estimate does not overshoot the way a toggle count does) and the
squared error of ``R`` (its spread, a confidence term like :mod:`app.learning.variance`).

With ``gamma = 1`` until a termination that is observed, the return is known exactly
when the dwell begins, so the learner is every-visit Monte Carlo (TD(1)): the steps of
the current stretch of motion are kept (their active tiles and angles, at most
``max_steps``), and at the dwell each is moved toward its outcome,

    w <- w + alpha (y_t - w^T phi_t) phi_t,      y_t = (theta_T, 1[toggles in (t, T] <= few_toggles]),
    s_i <- s_i + alpha ((theta_T - R(s_t))^2 - s_i)   for every active tile i,

the spread being ``sqrt(median_i s_i)`` over the active tiles (a tile never learned from
keeps its initial 1 rad^2, so an unfamiliar state has a large spread; the median, so that
a few fresh tiles of a familiar state do not).

A stretch longer than ``max_steps`` keeps only its last ``max_steps`` steps. Steps while
dwelling are not learned from (the arm is where it rests). The features are a tile
coding (finer than the paper's coarse tiles, like :mod:`app.learning.visits`) of the
normalised angles and of the last two places the arm dwelled: on a circuit the next
rest is fixed along a whole stretch given where the arm came from (and, at a place
visited on the way out and back, from where before that), so it is one constant per
stretch and is remembered to a few mrad; the angles' traces would drift through a
dwell and blur it. A count per tile says how familiar the state is.
``R`` starts at 0 with a spread of 1 rad: a strategy gates it by the visit counts and
by its spread. Pure numpy, no I/O; checkpointable (including the stretch in progress).
"""

from __future__ import annotations

import numpy as np

from app.learning.tiles import TileCoder

__all__ = ["RestPredictor"]


class RestPredictor:
    """Next-dwell angles, the chance of a direct stretch and the spread (see module docstring).

    Args:
        n_joints: controlled joints.
        dwell_steps: steps at rest in a row that end a stretch of motion (a dwell).
        n_tilings: tilings of the coder (active tiles per step).
        width: tile width in normalised units.
        alpha: step size (divided by ``n_tilings`` internally).
        max_steps: longest stretch kept for the Monte Carlo update.
        memory_size: hash memory of the coder.
        seed: hash salt.
        few_toggles: a stretch with at most this many toggles to go is direct.
        same_place: a dwell within this distance (normalised units, per joint) of the last
            one is the same place (the history of dwells does not move on).
    """

    def __init__(self, n_joints: int, *, dwell_steps: int = 60, n_tilings: int = 16, width: float = 0.25,
                 alpha: float = 0.2, max_steps: int = 1800, memory_size: int = 8192, seed: int = 11,
                 few_toggles: int = 2, same_place: float = 0.05) -> None:
        if dwell_steps < 1 or max_steps < 1:
            raise ValueError("dwell_steps and max_steps must be >= 1")
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        self.n_joints = int(n_joints)
        self.same_place = float(same_place)
        self.few_toggles = int(few_toggles)
        self.coder = TileCoder(3 * self.n_joints, n_tilings, memory_size, width=width, seed=seed)
        self.dwell_steps = int(dwell_steps)
        self.max_steps = int(max_steps)
        self.alpha = float(alpha) / n_tilings
        self.sq_rate = float(alpha)
        n_out = self.n_joints + 1
        self.w = np.zeros((memory_size, n_out))
        """Weights of ``(R_1..R_n, D)``."""
        self.s = np.ones((memory_size, self.n_joints))
        """Mean squared error of ``R`` per tile (starting at a spread of 1 rad: unknown)."""
        self._n_tiles = int(n_tilings)
        self._tiles = np.zeros((self.max_steps, self._n_tiles), dtype=np.int64)
        self._toggles = np.zeros(self.max_steps, dtype=np.int64)
        """Toggles so far in the stretch, at each kept step."""
        self._len = 0
        self._start = 0
        """Ring buffer of the stretch: ``_len`` steps from index ``_start``."""
        self._count = 0
        """Toggles since the stretch began."""
        self._still = 0
        """Steps at rest in a row."""
        self.dwells = np.zeros(2 * self.n_joints)
        """Normalised angles of the last and the one-before-last dwell."""
        self.counts = np.zeros(memory_size)
        """Learning visits per tile."""

    def features(self, x_rad01: np.ndarray) -> np.ndarray:
        """Active tiles for the normalised angles ``x_rad01`` (in [0, 1]) and the last dwells."""
        return self.coder.indices(np.concatenate([np.asarray(x_rad01, dtype=np.float64), self.dwells]))

    def predict(self, tiles: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, float]:
        """(rest angles R, chance D of a direct stretch, spread of R, mean visit count) at ``tiles``."""
        out = self.w[tiles].sum(axis=0)
        sq = np.median(self.s[tiles], axis=0)
        return out[: self.n_joints], float(out[self.n_joints]), np.sqrt(sq), float(self.counts[tiles].mean())

    def step(self, tiles: np.ndarray, angles_rad: np.ndarray, x_rad01: np.ndarray, *, moved: bool,
             toggled: bool, learning: bool = True) -> None:
        """One step: the state's tiles, its angles (rad and normalised), whether the arm was
        commanded to move into it (False: at rest) and whether the user toggled on the way."""
        if toggled:
            self._count += 1
        self._still = 0 if moved else self._still + 1
        if self._still >= self.dwell_steps:
            if self._still == self.dwell_steps:
                if learning and self._len:
                    self._learn(np.asarray(angles_rad, dtype=np.float64))
                n = self.n_joints
                here = np.fmin(np.fmax(np.asarray(x_rad01, dtype=np.float64), 0.0), 1.0)
                if float(np.abs(here - self.dwells[:n]).max()) > self.same_place:
                    # A new place (a dwell after a small correction is the same one).
                    self.dwells[n:] = self.dwells[:n]
                    self.dwells[:n] = here
            self._len, self._start, self._count = 0, 0, 0
            return
        if not learning:
            return
        i = (self._start + self._len) % self.max_steps
        if self._len == self.max_steps:
            self._start = (self._start + 1) % self.max_steps
        else:
            self._len += 1
        self._tiles[i] = tiles
        self._toggles[i] = self._count

    def _learn(self, rest_rad: np.ndarray) -> None:
        """Move every kept step toward the stretch's outcome (module docstring)."""
        n = self.n_joints
        idx = (self._start + np.arange(self._len)) % self.max_steps
        for i in idx.tolist():
            t = self._tiles[i]
            y = np.empty(n + 1)
            y[:n] = rest_rad
            y[n] = float(self._count - self._toggles[i] <= self.few_toggles)
            pred = self.w[t].sum(axis=0)
            self.w[t] += self.alpha * (y - pred)
            err2 = (rest_rad - pred[:n]) ** 2
            self.s[t] += self.sq_rate * (err2 - self.s[t])
            self.counts[t] += 1.0

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"w": self.w.copy(), "s": self.s.copy(), "tiles": self._tiles.copy(),
                "toggles": self._toggles.copy(),
                "dwells": self.dwells.copy(), "counts": self.counts.copy(),
                "counters": np.array([self._len, self._start, self._count, self._still], dtype=np.int64)}

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        w, s = np.asarray(state["w"], dtype=np.float64), np.asarray(state["s"], dtype=np.float64)
        tiles, tog = np.asarray(state["tiles"]), np.asarray(state["toggles"])
        c = np.asarray(state["counters"]).astype(np.int64)
        dw, cn = np.asarray(state["dwells"], dtype=np.float64), np.asarray(state["counts"], dtype=np.float64)
        if w.shape != self.w.shape or s.shape != self.s.shape or tiles.shape != self._tiles.shape \
                or tog.shape != self._toggles.shape or c.shape != (4,) or dw.shape != self.dwells.shape \
                or cn.shape != self.counts.shape:
            raise ValueError("rest predictor arrays do not fit")
        length, start = int(c[0]), int(c[1])
        if not (0 <= length <= self.max_steps and 0 <= start < self.max_steps) or int(c[2]) < 0 or int(c[3]) < 0:
            raise ValueError("rest predictor counters out of range")
        if tiles.size and (tiles.dtype.kind not in "iu" or int(tiles.min()) < 0 or int(tiles.max()) >= w.shape[0]):
            raise ValueError(f"rest predictor tile indices outside [0, {w.shape[0]})")
        self.w, self.s = w.copy(), s.copy()
        self.dwells, self.counts = dw.copy(), cn.copy()
        self._tiles, self._toggles = tiles.astype(np.int64), tog.astype(np.int64)
        self._len, self._start, self._count, self._still = length, start, int(c[2]), int(c[3])
