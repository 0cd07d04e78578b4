"""``multiscale``: follow a state-dependent blend of horizons (Sherstan et al. 2015, sec. V-A).

A single horizon cuts corners when it is long and helps little when it is short. From
the GVF bank (every joint at horizons ``h_1 < ... < h_m``) each horizon proposes the
mean velocity it predicts over its horizon,

    u_{j,h} = (P_{j,h} - theta_j) r / h,

and these are blended with weights that trust a horizon where its return is
predictable (inverse variance, Modayil et al.'s nexting at many timescales):

    w_{j,h} ∝ (h / h_p)^long_bias / (sd_{j,h}^2 + sd_floor^2),     h_min <= h <= h_max,
    V_j     = speed_gain * k r * sum_h w_{j,h} (P_{j,h} - theta_j) (h_p / h)^beta,

``h_p`` the paper's horizon, ``beta`` the ``horizon_exponent``: with ``beta = 1`` each
horizon contributes the mean velocity it predicts, ``k h_p u_{j,h}``; with ``beta = 0``
the joint is driven by Eq. 1 toward the blended target. With the paper's horizon alone
either is exactly Eq. 1 (``(P - theta) r k``). Long horizons win on a predictable
stretch (the maze's diagonal), short ones where the far future is uncertain (corners,
waypoints). Optionally the assistance fades as the shortest horizon predicts the joint
coming to rest (``stop_radius_rad``): near a target it stops pushing.

Consensus (``consensus`` kappa in [0, 1]): on a straight stretch every horizon predicts
the same velocity; before a corner the short horizons say "stay" while the long ones
already turn (the corner cut of the paper's 4 s predictions, Fig. 3b). The consensus
velocity is the smallest of the horizons' proposals when they all agree in sign, and 0
when they do not,

    V_j^cons = speed_gain * k r * minabs_h (P_{j,h} - theta_j) (h_p / h)^beta   (0 unless one sign),
    V_j      = (1 - kappa) V_j^blend + kappa V_j^cons,

so the joint moves only as far as every timescale agrees it will.

Horizon in use: ``sum_h w_h h``; target: ``sum_h w_h P_h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.control.assist.base import AssistInputs, AssistOutput, AssistParams, Strategy, idle_output, param

__all__ = ["MultiscaleParams", "MULTISCALE", "blend_horizons"]


@dataclass(frozen=True)
class MultiscaleParams(AssistParams):
    h_min_steps: float = param(10.0, 1.0, 1000.0, "shortest bank horizon used (steps)")
    h_max_steps: float = param(40.0, 1.0, 1000.0, "longest bank horizon used (steps)")
    sd_floor_rad: float = param(0.01, 1e-4, 1.0, "return spread below which horizons weigh alike")
    long_bias: float = param(0.0, -4.0, 4.0, "weight exponent of h / h_paper: > 0 favours long horizons")
    speed_gain: float = param(1.0, 0.0, 4.0, "velocity gain, times k h_paper (1: Eq. 1 at the paper's horizon)")
    stop_radius_rad: float = param(0.0, 0.0, 0.5,
                                   "fade out when the shortest horizon predicts less motion than this (0: off)")
    consensus: float = param(1.0, 0.0, 1.0,
                             "kappa: share of the horizons' consensus (smallest agreeing proposal) in the velocity")
    horizon_exponent: float = param(1.0, 0.0, 1.0,
                                    "beta: 1 = each horizon's mean velocity, 0 = Eq. 1 toward the blended target")


def blend_horizons(inp: AssistInputs, p: MultiscaleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(velocity, weights (n_joints, n_h), horizon in use, target) of the blend."""
    sig = inp.signals
    assert sig is not None
    h = np.asarray(sig.horizons_steps, dtype=np.float64)
    use = (h >= p.h_min_steps - 1e-9) & (h <= p.h_max_steps + 1e-9)
    if not use.any():  # an empty range: the bank horizon nearest to it
        use = np.zeros(h.size, dtype=bool)
        use[int(np.abs(h - 0.5 * (p.h_min_steps + p.h_max_steps)).argmin())] = True
    q = inp.angles_rad[:, None]
    hp = np.asarray(inp.paper_horizon_steps, dtype=np.float64)[:, None]
    s = inp.settings
    ratio = hp / h[None, :]
    u = (sig.prediction_rad - q) * ratio ** p.horizon_exponent
    w = ratio ** -p.long_bias / (sig.return_sd_rad ** 2 + p.sd_floor_rad ** 2)
    w = np.where(use[None, :], w, 0.0)
    w = w / w.sum(axis=1, keepdims=True)
    v = (w * u).sum(axis=1)
    if p.consensus > 0.0:
        uu = u[:, use]
        lo, hi = uu.min(axis=1), uu.max(axis=1)
        cons = np.where(lo > 0.0, lo, np.where(hi < 0.0, hi, 0.0))
        v = (1.0 - p.consensus) * v + p.consensus * cons
    v = (p.speed_gain * s.k * s.rate_hz) * v
    if p.stop_radius_rad > 0.0:
        i0 = int(np.flatnonzero(use)[0])
        v = v * np.clip(np.abs(sig.prediction_rad[:, i0] - inp.angles_rad) / p.stop_radius_rad, 0.0, 1.0)
    return v, w, (w * h[None, :]).sum(axis=1), (w * sig.prediction_rad).sum(axis=1)


def multiscale_step(inp: AssistInputs, p: MultiscaleParams) -> AssistOutput:
    n = inp.angles_rad.shape[0]
    if inp.signals is None:  # no bank: nothing to follow
        return idle_output(inp.angles_rad)
    v, _, h_used, target = blend_horizons(inp, p)
    ones = np.ones(n)
    return AssistOutput(v, ones, ones, h_used, target)


MULTISCALE = Strategy(
    "multiscale", "a state-dependent blend of 5-120-step predictions, each horizon weighted by how "
    "predictable its return is (long on straight stretches, short near corners and targets)",
    MultiscaleParams, multiscale_step, needs_signals=True)
