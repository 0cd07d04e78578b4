"""``follow`` (the ``recommended`` alias): confidence-gated Eq. 1 plus a learned rest term.

Two additions to :mod:`confidence` (Eq. 1 scaled by the learned confidence ``c_j``; here
gated by the spread of the 120-step return by default):

**The rest term** (``rest`` > 0, on by default; :func:`rest_velocity`). The learner
(:mod:`app.learning.rest`) predicts ``R``, where the arm will next come to rest, and
``D``, the chance that the user gets there with few toggles. Where that is trusted
(confidence ``c_R``) and the user drives the attended joint toward its own ``R_a``, each
unattended joint heads for ``R_j`` at the user's pace, arriving while the attended joint
still has ``rest_lead`` of its way left, so the user need not toggle to it:

    V_j = c_R V_j^rest + (1 - c_R) V_j^conf     (V^rest never slower than a same-signed V^conf)

A joint the followed rest term (``c_R >= 0.1``) finds already at its rest point (within
``rest_deadzone_rad``) keeps only ``1 - rest_hold`` of that (on by default): the mean future the gated
Eq. 1 heads for leans toward the next leg and would pull it off its place.

**The pace term** (``pace`` > 0, off by default: it did not help on the maze). With
``d = P_h - theta`` the bank's predicted displacement over ``pace_horizon_steps`` and
``a`` the attended joint moving at ``v_a = u * user_speed``,

    rho_j  = clip(d_j / d_a, -max_ratio, max_ratio)     (0 unless d_a agrees with u in sign
                                                          and |d_a| >= min_lead_rad)
    V_j^conf = c_j gain * pick(V_j^eq1, pace * rho_j v_a)   (pick: the larger in magnitude
                                                             when they agree in sign, else Eq. 1)

At ``rest = pace = 0`` this is exactly :mod:`confidence`; at zero confidence (and no
trusted rest prediction) nothing moves; at full confidence, ``gain = 1`` and both terms off
it is the paper's command. The paper's rules (move only while the user moves, hold after
a toggle) are applied around it by :func:`app.control.assist.step.assist_step`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, Strategy, param
from app.control.assist.confidence import ConfidenceParams, nearest_horizon, paper_horizon_confidence
from app.control.assist.confidence_terms import familiarity_term, spread_term
from app.control.controller import dpcc_velocity

__all__ = ["FollowParams", "FOLLOW", "HOLD_MIN_CONFIDENCE", "gated_step", "pace_velocity"]


@dataclass(frozen=True)
class FollowParams(ConfidenceParams):
    sd_horizon_steps: float = param(120.0, 0.0, 1000.0,
                                    "bank horizon whose return spread gates (0: the paper's horizon)")
    pace: float = param(0.0, 0.0, 4.0, "weight of the pace term (0: confidence's Eq. 1 alone)")
    pace_horizon_steps: float = param(40.0, 1.0, 1000.0, "bank horizon whose displacement sets the direction")
    max_ratio: float = param(1.5, 0.0, 10.0, "largest |unattended / attended| speed ratio of the pace term")
    min_lead_rad: float = param(0.005, 0.0, 0.5,
                                "smallest predicted displacement of the attended joint that sets a pace")
    rest: float = param(1.0, 0.0, 4.0, "weight of the rest term: head for where the arm will next rest (0: off)")
    rest_sd_scale_rad: float = param(0.05, 0.0, 1.0, "spread of the rest prediction at which its confidence is 1/2")
    rest_direct: float = param(0.5, 0.0, 0.99,
                               "the rest term acts where the chance of a direct stretch (few toggles) exceeds this")
    rest_visit_scale: float = param(30.0, 0.0, 1e6, "visits n0 of the rest term's familiarity 1-exp(-n/n0) (0: off)")
    rest_k: float = param(0.025, 0.0, 1.0, "Eq. 1 gain toward the rest point (fraction of the way per step)")
    rest_lead: float = param(0.25, 0.0, 0.9,
                             "the unattended joint arrives when the attended one has this share of its way left")
    rest_gated: float = param(0.0, 0.0, 1.0,
                              "1: the rest term is scaled by the confidence gate too (0: by its own confidence only)")
    rest_max_ratio: float = param(3.0, 0.0, 10.0, "largest |unattended / attended| speed ratio toward the rest point")
    rest_deadzone_rad: float = param(0.005, 0.0, 0.5,
                                     "a joint this close to its predicted rest is left where the user put it")
    rest_hold: float = param(1.0, 0.0, 1.0,
                             "a joint the followed rest term finds at its rest point: the gated Eq. 1 that "
                             "would move it is scaled by 1 - this (0: blended like any other joint)")


HOLD_MIN_CONFIDENCE = 0.1
"""``rest_hold`` acts where the followed rest term's confidence ``c_R`` is at least this
(an untrusted rest prediction changes nothing)."""


def pace_velocity(inp: AssistInputs, p: FollowParams) -> tuple[np.ndarray, np.ndarray]:
    """(pace velocity of every joint, the displacement target ``P_h``) (module docstring)."""
    sig = inp.signals
    n = inp.angles_rad.shape[0]
    if sig is None:
        return np.zeros(n), inp.angles_rad.copy()
    ix = nearest_horizon(sig.horizons_steps, np.full(n, p.pace_horizon_steps))
    target = sig.prediction_rad[np.arange(n), ix]
    d = target - inp.angles_rad
    a = inp.attended
    v_a = inp.signal * inp.settings.user_speed_rad_s
    d_a = float(d[a])
    if abs(d_a) < max(p.min_lead_rad, 1e-12) or d_a * v_a <= 0.0:
        return np.zeros(n), target
    rho = np.clip(d / d_a, -p.max_ratio, p.max_ratio)
    v = rho * v_a
    v[a] = 0.0
    return v, target


def rest_velocity(inp: AssistInputs, p: FollowParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(velocity toward the predicted rest point, its confidence, the rest point) per joint.

    Confidence ``c_R = spread_term(sd_R) * clip((D - d0) / (1 - d0), 0, 1) * c_n(visits)``:
    a straight line to the next rest is only taken where the user is likely to get there
    with few switches (``D``: a waypoint leg, not a maze's staircase; ``d0`` = ``rest_direct``). The velocity is
    the larger of Eq. 1 toward ``R`` (gain ``rest_k``) and a pace that brings the joint
    to ``R`` when the attended joint has ``rest_lead`` of its way to ``R`` left. Only while
    the user drives the attended joint toward its own ``R`` (else confidence 0: a wrong
    prediction is never fought over), and a joint within ``rest_deadzone_rad`` of its
    ``R`` is left alone.
    """
    sig = inp.signals
    n = inp.angles_rad.shape[0]
    if sig is None or sig.rest_rad is None or sig.rest_sd_rad is None:
        return np.zeros(n), np.zeros(n), inp.angles_rad.copy()
    s = inp.settings
    target = sig.rest_rad
    c = spread_term(sig.rest_sd_rad, p.rest_sd_scale_rad) * float(
        np.clip((sig.rest_direct - p.rest_direct) / (1.0 - p.rest_direct), 0.0, 1.0)) * familiarity_term(
        sig.rest_count, p.rest_visit_scale)
    d = target - inp.angles_rad
    a = inp.attended
    v_a = inp.signal * s.user_speed_rad_s
    d_a = float(d[a])
    if d_a * v_a <= 0.0 or abs(d_a) < max(p.min_lead_rad, 1e-12):
        # The user is not heading where the prediction says: it is not followed.
        return np.zeros(n), np.zeros(n), target
    eq1 = dpcc_velocity(target, inp.angles_rad, s.rate_hz, p.rest_k)
    pace = np.clip(d / (d_a * (1.0 - p.rest_lead)), -p.rest_max_ratio, p.rest_max_ratio) * v_a
    v = pick(eq1, pace)
    v = np.where(np.abs(d) < p.rest_deadzone_rad, 0.0, v)
    v[a] = 0.0
    return v, c, target


