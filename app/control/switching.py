"""Which joint a toggle moves attention to: the switching strategies.

TPC's toggle moves the user's attention from one joint to another. With two joints
there is only one other joint; with ``n`` a fixed cyclic order costs up to ``n - 1``
toggles to reach the one wanted (Herlant et al. 2016: mode switching took 17.4% of
task time on an assistive arm). A switching strategy decides the order in which the
joints are offered, one toggle at a time; the user hears each joint's name (as in
the paper) and toggles again until it is the one they want.

* ``fixed``: today's cyclic order of the task's joints, ``(i + 1) mod n`` (the paper's).
* ``adaptive`` (Pilarski et al. 2012; Edwards et al. 2016): a GVF per joint predicts its
  upcoming use (:mod:`app.learning.usage`: cumulant 1 while that joint is driven, a
  horizon of a few seconds, on the session's features). On the first toggle of a
  *switch* the joints are ranked by that prediction, highest first, the one just left
  skipped (it comes last); further toggles of the same switch (no movement since the
  last toggle) go to the joint this switch has reached least often, ties in the order of
  that list (:func:`continue_switch`: with three joints ``o0, o1, o0, ...``, so a toggle
  registered twice costs one toggle more instead of a full cycle).

The strategies here are pure: :func:`adaptive_offer` ranks, :class:`SwitchState` is the
small memory of a switch in progress, :func:`next_joint` is the rule for one toggle.
What learns the predictions lives in :mod:`app.learning.usage`; the session wires the
two (:mod:`app.session.switch_hook`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.switching_names import SWITCHINGS, check_switching

__all__ = ["SWITCHINGS", "SwitchState", "adaptive_offer", "check_switching", "continue_switch", "continued_order",
           "fixed_offer", "next_joint"]

def fixed_offer(left: int, n: int) -> tuple[int, ...]:
    """The cyclic order after joint ``left``: ``left + 1, left + 2, ..., left`` (mod ``n``)."""
    return tuple((left + i) % n for i in range(1, n + 1))


def adaptive_offer(left: int, predictions: np.ndarray) -> tuple[int, ...]:
    """The joints other than ``left`` by predicted upcoming use (highest first), then ``left``.

    Ties (e.g. before anything is learned, all predictions equal) keep the cyclic order
    after ``left``, so an untrained adaptive switcher behaves like ``fixed``.
    """
    p = np.asarray(predictions, dtype=np.float64)
    n = p.shape[0]
    if not 0 <= left < n:
        raise ValueError(f"joint {left} outside 0..{n - 1}")
    cyclic = fixed_offer(left, n)[:-1]
    # Stable sort on -p over the cyclic order: equal predictions keep the cyclic order.
    p = np.where(np.isfinite(p), p, -np.inf)
    ranked = sorted(cyclic, key=lambda j: -p[j])
    return (*ranked, left)


@dataclass(frozen=True)
class SwitchState:
    """A switch in progress: the order offered at its first toggle and how far along it is."""

    offer: tuple[int, ...] = ()
    """The joints in the order this switch offers them (empty: no switch in progress)."""
    position: int = -1
    """Index into ``offer`` of the joint now attended."""
    visits: tuple[int, ...] = ()
    """How often this switch has reached each joint (the joint left counts as reached
    once); empty for the cyclic continuation of ``fixed``."""


def continue_switch(state: SwitchState, attended: int) -> tuple[int, SwitchState]:
    """The next toggle of an adaptive switch in progress: among the joints other than the
    one just reached (and not wanted), the one this switch has reached least often, ties
    in the order of its offer (the joint left last).

    With three joints, after the first offer ``o0`` comes ``o1`` and then ``o0`` again,
    not the joint left: a user who passes the joint they want (a toggle registered twice)
    gets it back at the next toggle, and the joint left, which the user just turned away
    from, comes only after every other joint was offered twice. Every joint is reached
    within ``2 n - 1`` toggles (the joint left at the last of them).
    """
    offer = state.offer
    visits = state.visits
    best = min((j for j in offer if j != attended), key=lambda j: (visits[j], offer.index(j)))
    v = list(visits)
    v[best] += 1
    return best, SwitchState(offer, offer.index(best), tuple(v))


def continued_order(state: SwitchState, attended: int) -> tuple[int, ...]:
    """The joints the next ``n`` toggles of a switch in progress reach, in order (for the
    dashboard's "next joints"; ``attended`` is the joint the switch reached last)."""
    n = len(state.offer)
    out = []
    for _ in range(n):
        if len(state.visits) == n and n > 1:
            attended, state = continue_switch(state, attended)
        else:
            pos = (state.position + 1) % n
            attended, state = state.offer[pos], SwitchState(state.offer, pos)
        out.append(attended)
    return tuple(out)


def next_joint(state: SwitchState, attended: int, moved_since_toggle: bool, name: str,
               predictions: np.ndarray | None, n: int) -> tuple[int, SwitchState]:
    """The joint a toggle moves attention to, and the switch's new state.

    A toggle after movement (or the first) starts a new switch: the offer is built
    from ``attended`` (the joint just left). A toggle with no movement since the last
    one continues the switch: for ``fixed`` the next joint of the same offer
    (cyclically), for ``adaptive`` :func:`continue_switch`.
    """
    if n < 1:
        raise ValueError("no joints to switch between")
    if state.offer and not moved_since_toggle and len(state.offer) == n:
        if len(state.visits) == n and n > 1:
            return continue_switch(state, attended)
        pos = (state.position + 1) % n
        return state.offer[pos], SwitchState(state.offer, pos)
    if name == "adaptive" and predictions is not None:
        offer = adaptive_offer(attended, predictions)
        visits = [0] * n
        visits[attended] += 1
        visits[offer[0]] += 1
        return offer[0], SwitchState(offer, 0, tuple(visits))
    offer = fixed_offer(attended, n)
    return offer[0], SwitchState(offer, 0)
