"""What the dashboard shows as the next joints: the order the next toggles really reach."""

from __future__ import annotations

import numpy as np

from app.session.switch_hook import SwitchHook


class _Usage:
    def __init__(self, p: list[float]) -> None:
        self.predictions = np.array(p)


def _hook(p: list[float]) -> SwitchHook:
    h = SwitchHook("adaptive", np.zeros(len(p)), np.ones(len(p)), alpha=0.1, lam=0.9, rate_hz=30.0)
    h.usage = _Usage(p)  # type: ignore[assignment]
    return h


def test_in_a_switch_in_progress_the_offer_continues_the_first_toggles_order() -> None:
    h = _hook([0.5, 0.1, 0.3])
    assert h.offer(2)[:-1] == (0, 1)  # before the switch: ranked from the joint left
    reached = h.on_toggle(2)  # the switch's first toggle: offer (0, 1, 2)
    assert reached == 0
    shown = h.offer(reached)[:-1]
    # the next toggle goes to 1, then back to 0 (offered again before the joint left, 2),
    # not a fresh ranking from 0
    assert shown == (1, 0)
    assert h.on_toggle(reached) == shown[0]
    assert h.on_toggle(shown[0]) == shown[1]


def test_after_movement_a_new_switch_is_ranked_afresh() -> None:
    h = _hook([0.5, 0.1, 0.3])
    h.on_toggle(2)
    h.after_step(0, user_moving=True, toggled=False)
    assert h.offer(0)[:-1] == (2, 1)
    assert h.on_toggle(0) == 2
