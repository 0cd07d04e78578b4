"""One seed parser for the CLI and the benchmarks: the accepted forms and the refusals."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.experiment.seeds import parse_seeds


@pytest.mark.parametrize(("text", "count", "seed"), [
    ("5", (0, 1, 2, 3, 4), (5,)),  # the one form whose meaning is the caller's
    ("0-4", (0, 1, 2, 3, 4), (0, 1, 2, 3, 4)),
    ("1,3,5", (1, 3, 5), (1, 3, 5)),
    ("3,1", (3, 1), (3, 1)),  # in the order given
    ("0-2,7", (0, 1, 2, 7), (0, 1, 2, 7)),
    (" 2-3 ", (2, 3), (2, 3)),
    ("4-4", (4,), (4,)),
    ("0", None, (0,)),
])
def test_accepted_forms(text: str, count: tuple[int, ...] | None, seed: tuple[int, ...]) -> None:
    assert parse_seeds(text, bare="seed") == seed
    if count is None:
        with pytest.raises(ValueError, match="names no seed"):
            parse_seeds(text, bare="count")
    else:
        assert parse_seeds(text, bare="count") == count
        assert parse_seeds(text) == count  # the CLI's reading is the default


@pytest.mark.parametrize(("text", "reason"), [
    ("", "expected N, A-B"),
    ("x", "'x'"),
    ("1,,2", "empty item"),
    ("1,", "empty item"),
    ("4-2", "runs backwards"),
    ("-1", "not a seed"),
    ("1-x", "not a seed"),
    ("1.5", "'1.5'"),
    ("1--2", ">= 0"),
    ("0-2,2", r"seed\(s\) \[2\] more than once"),
])
@pytest.mark.parametrize("bare", ["count", "seed"])
def test_bad_input_is_refused_with_the_reason(text: str, reason: str, bare: str) -> None:
    with pytest.raises(ValueError, match=reason) as err:
        parse_seeds(text, bare=bare, option="--sweep-seeds")  # type: ignore[arg-type]
    assert str(err.value).startswith("--sweep-seeds")


def test_compare_cli_reads_a_bare_number_as_a_count(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m app compare --seeds N`` is documented as seeds 0..N-1; a bad value exits 2
    with the parser's reason and runs nothing."""
    import app.experiment.compare as compare_module
    from app.cli import main

    class Ran(Exception):
        pass

    def compare(cfg: object) -> None:
        raise Ran(getattr(cfg, "seeds"))

    monkeypatch.setattr(compare_module, "compare", compare)
    for text, seeds in (("3", (0, 1, 2)), ("1,3,5", (1, 3, 5)), ("2-4", (2, 3, 4))):
        with pytest.raises(Ran) as ran:
            main(["compare", "--task", "maze", "--seeds", text, "--out", str(tmp_path)])
        assert ran.value.args[0] == seeds
    assert main(["compare", "--task", "maze", "--seeds", "3-1", "--out", str(tmp_path)]) == 2
    assert "runs backwards" in capsys.readouterr().err
