"""The session's assistance hook: the chosen strategy and what it learns.

:class:`AssistHook` is the small part of :class:`~app.session.session.Session` that
knows about assistance strategies: it owns the :class:`AssistSelection` in force and,
when a strategy needs them (or ``learn`` forces it), an
:class:`~app.learning.assist_learner.AssistLearner` advanced on the session's own
transitions. :meth:`control` is the session's control step
(:func:`app.control.assist.assist_step`). Swapping the selection is atomic between two
steps; a strategy that needs signals, chosen when none were learned, starts a fresh
learner and so starts with zero confidence (it watches before it helps).
"""

from __future__ import annotations

import numpy as np

from app.control.assist import AssistOutput, AssistSelection, assist_step, select_assist
from app.control.controller import ControllerState, StepInfo, UserInput, control_step
from app.control.settings import ControlSettings
from app.learning.arbiter import ArbiterPolicy
from app.learning.assist_learner import AssistLearner, AssistLearnerConfig, AssistSignals
from app.learning.features import FeatureVector

__all__ = ["AssistHook"]


class AssistHook:
    """Strategy + learner of the confidence terms (see module docstring)."""

    def __init__(self, features: FeatureVector, lo_rad: np.ndarray, *, alpha: float, lam: float,
                 selection: AssistSelection | None = None, learn: bool | None = None,
                 config: AssistLearnerConfig | None = None, used: np.ndarray | None = None) -> None:
        self.features = features
        self.lo_rad = np.asarray(lo_rad, dtype=np.float64).copy()
        self.alpha, self.lam = alpha, lam
        self.config = config if config is not None else AssistLearnerConfig()
        self.force_learn = bool(learn)
        self.used = None if used is None else np.asarray(used, dtype=np.int64).copy()
        """Where the controlled joints are in the whole arm's command that :meth:`sent` gets
        (None: that command is the controlled joints' own)."""
        self.selection = selection if selection is not None else select_assist("paper")
        self.learner: AssistLearner | None = None
        self.signals: AssistSignals | None = None
        self.output: AssistOutput | None = None
        """The strategy's output of the last step (strength, confidence, horizon, target)."""
        self._moved = False
        self._toggled = False
        """Whether the last command *sent* (after safety) moved a joint / was a toggle (the rest
        predictor's input; set by :meth:`control` and corrected by :meth:`sent`)."""
        self._attended = 0
        self._signal = 0.0
        self._sent: np.ndarray | None = None
        self._policy: ArbiterPolicy | None = None
        """The arbiter's inputs: the last step's attended joint, the user's signal, the command
        sent, and the arbitrating strategy's policy (None unless it drove the last step in dpcc)."""
        self._policy_key: tuple[AssistSelection, float] | None = None
        self._policy_cache: ArbiterPolicy | None = None
        if learn is not False:
            self._ensure_learner()

    def _ensure_learner(self) -> None:
        if self.learner is None and (self.force_learn or self.selection.strategy.needs_signals):
            f = self.features
            self.learner = AssistLearner(f.n_features, self.lo_rad, alpha=self.alpha, lam=self.lam,
                                         n_active=f.n_active_nominal, config=self.config)

    def set(self, selection: AssistSelection) -> None:
        """Swap the strategy (between steps)."""
        self.selection = selection
        self._ensure_learner()

    def set_learner(self, alpha: float, lam: float) -> None:
        """Follow the session's learner settings (step size already per active feature)."""
        self.alpha, self.lam = alpha, lam
        if self.learner is not None:
            self.learner.bank.td.set_params(alpha=alpha, lam=lam)
            self.learner.variance.td.set_params(alpha=alpha)

    def reset_traces(self) -> None:
        """Start a new stream (learning resumed): the bank's and the variance's traces too."""
        if self.learner is not None:
            self.learner.bank.td.reset_traces()
            self.learner.variance.td.reset_traces()

    def reset(self) -> None:
        """Forget everything learned (a fresh learner if one is needed)."""
        self.learner = None
        self.signals = None
        self._ensure_learner()

    # -- checkpoints: keys prefixed "assist_" in the session's checkpoint --------------------
    def state_dict(self) -> dict[str, np.ndarray]:
        if self.learner is None:
            return {}
        return {f"assist_{k}": v for k, v in self.learner.state_dict().items()}

    def prepare_load(self, data: dict[str, np.ndarray]) -> AssistLearner | None:
        """A learner loaded from a checkpoint's ``assist_*`` arrays (None if it has none);
        ValueError if they do not fit. Nothing in the session changes yet."""
        sub = {k[len("assist_"):]: v for k, v in data.items() if k.startswith("assist_")}
        if not sub:
            return None
        f = self.features
        learner = AssistLearner(f.n_features, self.lo_rad, alpha=self.alpha, lam=self.lam,
                                n_active=f.n_active_nominal, config=self.config)
        # An all-NaN ``*v_old`` is the "never stepped" mark of a TD learner (gvf.py), not damage.
        bad = sorted(k for k, v in sub.items() if np.asarray(v).dtype.kind == "f" and not np.isfinite(v).all()
                     and not (k.endswith("v_old") and np.isnan(v).all()))
        if bad:
            raise ValueError(f"non-finite values in {bad}")
        try:
            learner.load_state_dict(sub)
        except KeyError as e:
            raise ValueError(f"missing {e.args[0]!r}") from None
        return learner

    def finish_load(self, learner: AssistLearner | None) -> None:
        """Install what :meth:`prepare_load` built (a checkpoint without one keeps the current).
        It is installed even under a strategy that needs no signals (e.g. ``paper``): what was
        learned keeps learning and goes into the next checkpoint, instead of being dropped by
        a resume under another strategy and overwritten by the next save."""
        if learner is not None:
            self.learner = learner
            self.signals = None

    def learn(self, prev_active: np.ndarray | None, active: np.ndarray, angles_rad: np.ndarray,
              learning: bool) -> None:
        """Advance the learner on the session's transition ``prev_active -> active``."""
        if self.learner is None:
            return
        f = self.features
        tr = f.traces
        x = np.concatenate([f.normalise(angles_rad), f.normalise(angles_rad) if tr is None else tr])
        self.signals = self.learner.step(prev_active, active, angles_rad, x, learning=learning,
                                         moved=self._moved, toggled=self._toggled, attended=self._attended,
                                         signal=self._signal, sent_rad_s=self._sent, policy=self._policy)

    def control(self, angles_rad: np.ndarray, prediction_rad: np.ndarray, one_minus_gamma: np.ndarray,
                user: UserInput, state: ControllerState, settings: ControlSettings,
                t_s: float) -> tuple[np.ndarray, ControllerState, StepInfo]:
        if self.selection.strategy_name == "paper":
            # The reproduction default: the paper's step on plain floats, the same numbers
            # as assist_step's "paper" bit for bit (tests/control/test_assist.py) at less
            # than half the cost. Full strength whenever engaged: no output to report.
            self.output = None
            v, state, info = control_step(angles_rad, prediction_rad, user, state, settings, t_s)
        else:
            v, state, info, self.output = assist_step(
                angles_rad, prediction_rad, 1.0 / one_minus_gamma, self.signals, user, state, settings, t_s,
                self.selection)
        if self.learner is not None:
            self._moved = bool(np.any(v != 0.0))
            self._toggled = info.toggled
            self._attended, self._signal, self._sent = state.attended, info.signal, v
            self._policy = self._arbiter_policy(settings) if settings.mode == "dpcc" else None
        return v, state, info

    def _arbiter_policy(self, settings: ControlSettings) -> ArbiterPolicy | None:
        """The arbitrating strategy's policy for the learner (None for any other strategy)."""
        make = self.selection.strategy.arbiter_policy
        if make is None:
            return None
        key = self._policy_key
        if key is None or key[0] is not self.selection or key[1] != settings.rate_hz:
            fields = dict(make(self.selection.params, settings.rate_hz))
            arms = {k: int(fields.pop(k)) for k in ("n_arms", "direct_arm", "staircase_arm")}
            self._policy_key = (self.selection, settings.rate_hz)
            self._policy_cache = ArbiterPolicy(**arms, **fields)  # type: ignore[arg-type]
        return self._policy_cache

    def sent(self, velocity_rad_s: np.ndarray) -> None:
        """The command the backend actually got this step (after the safety filter).

        Whether the arm was moved is what was sent, not what was asked: a request the
        safety filter clamped to zero (a joint at its limit) or a hold on a non-finite
        command leaves the arm at rest, and the rest predictor must count it as at rest.
        """
        if self.learner is not None:
            sent = np.asarray(velocity_rad_s, dtype=np.float64)
            self._moved = bool(np.any(sent != 0.0))
            self._sent = sent if self.used is None else sent[self.used]
