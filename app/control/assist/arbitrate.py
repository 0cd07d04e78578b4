"""``arbitrate``: ``follow``'s two ingredients, chosen per stretch by a learned arbiter.

Measured (docs/assistance.md): the confidence gate alone (Eq. 1 gated by the spread of
the 120-step return) has few wall contacts on the mazes; the rest term (``follow``) saves
toggles and time on waypoint circuits but cuts the mazes' corners. The paper's sec. V
suggests learning the choice "with the toggles as the reward signal": the learner's
:class:`~app.learning.arbiter.IngredientArbiter` picks, at every dwell, the ingredient
for the next stretch of motion:

* from a place whose stretches took at most ``arb_direct_toggles`` toggles on average (what
  the user did from there, the training phase included: a waypoint leg, not a maze's
  staircase), the rest term, without a contest (what it was built for);
* elsewhere (``arb_contest`` 1) the ingredient whose stretches from similar places have
  cost less: their toggles, plus ``arb_undo_weight`` per undo (the user driving a joint
  back against the machine's last motion of it), plus ``arb_time_weight`` per second,
  with a confidence bound (``arb_explore``) so that each is tried; ``arb_contest`` 0: the
  gate alone there.

    arm 0:  V = c gain (P - theta) r k                   (the gate: ``confidence``)
    arm 1:  ``follow`` (the gate plus the rest term and its hold)

Before the arbiter has chosen (no signals, or the first stretch) it uses ``follow``. The
choice is the learner's; this step is still a pure function of its inputs: at zero
confidence nothing moves, at full confidence with the gate chosen (or the rest term
untrusted) and ``gain = 1`` it is the paper's command, and :func:`assist_step` applies
the paper's rules around it.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.control.assist.base import AssistInputs, AssistOutput, Strategy, param
from app.control.assist.follow import FollowParams, gated_step

__all__ = ["ArbitrateParams", "ARBITRATE", "GATE_ARM", "FOLLOW_ARM"]

GATE_ARM, FOLLOW_ARM = 0, 1
"""The arbiter's arms: the gated Eq. 1 alone; ``follow`` (with the rest term)."""


@dataclass(frozen=True)
class ArbitrateParams(FollowParams):
    arb_undo_weight: float = param(1.0, 0.0, 20.0,
                                   "cost of one undo (the user driving a joint back against the machine), in toggles")
    arb_time_weight: float = param(0.0, 0.0, 10.0, "cost of one second of a stretch, in toggles")
    arb_explore: float = param(1.0, 0.0, 20.0, "width of the arbiter's confidence bound, in toggles (0: greedy)")
    arb_prior_stretches: float = param(2.0, 0.0, 100.0,
                                       "pseudo-count of the shrinkage toward an ingredient's mean anywhere")
    arb_direct_toggles: float = param(4.0, 0.0, 100.0,
                                      "stretches from a place that took at most this many toggles on average "
                                      "(training included) get the rest term without a contest (0: always contest)")
    arb_contest: float = param(1.0, 0.0, 1.0, "1: the other stretches go to the ingredient with the lower learned "
                                              "cost; 0: to the gate alone")


def arbitrate_step(inp: AssistInputs, p: ArbitrateParams) -> AssistOutput:
    arm = FOLLOW_ARM if inp.signals is None or inp.signals.arm < 0 else inp.signals.arm
    return gated_step(inp, p, with_rest=arm == FOLLOW_ARM and p.rest > 0.0)


def arbiter_policy(p: ArbitrateParams, rate_hz: float) -> dict[str, float]:
    """The learner's :class:`~app.learning.arbiter.ArbiterPolicy` fields for these parameters."""
    return {"n_arms": 2, "undo_weight": p.arb_undo_weight, "step_cost": p.arb_time_weight / rate_hz,
            "explore": p.arb_explore, "prior_stretches": p.arb_prior_stretches,
            "direct_toggles": p.arb_direct_toggles, "direct_arm": FOLLOW_ARM,
            "staircase_arm": -1 if p.arb_contest >= 0.5 else GATE_ARM}


ARBITRATE = Strategy(
    "arbitrate", "follow's ingredients chosen per stretch between two dwells by a learned arbiter: the gate alone "
    "or the gate plus the rest term, whichever has been followed by fewer toggles and undos from similar places",
    ArbitrateParams, arbitrate_step, needs_signals=True, arbiter_policy=arbiter_policy)
