"""Seed lists as people type them: ``"0-4"``, ``"1,3,5"``, ``"0-2,7"`` or a bare ``"5"``.

One parser for every command and benchmark that takes a ``--seeds`` option. The forms:

* ``A-B``: the seeds A to B inclusive (``"0-4"`` is 0, 1, 2, 3, 4; B >= A);
* ``A,B,C``: those seeds, in that order; each item may itself be a range (``"0-2,7"``);
* a bare ``N`` (no comma, no dash): what it means is the caller's documented choice,
  ``bare="count"`` or ``bare="seed"`` (below).

Decision on the bare number: the two readings were both in use and both documented, so
each caller keeps its own. ``python -m app compare --seeds 5`` says "N (seeds 0..N-1)"
and defaults to ``"5"``: five seeds, ``bare="count"``. The benchmarks
(``paper_results.py``, ``user_results.py``, ``calibrate_user.py``) default to ranges and
``calibrate_user.py --sens-seeds 0`` means seed 0: a bare number is one seed,
``bare="seed"``. Everything else reads the same for all callers.

Refused, with a :class:`ValueError` that names the option and the text: an empty item,
a non-integer, a negative seed, a range that runs backwards, a seed named twice (it
would be counted twice in every mean), and ``bare="count"`` with 0 (no seed at all).
"""

from __future__ import annotations

from collections import Counter

from typing import Literal

__all__ = ["parse_seeds"]


def _item(part: str, option: str, text: str) -> list[int]:
    """One comma-separated item: ``A`` or ``A-B`` (inclusive)."""
    lo_s, dash, hi_s = part.partition("-")
    try:
        lo = int(lo_s)
        hi = int(hi_s) if dash else lo
    except ValueError:
        raise ValueError(f"{option}: expected N, A-B or a comma-separated list such as 1,3,5; "
                         f"{part!r} in {text!r} is not a seed or a range of seeds") from None
    if lo < 0 or hi < 0:  # "-1" fails above (nothing before the dash); "1--2" gets here
        raise ValueError(f"{option}: seeds are >= 0, got {part!r} in {text!r}")
    if hi < lo:
        raise ValueError(f"{option}: the range {part!r} in {text!r} runs backwards (write {hi}-{lo})")
    return list(range(lo, hi + 1))


def parse_seeds(text: str, *, bare: Literal["count", "seed"] = "count",
                option: str = "--seeds") -> tuple[int, ...]:
    """The seeds ``text`` names, in order (see the module docstring for the forms).

    ``bare`` says what a lone number ``N`` is: ``"count"`` the N seeds 0..N-1 (``"5"`` is
    0-4), ``"seed"`` the one seed N (``"5"`` is 5). ``option`` names the option in the
    error messages. Raises :class:`ValueError` for anything else."""
    s = text.strip()
    if not s:
        raise ValueError(f"{option}: expected N, A-B or a comma-separated list such as 1,3,5, got {text!r}")
    if "," not in s and "-" not in s and bare == "count":
        try:
            n = int(s)
        except ValueError:
            raise ValueError(f"{option}: expected N, A-B or a comma-separated list such as 1,3,5, "
                             f"got {text!r}") from None
        if n <= 0:
            raise ValueError(f"{option} {text!r} names no seed (a bare N means the seeds 0..N-1)")
        return tuple(range(n))
    seeds: list[int] = []
    for part in s.split(","):
        if not part.strip():
            raise ValueError(f"{option}: an empty item in {text!r}")
        seeds += _item(part.strip(), option, text)
    twice = sorted(x for x, n in Counter(seeds).items() if n > 1)
    if twice:
        raise ValueError(f"{option}: {text!r} names seed(s) {twice} more than once")
    return tuple(seeds)
