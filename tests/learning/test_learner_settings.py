"""Tests of app.learning.settings.LearnerSettings validation."""

from __future__ import annotations

import pytest

from app.learning.settings import LearnerSettings


def test_defaults_are_the_paper_values() -> None:
    s = LearnerSettings()
    assert s.gamma == (0.95,) and s.lambda_ == 0.95 and s.alpha == 0.3 and s.learning is True


def test_scalar_gamma_becomes_a_tuple_and_broadcasts() -> None:
    s = LearnerSettings(gamma=0.9)
    assert s.gamma == (0.9,)
    assert s.gammas(3) == (0.9, 0.9, 0.9)
    two = LearnerSettings(gamma=(0.5, 0.8))
    assert two.gammas(2) == (0.5, 0.8)
    with pytest.raises(ValueError, match="gamma"):
        two.gammas(3)


@pytest.mark.parametrize("field,value", [
    ("gamma", (1.0,)), ("gamma", (-0.1,)), ("gamma", (float("nan"),)), ("gamma", (0.5, float("inf"))),
    ("gamma", 1.0), ("gamma", ()), ("gamma", (True,)),
    ("lambda_", -0.1), ("lambda_", 1.1), ("lambda_", float("nan")), ("lambda_", float("inf")),
    ("alpha", 0.0), ("alpha", -1.0), ("alpha", float("nan")), ("alpha", float("inf")), ("alpha", 2.5),
    ("learning", 1),
])
def test_bad_values_raise_naming_the_field(field: str, value: object) -> None:
    name = field.rstrip("_")  # the message says "lambda" for lambda_
    with pytest.raises(ValueError, match=name):
        LearnerSettings(**{field: value})
    with pytest.raises(ValueError, match=name):
        LearnerSettings().replace(**{field: value})


def test_replace_rejects_unknown_field_by_name() -> None:
    with pytest.raises(ValueError, match="gama"):
        LearnerSettings().replace(gama=0.5)


def test_replace_and_to_dict() -> None:
    s = LearnerSettings().replace(lambda_=0.5, learning=False)
    assert s.lambda_ == 0.5 and s.learning is False and s.alpha == 0.3
    assert s.to_dict() == {"gamma": [0.95], "lambda_": 0.5, "alpha": 0.3, "learning": False}


def test_public_names_spell_lambda_as_the_api_and_recordings_do() -> None:
    from app.learning.settings import public_name, public_names

    assert public_name("lambda_") == "lambda" and public_name("gamma") == "gamma" and public_name("k") == "k"
    assert public_names({"lambda_": 0.9, "alpha": 0.3, "mode": "tpc"}) == {"lambda": 0.9, "alpha": 0.3, "mode": "tpc"}
