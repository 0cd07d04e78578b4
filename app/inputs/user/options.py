"""The simulated-user options every headless subcommand shares.

``--user NAME|PATH`` (a profile, default ``default``), repeated
``--user-param NAME=VALUE`` (one parameter on top of the profile) and
``--users N`` (a population of N users drawn around the profile). Subcommands
call :func:`add_user_arguments` on their parser and :func:`user_spec_from_args`
on the parsed namespace; a bad value is a ValueError with a message for the
user (the CLI prints it and exits 2).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from app.inputs.user.profile import UserModelConfig, apply_user_params, available_profiles, load_user_profile

__all__ = ["UserSpec", "add_user_arguments", "parse_user_params", "user_spec_from_args", "resolve_user"]


@dataclass(frozen=True)
class UserSpec:
    """Who does the task: a profile (with overrides) and how many users to draw."""

    profile: str
    """The profile's name (or the path given)."""
    config: UserModelConfig
    """The profile's parameters with the ``--user-param`` overrides applied."""
    users: int = 1
    """1: this user; N > 1: a population of N users drawn around it."""


def add_user_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("simulated user (docs/users.md)")
    g.add_argument("--user", default="default", metavar="NAME|PATH",
                   help=f"user profile: {', '.join(available_profiles())} or a profile JSON path (default: default)")
    g.add_argument("--user-param", action="append", default=[], metavar="NAME=VALUE",
                   help="set one user parameter on top of the profile (repeatable), e.g. reaction_delay_s=0.3")
    g.add_argument("--users", type=int, default=1, metavar="N",
                   help="draw a population of N users around the profile (seeded); report mean and spread")


def parse_user_params(items: list[str]) -> dict[str, float]:
    """``["a=1", "b=0.5"]`` -> ``{"a": 1.0, "b": 0.5}``; ValueError for a malformed item."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--user-param expects NAME=VALUE, got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--user-param {name}: {value!r} is not a number") from None
    return out


def resolve_user(profile: str = "default", params: dict[str, float] | None = None, users: int = 1) -> UserSpec:
    """A validated :class:`UserSpec` (ValueError naming what is wrong)."""
    if users < 1:
        raise ValueError(f"--users must be >= 1, got {users}")
    name, cfg = load_user_profile(profile)
    if params:
        cfg = apply_user_params(cfg, params, where=" (--user-param)")
    return UserSpec(profile=name, config=cfg, users=int(users))


def user_spec_from_args(args: argparse.Namespace) -> UserSpec:
    return resolve_user(args.user, parse_user_params(args.user_param), args.users)
