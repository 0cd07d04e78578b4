"""``confidence``: the paper's Eq. 1, engaged only as far as the prediction is trusted.

Sherstan et al. 2015, sec. V-B: "if the system gave a high enough confidence value
then it could gradually engage in DPCC; if confidence drops the system could return to
TPC". Per unattended joint ``j``

    c_j = T(c_sd(sd_j) * c_n(nbar) * c_e(err_j))           (terms: confidence_terms)
    V_j = c_j * gain * (P_j - theta_j) r k                  (Eq. 1 scaled by c_j)

with ``sd_j`` the return spread of the bank GVF at ``sd_horizon_steps`` (0: the
paper's horizon; a longer one sees a corner or a waypoint coming sooner), ``err_j`` the
recent error at the paper's horizon (the nearest bank horizon each), ``P_j`` the
session's own prediction and ``T`` the threshold. At full confidence with ``gain = 1``
this is the paper's command; at zero confidence nothing moves (plain TPC). Without learned signals the confidence is 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, AssistParams, Strategy, param
from app.control.assist.confidence_terms import error_term, familiarity_term, spread_term, with_threshold
from app.control.controller import dpcc_velocity

__all__ = ["ConfidenceParams", "CONFIDENCE", "confidence_at", "paper_horizon_confidence"]


@dataclass(frozen=True)
class ConfidenceParams(AssistParams):
    sd_scale_rad: float = param(0.03, 0.0, 1.0, "return spread at which the spread term is 1/2 (0: off)")
    visit_scale: float = param(30.0, 0.0, 1e6, "visits n0 of the familiarity term 1-exp(-n/n0) (0: off)")
    error_scale_rad: float = param(0.0, 0.0, 1.0, "recent prediction error at which the error term is 1/2 (0: off)")
    threshold: float = param(0.0, 0.0, 0.95, "confidence below this: no assistance; above: rescaled to [0, 1]")
    gain: float = param(1.0, 0.0, 4.0, "gain at full confidence, times the session's k (1: the paper's)")
    sd_horizon_steps: float = param(0.0, 0.0, 1000.0,
                                    "bank horizon whose return spread gates (0: the paper's horizon)")


def confidence_at(inp: AssistInputs, p: ConfidenceParams, h_index: np.ndarray | int) -> np.ndarray:
    """Per-joint confidence (threshold applied) from the bank GVFs at ``h_index``
    (one horizon index per joint, or one for all; shape ``(n_joints,)``)."""
    sig = inp.signals
    n = inp.angles_rad.shape[0]
    if sig is None:
        return np.zeros(n)
    rows = np.arange(n)
    sd_ix = (h_index if p.sd_horizon_steps <= 0.0
             else nearest_horizon(sig.horizons_steps, np.full(n, p.sd_horizon_steps)))
    c = (spread_term(sig.return_sd_rad[rows, sd_ix], p.sd_scale_rad)
         * error_term(sig.recent_error_rad[rows, h_index], p.error_scale_rad)
         * familiarity_term(sig.visit_count, p.visit_scale))
    return with_threshold(c, p.threshold)


def nearest_horizon(horizons: tuple[int, ...], steps: np.ndarray) -> np.ndarray:
    h = np.asarray(horizons, dtype=np.float64)
    return np.abs(h[None, :] - np.asarray(steps, dtype=np.float64)[:, None]).argmin(axis=1)


def paper_horizon_confidence(inp: AssistInputs, p: ConfidenceParams) -> np.ndarray:
    """:func:`confidence_at` at the bank horizon nearest the paper's prediction (Eq. 1's
    horizon): the gate of ``confidence`` and ``follow``."""
    n = inp.angles_rad.shape[0]
    h_ix = (np.zeros(n, dtype=np.int64) if inp.signals is None
            else nearest_horizon(inp.signals.horizons_steps, inp.paper_horizon_steps))
    return confidence_at(inp, p, h_ix)


def confidence_step(inp: AssistInputs, p: ConfidenceParams) -> AssistOutput:
    s = inp.settings
    c = paper_horizon_confidence(inp, p)
    v = c * (p.gain * dpcc_velocity(inp.prediction_rad, inp.angles_rad, s.rate_hz, s.k))
    strength = np.minimum(c * p.gain, 1.0)
    return AssistOutput(v, strength, c, np.asarray(inp.paper_horizon_steps, dtype=np.float64), inp.prediction_rad)


CONFIDENCE = Strategy(
    "confidence", "the paper's Eq. 1 scaled by learned confidence (return spread x visits x recent error): "
    "TPC where predictions are not trusted", ConfidenceParams, confidence_step, needs_signals=True)
