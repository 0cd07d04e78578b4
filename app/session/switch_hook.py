"""The session's switching hook: which joint a toggle reaches, and what that learns.

:class:`SwitchHook` is the small part of :class:`~app.session.session.Session` that
knows about switching strategies (:mod:`app.control.switching`). With ``fixed`` it
learns nothing and changes nothing (the controller's own cyclic toggle stands, so the
paper's runs stay bit for bit what they were). With ``adaptive`` it owns a
:class:`~app.learning.usage.UsagePredictor` advanced on the session's transitions and,
on a toggle, replaces the controller's cyclic choice with the next joint of the
adaptive offer.
"""

from __future__ import annotations

import numpy as np

from app.control.switching import SwitchState, adaptive_offer, check_switching, continued_order, fixed_offer, next_joint
from app.learning.usage import DEFAULT_USAGE, UsageConfig, UsagePredictor

__all__ = ["SwitchHook"]


class SwitchHook:
    """Switching strategy + usage predictions (see the module docstring)."""

    def __init__(self, name: str, lo_rad: np.ndarray, hi_rad: np.ndarray, *, alpha: float, lam: float,
                 rate_hz: float, usage: UsageConfig = DEFAULT_USAGE) -> None:
        """``lo_rad``/``hi_rad``: the controlled joints' effective ranges; ``alpha``: the
        learner's step size (before the division by the number of active features)."""
        self.name = check_switching(name)
        self.n_joints = int(np.asarray(lo_rad).shape[0])
        self.switch = SwitchState()
        self.reorders = self.name != "fixed"
        """False for ``fixed``: the controller's cyclic toggle is kept as it is (and nothing is
        learned), so the session's step skips the hook (a plain attribute: read every step)."""
        self._moved = True
        """Whether the user drove a joint since the last toggle (a new toggle starts a new switch)."""
        self._driven_prev = -1
        self.usage: UsagePredictor | None = None
        if self.name == "adaptive":
            self.usage = UsagePredictor(lo_rad, hi_rad, alpha=alpha, lam=lam, rate_hz=rate_hz, config=usage)

    @property
    def predictions(self) -> np.ndarray | None:
        return None if self.usage is None else self.usage.predictions

    def learn(self, angles_rad: np.ndarray, attended: int, learning: bool) -> None:
        """Advance the usage predictions from this step's angles and attended joint (the
        cumulant: the joint driven at the previous step)."""
        if self.usage is not None:
            self.usage.step(angles_rad, attended, self._driven_prev, learning)

    def after_step(self, attended: int, user_moving: bool, toggled: bool) -> None:
        """What the user did this step: which joint was driven (for the next cumulant)."""
        self._driven_prev = attended if user_moving and not toggled else -1
        if user_moving and not toggled:
            self._moved = True

    def on_toggle(self, left: int) -> int:
        """The joint a toggle away from ``left`` reaches (call once per toggle)."""
        joint, self.switch = next_joint(self.switch, left, self._moved, self.name, self.predictions, self.n_joints)
        self._moved = False
        return joint

    def offer(self, attended: int) -> tuple[int, ...]:
        """The order the next toggles would reach now, ``attended`` last (for the dashboard).

        In a switch in progress (a toggle, no movement since) the next toggle continues the
        offer made at the switch's first toggle (:func:`~app.control.switching.continued_order`),
        not a fresh ranking from the joint attended now (its last entry is then the joint
        the ``n``-th toggle reaches, not necessarily ``attended``)."""
        if self.usage is None:
            return fixed_offer(attended, self.n_joints)
        sw, n = self.switch, self.n_joints
        if sw.offer and not self._moved and len(sw.offer) == n and sw.offer[sw.position] == attended:
            return continued_order(sw, attended)
        return adaptive_offer(attended, self.usage.predictions)

    def set_learner(self, alpha: float, lam: float) -> None:
        if self.usage is not None:
            self.usage.set_learner(alpha, lam)

    def reset_traces(self) -> None:
        if self.usage is not None:
            self.usage.reset_traces()

    def break_stream(self) -> None:
        """No usage transition across a gap (a fault, a backend swap): see
        :meth:`UsagePredictor.break_stream`; the joint driven before the gap is forgotten."""
        self._driven_prev = -1
        if self.usage is not None:
            self.usage.break_stream()

    # -- checkpoints: keys prefixed "switch_" in the session's checkpoint ---------------
    def state_dict(self) -> dict[str, np.ndarray]:
        if self.usage is None:
            return {}
        out = {f"switch_{k}": v for k, v in self.usage.state_dict().items()}
        # The joint driven at the last step: the next transition's cumulant.
        out["switch_driven_prev"] = np.array([self._driven_prev], dtype=np.int64)
        return out

    def load_state_dict(self, data: dict[str, np.ndarray]) -> None:
        """Restore the ``switch_*`` arrays of a checkpoint (none: nothing changes);
        ValueError if they do not fit."""
        sub = {k[len("switch_"):]: v for k, v in data.items() if k.startswith("switch_")}
        if not sub or self.usage is None:
            return
        dp = np.asarray(sub.pop("driven_prev", [-1]))
        if dp.shape != (1,) or dp.dtype.kind not in "iu" or not -1 <= int(dp[0]) < self.n_joints:
            raise ValueError(f"driven_prev must be one joint index in [-1, {self.n_joints})")
        try:
            self.usage.load_state_dict(sub)
        except KeyError as e:
            raise ValueError(f"missing {e.args[0]!r}") from None
        self._driven_prev = int(dp[0])
