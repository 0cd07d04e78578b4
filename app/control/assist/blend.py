"""``blend``: the multi-timescale blend, engaged as far as it is trusted.

:mod:`multiscale` says where to go and how fast; :mod:`confidence` says how much of it
to do. The confidence of joint ``j`` uses the terms of the horizons in the blend,
weighted like the blend itself:

    c_j = T( c_n(nbar) * sum_h w_{j,h} c_sd(sd_{j,h}) c_e(err_{j,h}) ),
    V_j = c_j * gain * V_j^multiscale.

(``recommended`` is another combination: :data:`app.control.assist.registry.ALIASES`.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, Strategy, idle_output
from app.control.assist.confidence import ConfidenceParams
from app.control.assist.confidence_terms import error_term, familiarity_term, spread_term, with_threshold
from app.control.assist.multiscale import MultiscaleParams, blend_horizons

__all__ = ["BlendParams", "BLEND"]


@dataclass(frozen=True)
class BlendParams(MultiscaleParams, ConfidenceParams):
    """The parameters of ``confidence`` and of ``multiscale``."""


def blend_step(inp: AssistInputs, p: BlendParams) -> AssistOutput:
    sig = inp.signals
    if sig is None:
        return idle_output(inp.angles_rad)
    v, w, h_used, target = blend_horizons(inp, p)
    per_h = spread_term(sig.return_sd_rad, p.sd_scale_rad) * error_term(sig.recent_error_rad, p.error_scale_rad)
    c = with_threshold(familiarity_term(sig.visit_count, p.visit_scale) * (w * per_h).sum(axis=1), p.threshold)
    return AssistOutput(c * p.gain * v, np.minimum(c * p.gain, 1.0), c, h_used, target)


BLEND = Strategy(
    "blend", "multiscale's blend of horizons scaled by learned confidence (confidence x multiscale)",
    BlendParams, blend_step, needs_signals=True)
