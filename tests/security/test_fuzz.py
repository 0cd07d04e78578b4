"""The API fuzzed from its own OpenAPI schema (schemathesis, in-process ASGI) while the
control loop steps: no 5xx, the loop keeps stepping at its rate, and every refused
request (4xx) leaves the settings as they were.

Every operation gets schema-conforming (positive) and schema-violating (negative)
cases, plus a hand-made set of hostile raw bodies. The loop runs on a simulated clock
(``tests/sim_loop.py``): one tick after every request, so work the API sends it lands
between two steps as it would on the loop thread, and the test is as fast as the
fuzzing. Two things are steered so the rate check stays meaningful: a *valid*
``rate_hz`` is replaced by 30 (an invalid one is still sent), and the loop is built
without the automatic TPC->DPCC switch (it would change ``mode`` on its own).
Whether the real-time loop keeps its period under concurrent API load is
``tests/security/test_load.py`` (a real ``serve``, 50 clients, run alone).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path
from typing import Any, Iterator

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis import GenerationMode  # noqa: E402

from app.live.api import create_app  # noqa: E402
from app.core.clock import SimClock  # noqa: E402
from app.live.loop import ControlLoop, LoopConfig  # noqa: E402
from app.live.security import SecurityConfig, allowed_hosts_for  # noqa: E402
from app.live.settings import read_settings  # noqa: E402
from tests.sim_loop import Stepper, sim_loop  # noqa: E402

TOKEN = "fuzz-token-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
EXAMPLES_PER_OPERATION = 100
"""Per operation and mode (operations with few inputs run out sooner): ~1,300 cases, ~20 s here."""

HOSTILE_BODIES: list[bytes] = [
    b"", b"{", b"null", b"[]", b'"x"', b"0", b"NaN", b'{"k": NaN}', b'{"k": Infinity}', b'{"k": -Infinity}',
    b'{"k": 1e309}', b'{"k": true}', b'{"k": "0.5"}', b'{"k": null}', b'{"gamma": []}', b'{"gamma": [0.9, 0.9, 0.9]}',
    b'{"lambda": 2}', b'{"mode": "DPCC"}', b'{"input_source": "sim "}', b"\xff\xfe\x00", b'{"path": "\\ud800"}',
    b'{"path": "../../etc/passwd"}', b'{"path": "/etc/passwd"}', b'{"path": "a\\u0000.npz"}', b'{"name": "../x"}',
    b'{"signal": 1.0000001}', b'{"signal": 0.5, "toggle": 1}', b"[" * 30000, b'{"a":' * 10000 + b"1" + b"}" * 10000,
    b'{"k": 0.5, "k": "x"}',
]
RAW_TARGETS = [("PATCH", "/api/settings"), ("POST", "/api/input"), ("PUT", "/api/task"),
               ("POST", "/api/learner/save"), ("POST", "/api/learner/load")]


@pytest.fixture(scope="module")
def fuzz_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[ControlLoop, Any, Path]]:
    """The loop (on a simulated clock: the test steps it) and its API."""
    tmp = tmp_path_factory.mktemp("fuzz")
    loop, _ = sim_loop(LoopConfig(task="waypoints", record_dir=tmp / "rec", auto_dpcc_after=None))
    # As serve builds it (token set), with schemathesis' Host "testserver" allowed.
    security = SecurityConfig(token=TOKEN, allowed_hosts=allowed_hosts_for("127.0.0.1", 80, ["testserver"]))
    app = create_app(loop, checkpoint_dir=tmp / "ckpt", security=security)
    yield loop, app, tmp
    loop.stop()


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _steer(case: Any) -> None:
    """Keep a valid rate change from changing the loop rate the test measures."""
    body = getattr(case, "body", None)
    if isinstance(body, dict):
        v = body.get("rate_hz")
        if _number(v) and 1.0 <= v <= 200.0:
            body["rate_hz"] = 30.0


class Tally:
    def __init__(self, step: Stepper | None = None) -> None:
        self.step = step
        """Steps the loop one tick after every request (None: no stepping)."""
        self.cases = 0
        self.by_status: Counter[int] = Counter()
        self.failures: list[str] = []
        self.accepted_negative: list[tuple[bool, str]] = []
        """Schema-violating cases the API answered with 2xx/3xx: (harmless, description)."""

    def check(self, loop: ControlLoop, label: str, call: Any) -> int | None:
        before = read_settings(loop)
        try:
            status = int(call())
        except Exception as e:  # the app raised instead of answering: a crash
            self.failures.append(f"{label}: raised {type(e).__name__}: {e}")
            return None
        self.cases += 1
        self.by_status[status] += 1
        if self.step is not None:
            self.step(1)
        if status >= 500:
            self.failures.append(f"{label}: {status}")
        elif 400 <= status < 500:
            after = read_settings(loop)
            if after != before:
                self.failures.append(f"{label}: {status} but settings changed {before} -> {after}")
        return status


def _fuzz(loop: ControlLoop, strategies: list[tuple[str, Any]], examples: int, tally: Tally) -> None:
    for label, strategy in strategies:

        @settings(max_examples=examples, deadline=None, database=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(case=strategy)
        def run(case: Any) -> None:
            _steer(case)
            body = getattr(case, "body", None)
            status = tally.check(loop, f"{label} {case.formatted_path} body={body!r:.200}",
                                 lambda: case.call(headers=AUTH, timeout=15).status_code)
            if label.startswith("negative") and status is not None and status < 400:
                sent_something = isinstance(body, (dict, list, str, int, float, bytes)) or bool(case.query)
                harmless = case.method.upper() == "GET" or not sent_something
                tally.accepted_negative.append((harmless, f"{label} {case.formatted_path} query={case.query!r} "
                                                f"body={body!r:.200} -> {status}"))

        try:
            run()
        except Exception as e:  # generation trouble is not an API failure, but report it
            if "Unsatisfiable" not in type(e).__name__:
                tally.failures.append(f"{label}: {type(e).__name__}: {e}")


def test_fuzz_the_api_from_its_schema(fuzz_env: tuple[ControlLoop, Any, Path]) -> None:
    loop, app, tmp = fuzz_env
    assert isinstance(loop.clock, SimClock)
    step = Stepper(loop, loop.clock)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app, headers=AUTH)
    operations = [r.ok() for r in schema.get_all_operations()]
    assert len(operations) >= 20  # the whole API is in the schema
    strategies = []
    for op in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            try:
                strategies.append((f"{mode.value} {op.method.upper()} {op.path}", op.as_strategy(generation_mode=mode)))
            except Exception:  # nothing to negate (no parameters, no body)
                continue
    step(10)
    tally = Tally(step)
    ticks_before = loop.timing().ticks
    t0 = time.monotonic()
    _fuzz(loop, strategies, EXAMPLES_PER_OPERATION, tally)

    from schemathesis.python.asgi import get_client

    with get_client(app) as client:
        for method, path in RAW_TARGETS:
            for body in HOSTILE_BODIES:
                tally.check(loop, f"raw {method} {path} {body[:40]!r}",
                            lambda: client.request(method, path, data=body, timeout=15,
                                                   headers={**AUTH, "Content-Type": "application/json"}).status_code)
        for body in (b"{}", b"x=1", b'{"k": 0.5}'):  # wrong content types must not be read as JSON
            tally.check(loop, f"raw text/plain {body!r}", lambda: client.patch(
                "/api/settings", data=body, timeout=15, headers={**AUTH, "Content-Type": "text/plain"}).status_code)

    elapsed = time.monotonic() - t0
    print(f"\nfuzz: {tally.cases} cases in {elapsed:.1f} s, statuses {dict(sorted(tally.by_status.items()))}, "
          f"{len(tally.failures)} failures")
    assert not tally.failures, "\n".join(tally.failures[:20])
    # Schema-violating requests that changed state with a body or query were all refused. Let
    # through: GETs with unknown extra query parameters (ignored), and "negative" cases where
    # schemathesis found nothing to violate and sent nothing (e.g. the optional save body).
    wrongly_accepted = [x for harmless, x in tally.accepted_negative if not harmless]
    assert not wrongly_accepted, "\n".join(wrongly_accepted[:20])
    print(f"negative cases answered 2xx: {len(tally.accepted_negative)}, all harmless (GETs with unknown extra "
          "query parameters, or nothing sent where nothing is required)")
    assert tally.cases >= 800
    assert tally.by_status[422] > 0 and sum(n for s, n in tally.by_status.items() if s < 300) > 0

    # The loop stepped through it all and still steps, at its rate: one tick per request
    # answered, on the 30 Hz grid of its clock, and 30 more now.
    t1 = loop.timing()
    assert t1.ticks - ticks_before == tally.cases
    assert t1.rate_hz == 30.0 and read_settings(loop)["rate_hz"] == 30.0
    step(30)
    t2 = loop.timing()
    assert t2.ticks == t1.ticks + 30
    assert t2.period_mean_ms == pytest.approx(1000.0 / 30.0)


def test_a_tiny_alpha_is_refused_and_changes_nothing(tmp_path: Path) -> None:
    """Found by the fuzzer: PATCH {"k": 0.5, "alpha": 5e-324} answers 500 and changes k."""
    from fastapi.testclient import TestClient

    loop, _ = sim_loop(LoopConfig(task="waypoints", record_dir=None, auto_dpcc_after=None))
    try:
        client = TestClient(create_app(loop), raise_server_exceptions=False)
        before = read_settings(loop)
        r = client.patch("/api/settings", json={"k": 0.5, "alpha": 5e-324})
        assert r.status_code == 422 and read_settings(loop) == before, (r.status_code, read_settings(loop))
    finally:
        loop.stop()