def pick(eq1: np.ndarray, pace: np.ndarray) -> np.ndarray:
    """Per joint the larger-magnitude of two same-signed commands; Eq. 1 where they disagree."""
    agree = eq1 * pace > 0.0
    bigger = np.where(np.abs(pace) > np.abs(eq1), pace, eq1)
    return np.where(agree, bigger, np.where(eq1 == 0.0, pace, eq1))


def follow_step(inp: AssistInputs, p: FollowParams) -> AssistOutput:
    return gated_step(inp, p, with_rest=p.rest > 0.0)


def gated_step(inp: AssistInputs, p: FollowParams, *, with_rest: bool) -> AssistOutput:
    """``follow``'s command; ``with_rest`` False: the gated Eq. 1 (and pace term) alone."""
    s = inp.settings
    c = paper_horizon_confidence(inp, p)
    eq1 = dpcc_velocity(inp.prediction_rad, inp.angles_rad, s.rate_hz, s.k)
    if p.pace > 0.0:
        pv, _ = pace_velocity(inp, p)
        cmd = pick(eq1, p.pace * pv)
    else:
        cmd = eq1
    v = c * (p.gain * cmd)
    strength = np.minimum(c * p.gain, 1.0)
    target = inp.prediction_rad
    if with_rest:
        vr, cr, rest_target = rest_velocity(inp, p)
        share = np.minimum(p.rest * cr, 1.0) * (1.0 - p.rest_gated + p.rest_gated * c)
        # Where the rest term is trusted it decides, but never slows a joint the gated
        # Eq. 1 already moves its way (a maze's corner: the short prediction turns first).
        faster = (vr * v > 0.0) & (np.abs(v) > np.abs(vr))
        v = share * np.where(faster, v, vr) + (1.0 - share) * v
        if p.rest_hold > 0.0:
            # Where the followed rest term says a joint is already where the arm will rest
            # (the user put it there), the mean-future Eq. 1 must not pull it off again: on
            # a circuit that turns, the 20-step mean already leans toward the next leg.
            placed = (cr >= HOLD_MIN_CONFIDENCE) & (np.abs(rest_target - inp.angles_rad) < p.rest_deadzone_rad)
            v = np.where(placed, (1.0 - p.rest_hold) * v, v)
        c = np.maximum(c, cr)
        strength = share + (1.0 - share) * strength
        target = np.where(share > 0.5, rest_target, target)
    return AssistOutput(v, strength, c, np.asarray(inp.paper_horizon_steps, dtype=np.float64), target)


FOLLOW = Strategy(
    "follow", "confidence's gated Eq. 1 plus a learned rest term: unattended joints head for where the arm "
    "will next come to rest, at the user's pace, and a joint already there is held (an optional pace term, "
    "off by default)", FollowParams,
    follow_step, needs_signals=True)
