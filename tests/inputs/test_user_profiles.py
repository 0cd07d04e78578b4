"""User profiles as data, parameter validation, populations and the shared CLI options."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import fields
from pathlib import Path

import pytest

from app.inputs.user import (
    UserModelConfig,
    apply_user_params,
    available_profiles,
    draw_population,
    load_user_profile,
    param_ranges,
)
from app.inputs.user.options import add_user_arguments, resolve_user, user_spec_from_args


def test_the_named_profiles_exist_and_load() -> None:
    assert {"default", "novice", "expert", "fatigued", "tremor"} <= set(available_profiles())
    name, cfg = load_user_profile("default")
    assert name == "default" and cfg == UserModelConfig()
    for p in available_profiles():
        name, cfg = load_user_profile(p)
        assert name == p
        assert isinstance(cfg, UserModelConfig)


def test_profiles_differ_as_described() -> None:
    d = UserModelConfig()
    novice = load_user_profile("novice")[1]
    expert = load_user_profile("expert")[1]
    assert novice.reaction_delay_s > d.reaction_delay_s > expert.reaction_delay_s
    assert novice.hesitation_s > d.hesitation_s > expert.hesitation_s
    assert novice.motor_noise_cv > d.motor_noise_cv > expert.motor_noise_cv
    fatigued = load_user_profile("fatigued")[1]
    assert fatigued.fatigue(0.0) == 1.0 and fatigued.fatigue(2400.0) > 1.5  # grows over a 40-min session
    assert load_user_profile("tremor")[1].tremor_amp > 0.0


def test_a_profile_file_by_path(tmp_path: Path) -> None:
    p = tmp_path / "slow.json"
    p.write_text(json.dumps({"name": "slow", "params": {"reaction_delay_s": 0.4}}))
    name, cfg = load_user_profile(str(p))
    assert name == "slow" and cfg.reaction_delay_s == 0.4
    assert cfg.noise_std == UserModelConfig().noise_std  # the rest are the defaults


@pytest.mark.parametrize("doc,match", [
    ({"params": {"no_such": 1}}, "unknown user parameter"),
    ({"params": {"reaction_delay_s": 5.0}}, r"reaction_delay_s must be in \[0.05, 1.0\]"),
    ({"params": {"reaction_delay_s": "fast"}}, "must be a number"),
    ({"params": []}, "expected an object"),
])
def test_bad_profile_files_are_refused(tmp_path: Path, doc: dict, match: str) -> None:  # type: ignore[type-arg]
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=match):
        load_user_profile(p)


def test_unknown_profile_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="built-in: .*default"):
        load_user_profile("nobody")


def test_every_range_is_enforced_at_both_ends() -> None:
    for name, (lo, hi) in param_ranges().items():
        assert lo <= getattr(UserModelConfig(), name) <= hi, name
        for bad in (lo - 1e-3 - abs(lo), hi + 1e-3 + abs(hi), math.nan):
            with pytest.raises(ValueError, match=name):
                apply_user_params(UserModelConfig(), {name: bad})


def test_population_is_seeded_spread_and_in_range() -> None:
    base = UserModelConfig()
    a = draw_population(base, 20, seed=7)
    assert a == draw_population(base, 20, seed=7)
    assert a != draw_population(base, 20, seed=8)
    assert [u.seed for u in a] == list(range(7, 27))
    ranges = param_ranges()
    for u in a:
        for name, (lo, hi) in ranges.items():
            assert lo <= getattr(u, name) <= hi
    delays = sorted(u.reaction_delay_s for u in a)
    # Log-normal around the profile's value: both sides of it, within human range.
    assert delays[0] < base.reaction_delay_s < delays[-1]
    assert 0.1 < delays[0] and delays[-1] < 0.4
    # Parameters without a spread stay the profile's.
    spread = {f.name for f in fields(UserModelConfig) if f.metadata.get("spread", 0) > 0}
    for name in set(ranges) - spread:
        assert {getattr(u, name) for u in a} == {getattr(base, name)}
    with pytest.raises(ValueError):
        draw_population(base, 0, seed=0)


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_user_arguments(p)
    return p.parse_args(argv)


def test_options_helper_builds_a_spec() -> None:
    spec = user_spec_from_args(_parse(["--user", "novice", "--user-param", "reaction_delay_s=0.3",
                                       "--user-param", "hesitation_s=1", "--users", "4"]))
    assert spec.profile == "novice" and spec.users == 4
    assert spec.config.reaction_delay_s == 0.3 and spec.config.hesitation_s == 1.0
    assert spec.config.motor_noise_cv == load_user_profile("novice")[1].motor_noise_cv
    assert user_spec_from_args(_parse([])) == resolve_user()


@pytest.mark.parametrize("argv,match", [
    (["--user-param", "reaction_delay_s"], "NAME=VALUE"),
    (["--user-param", "reaction_delay_s=soon"], "not a number"),
    (["--user-param", "bogus=1"], "unknown user parameter"),
    (["--user-param", "toggle_fail_prob=0.9"], "toggle_fail_prob must be in"),
    (["--users", "0"], "--users"),
    (["--user", "nobody"], "unknown user profile"),
])
def test_options_helper_refuses_bad_values(argv: list[str], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        user_spec_from_args(_parse(argv))
