"""``settle``: follow's command, but an unattended joint moves only toward where it will next rest.

Why (issue 10, ``pick_and_place``): on a task whose legs each move one joint, every
prediction-driven motion of an unattended joint moves a joint that should stay. Traced
(seed 0, adaptive switching, 30 + 10 circuits, ``recommended``): 241 switches in 10
circuits where a circuit needs 11, and in 152 of them the joint the user toggled to had
been moved by the assistance since the user last drove it, and the user drove it back.
The mean future that Eq. 1 heads for leans toward the next leg (the hand starts to close
while the wrist is still on its way down), and the 4-D waypoint tolerance then has the
user toggle to it to put it back.

The rest predictor (:mod:`app.learning.rest`) already says where each joint will be at
the arm's next dwell (in TPC every switch is one: the arm rests while the user toggles).
On a one-joint leg that is where the unattended joints are now; on a diagonal of a maze
it is the next corner of the staircase. So each unattended joint ``j`` keeps follow's
command ``V_j`` only where it leads toward that rest point ``R_j`` and the prediction is
trusted, and never past it:

    V'_j = V_j * 1[ V_j (R_j - theta_j) > 0 ] * 1[ |R_j - theta_j| > deadzone ] * 1[ sd_R < max_sd ],
    |V'_j| <= |R_j - theta_j| * rate_hz     (one step never overshoots R_j)

Without a rest prediction (not learned yet) nothing moves. The deadzone is wide (80 mrad)
because the rest prediction is blurred where the user drives another joint: traced on
``pick_and_place``, it put the carried hand's next rest 50 to 120 mrad below the grip and
the open hand's 40 to 60 mrad below open, so a narrow deadzone let the assistance open a
carried hand. The two-joint legs' other joint (100 to 550 mrad to go) still moves.

Chosen on ``pick_and_place`` (seed 0, adaptive switching, 30 + 10 circuits; toggles /
time per assisted circuit; ``recommended`` 39.1 / 81.0 s, the TPC phase 13.4 / 62.3 s):
deadzone 10 mrad and spread 0.05 rad 34.8 / 77.7 s; 40 mrad 27.7 / 77.1 s; 40 mrad and
0.02 rad 25.7 / 78.6 s; **80 mrad and 0.02 rad 14.8 / 62.3 s** (the defaults); 150 mrad
14.9 / 70.7 s. Seed 1 with the defaults: 15.1 / 58.9 s against ``--assist none``'s
12.6 / 61.6 s. The 5-seed results and the held-out task are in ``docs/tasks.md``.

The paper's rules (move only
while the user moves, hold after a toggle) are applied around it by
:func:`app.control.assist.step.assist_step`, as for every strategy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, Strategy, idle_output, param
from app.control.assist.follow import FollowParams, follow_step

__all__ = ["SettleParams", "SETTLE", "settle_step"]


@dataclass(frozen=True)
class SettleParams(FollowParams):
    settle_deadzone_rad: float = param(0.08, 0.0, 0.5,
                                       "an unattended joint this close to its predicted next rest is held")
    settle_max_sd_rad: float = param(0.02, 0.0, 10.0,
                                     "an unattended joint moves only where the rest prediction's spread is below this")


def settle_step(inp: AssistInputs, p: SettleParams) -> AssistOutput:
    sig = inp.signals
    if sig is None or sig.rest_rad is None or sig.rest_sd_rad is None:
        return idle_output(inp.angles_rad)
    out = follow_step(inp, p)
    d = sig.rest_rad - inp.angles_rad
    v = out.velocity_rad_s
    ok = (v * d > 0.0) & (np.abs(d) > p.settle_deadzone_rad) & (np.asarray(sig.rest_sd_rad) < p.settle_max_sd_rad)
    cap = np.abs(d) * inp.settings.rate_hz
    v = np.where(ok, np.clip(v, -cap, cap), 0.0)
    strength = np.where(ok, out.strength, 0.0)
    return AssistOutput(v, strength, out.confidence, out.horizon_steps, np.where(ok, sig.rest_rad, inp.angles_rad))


SETTLE = Strategy(
    "settle", "follow's command where it leads an unattended joint toward its predicted next rest, never past "
    "it; a joint already at its next rest (a one-joint leg's other joints) is held", SettleParams,
    settle_step, needs_signals=True)
