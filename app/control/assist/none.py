"""``none``: no assistance. The assisted phase stays plain TPC (a control condition)."""

from __future__ import annotations

from dataclasses import dataclass

from app.control.assist.base import AssistInputs, AssistOutput, AssistParams, Strategy, idle_output

__all__ = ["NoneParams", "NONE"]


@dataclass(frozen=True)
class NoneParams(AssistParams):
    """No parameters."""


def none_step(inp: AssistInputs, params: NoneParams) -> AssistOutput:
    return idle_output(inp.angles_rad)


NONE = Strategy("none", "no assistance: the assisted phase stays plain TPC (control condition)",
                NoneParams, none_step, needs_signals=False, drives=False)
