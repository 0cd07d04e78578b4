"""``paper``: Direct Predictive Collaborative Control as published (Eq. 1), unchanged.

``V_j = (P_j - theta_j) r k`` toward the session's own GVF prediction (one horizon,
the paper's 20 steps), full strength whenever the gate is open. The same numbers as
:func:`app.control.controller.control_step`, bit for bit (tested): the reproduction
default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, AssistParams, Strategy
from app.control.controller import dpcc_velocity

__all__ = ["PaperParams", "PAPER"]


@dataclass(frozen=True)
class PaperParams(AssistParams):
    """No parameters of its own: k and the horizon (gamma) are the session's settings."""


def paper_step(inp: AssistInputs, params: PaperParams) -> AssistOutput:
    s = inp.settings
    v = dpcc_velocity(inp.prediction_rad, inp.angles_rad, s.rate_hz, s.k)
    n = v.shape[0]
    ones = np.ones(n)
    return AssistOutput(v, ones, ones, np.asarray(inp.paper_horizon_steps, dtype=np.float64), inp.prediction_rad)


PAPER = Strategy("paper", "the paper's DPCC (Eq. 1): move toward the 20-step prediction at gain k "
                 "(reproduction default)", PaperParams, paper_step, needs_signals=False)
