"""Assistance strategies: how unattended joints are helped (``none``, ``paper``, ``confidence``,
``multiscale``, ``blend``; alias ``recommended``). See ``docs/assistance.md``."""

from app.control.assist.base import AssistInputs, AssistOutput, AssistParams, Strategy, param_table
from app.control.assist.registry import (
    ALIASES, ASSISTS, AssistSelection, assist_names, describe_assists, parse_assignments, select_assist,
)
from app.control.assist.step import assist_step

__all__ = ["ASSISTS", "ALIASES", "AssistInputs", "AssistOutput", "AssistParams", "AssistSelection", "Strategy",
           "assist_names", "assist_step", "describe_assists", "param_table", "parse_assignments", "select_assist"]
